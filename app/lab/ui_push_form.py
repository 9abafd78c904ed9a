"""The Push tab's "where and how": the body (pelvis, the paper's, by default), the point on
it, the profile, and for an impulse its Δv; and the impulse / Δv readout beside the sliders.

Validation is the push's own (`PushCommand.validate` → `Push`): a bad point or a Δv out of
range comes back as the tab's "Refused: …" line naming the value and the range.
"""

from __future__ import annotations

import math
from typing import Any

from app.core.pushes import (
    DEFAULT_PUSH_BODY,
    IMPULSE_DURATION_S,
    PUSH_PROFILES,
    PushError,
    max_delta_v_mps,
)
from app.core.robot_bodies import robot_body_names, robot_mass_kg

# The bodies listed first: the paper's and the field's (IHMC pushes the chest = our torso).
FIRST_BODIES = (DEFAULT_PUSH_BODY, "torso")


def parse_point(text: str) -> tuple[float, float, float]:
    """'x, y, z' [m] (blank: the CoM); raises PushError naming the text."""
    if not text.strip():
        return (0.0, 0.0, 0.0)
    try:
        xyz = tuple(float(v) for v in text.replace(";", ",").split(","))
    except ValueError:
        raise PushError(f"point {text!r} is not x, y, z in metres") from None
    if len(xyz) != 3:
        raise PushError(f"point {text!r} has {len(xyz)} values; allowed: x, y, z [m]")
    return (xyz[0], xyz[1], xyz[2])


class PushFormUi:
    def __init__(self, server: Any) -> None:
        self.server = server

    def build(self) -> None:
        gui = self.server.gui
        bodies = FIRST_BODIES + tuple(b for b in robot_body_names() if b not in FIRST_BODIES)
        self.body = gui.add_dropdown("Body", bodies, initial_value=DEFAULT_PUSH_BODY)
        self.point = gui.add_text(
            "Point [m]", "0, 0, 0", hint="offset from the body's CoM in the body's frame (x, y, z)"
        )
        self.profile = gui.add_dropdown("Profile", PUSH_PROFILES, initial_value="constant")
        self.delta_v = gui.add_slider(
            "Δv [m/s] (impulse)", 0.05, round(max_delta_v_mps() - 0.005, 2), 0.05, 0.3
        )

    def fields(self) -> dict[str, Any]:
        """PushCommand's body / point_m / profile / delta_v_mps from the controls."""
        profile = str(self.profile.value)
        return {
            "body": str(self.body.value),
            "point_m": parse_point(str(self.point.value)),
            "profile": profile,
            "delta_v_mps": float(self.delta_v.value) if profile == "impulse" else None,
        }

    def impulse_text(self, force_n: float, duration_s: float) -> str:
        """Impulse [N s] and Δv = impulse / mass [m/s] of the push the controls describe."""
        m = robot_mass_kg()
        profile = str(self.profile.value)
        if profile == "impulse":
            dv = float(self.delta_v.value)
            return (
                f"Impulse: **{m * dv:.1f} N s**, Δv **{dv:.2f} m/s** "
                f"({m * dv / IMPULSE_DURATION_S:.0f} N for {IMPULSE_DURATION_S:g} s; "
                f"mass {m:.1f} kg)"
            )
        j = force_n * duration_s * (2.0 / math.pi if profile == "half-sine" else 1.0)
        return f"Impulse: **{j:.1f} N s**, Δv **{j / m:.3f} m/s** (mass {m:.1f} kg)"
