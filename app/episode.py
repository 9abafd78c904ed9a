"""One episode, start to end, with no wall-clock pacing: the unit of every batch experiment.

`run_episode(config)` is a pure function of a frozen, picklable config, so the CLI, tests and
sweep workers all run the identical code.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from app.pushes import Push
from app.sim import Sim, SimConfig
from controller.robot import Robot
from controller.standing import StandingController

SCENARIOS = ("stand",)


class ScenarioError(ValueError):
    """An unknown scenario or bad episode setting; the message lists what is allowed."""


@dataclass(frozen=True)
class EpisodeConfig:
    scenario: str = "stand"
    duration_s: float = 10.0
    push: Push | None = None
    sim: SimConfig = field(default_factory=SimConfig)

    def __post_init__(self) -> None:
        if self.scenario not in SCENARIOS:
            raise ScenarioError(
                f"scenario={self.scenario!r} is unknown; valid scenarios: {', '.join(SCENARIOS)}"
            )
        if not (0.0 < self.duration_s <= 3600.0):
            raise ScenarioError(f"duration_s={self.duration_s} is outside (0, 3600] s")


@dataclass
class EpisodeResult:
    scenario: str
    duration_s: float
    survived: bool
    fell_at_s: float | None
    fall_reason: str | None
    push: dict[str, float] | None
    # Peak pelvis displacement [m] along the push's horizontal direction after it starts,
    # relative to where the pelvis was when the push began; and where it ended up.
    push_peak_displacement_m: float | None
    push_final_displacement_m: float | None
    timing: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def run_episode(config: EpisodeConfig) -> EpisodeResult:
    sim = Sim(config.sim)
    robot = Robot()
    controller = StandingController(robot, sim.data.qpos[7:].copy())
    if config.push is not None:
        sim.add_push(config.push)

    n_ticks = int(round(config.duration_s / sim.dt_s))
    push_dir = None
    pelvis_at_push = None
    peak = 0.0
    tick_s = np.empty(n_ticks)
    wall0 = time.perf_counter()
    for i in range(n_ticks):
        t0 = time.perf_counter()
        meas = sim.measure()
        cmd = controller.step(meas)
        sim.step(cmd.torque)
        tick_s[i] = time.perf_counter() - t0
        if config.push is not None and sim.time_s >= config.push.start_s:
            if pelvis_at_push is None:
                pelvis_at_push = sim.pelvis_position()
                f = config.push.force_vector()
                push_dir = f / max(np.linalg.norm(f), 1e-12)
            assert push_dir is not None
            peak = max(peak, float((sim.pelvis_position() - pelvis_at_push) @ push_dir))
        if sim.fallen:
            break
    wall = time.perf_counter() - wall0

    final = None
    if pelvis_at_push is not None and push_dir is not None:
        final = float((sim.pelvis_position() - pelvis_at_push) @ push_dir)
    ticks_run = i + 1 if n_ticks else 0
    return EpisodeResult(
        scenario=config.scenario,
        duration_s=sim.time_s,
        survived=not sim.fallen,
        fell_at_s=sim.fell_at_s,
        fall_reason=sim.fall_reason,
        push=config.push.to_dict() if config.push else None,
        push_peak_displacement_m=peak if pelvis_at_push is not None else None,
        push_final_displacement_m=final,
        timing={
            "wall_s": wall,
            "realtime_factor": sim.time_s / wall if wall > 0 else float("inf"),
            "control_tick_p50_us": float(np.median(tick_s[:ticks_run]) * 1e6),
            "ticks": ticks_run,
        },
    )
