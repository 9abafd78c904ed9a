"""The robot's bodies a push may land on, and its total mass: read once from the MuJoCo model.

A push names its body (`Push.body`) before any simulation exists (the CLI, the API and the
lab validate pushes where they are built), so the names and the mass come from the scene file
itself, not from a live `Sim`. The model is loaded once per process (~30 ms).
"""

from __future__ import annotations

from functools import lru_cache

import mujoco

from controller.assets import SCENE_XML

# Names the field uses for a body our model calls otherwise: IHMC's tests push "the chest";
# TOCABI's upper body (waist pitch link and up to the shoulders) is the body "torso".
BODY_ALIASES = {"chest": "torso"}


@lru_cache(maxsize=1)
def _model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(SCENE_XML))


@lru_cache(maxsize=1)
def robot_body_names() -> tuple[str, ...]:
    """The named bodies of the robot, in model order (the world body excluded)."""
    m = _model()
    return tuple(m.body(i).name for i in range(1, m.nbody) if m.body(i).name)


@lru_cache(maxsize=1)
def robot_mass_kg() -> float:
    """Total mass of the robot [kg] (95.62 kg for TOCABI): Δv = impulse / this."""
    m = _model()
    return float(sum(m.body_mass[i] for i in range(1, m.nbody)))


def canonical_body(name: str) -> str:
    """`name` as the model names it (an alias resolved); raises ValueError naming the
    allowed set when the model has no such body."""
    resolved = BODY_ALIASES.get(str(name), str(name))
    names = robot_body_names()
    if resolved not in names:
        aliases = ", ".join(f"{a} (= {b})" for a, b in BODY_ALIASES.items())
        raise ValueError(
            f"body={name!r} is not a body of the robot; allowed: {', '.join(names)}; "
            f"aliases: {aliases}"
        )
    return resolved
