"""`pushlab envelope`: every method walks every velocity command the lab accepts, unpushed.

The lab lets a user command (vx, vy, yaw rate) up to `StepLimits` (controller/footsteps.py,
the one place the CLI, the API and the UI read). The envelope is the promise that each of
those commands walks, with every method, the DSP scaler on and off: a grid over the limits
(each axis at ±½ and ±1 of its limit, and combinations), 60 s each (several full turns at the
largest yaw rate), one episode per process on all cores. Each row: survived or the time of
the fall, the largest CP error, the range of double-support times (nominal 0.3 s), and the MPC
and stepping-QP failures with the MPC's statuses.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

from app.batch.engines import make_engine
from app.core.episode import EpisodeConfig, run_episode
from app.core.session import SessionConfig
from controller.footsteps import StepLimits
from controller.methods import METHODS

Command = tuple[float, float, float]  # (vx [m/s], vy [m/s], yaw rate [rad/s])


def envelope_commands(limits: StepLimits | None = None, grid: str = "full") -> list[Command]:
    """The velocity commands of the envelope, from the advertised limits.

    'full': standing still, each axis alone at ±½ and ±1 of its limit, forward/backward with
    turning, forward with sideways, and all three at once. 'coarse' (for CI): the extremes
    of each axis alone and two combinations.
    """
    lim = limits or StepLimits()
    vx, bx, vy, wz = lim.max_vx_mps, lim.min_vx_mps, lim.max_vy_mps, lim.max_yaw_rate_radps
    if grid == "coarse":
        return [(vx, 0.0, 0.0), (bx, 0.0, 0.0), (0.0, vy, 0.0), (0.0, 0.0, wz), (vx, -vy, -wz)]
    if grid != "full":
        raise ValueError(f"grid={grid!r} is unknown; valid grids: full, coarse")
    cmds: list[Command] = [(0.0, 0.0, 0.0)]
    for f in (0.5, 1.0):
        cmds += [(f * vx, 0.0, 0.0), (f * bx, 0.0, 0.0)]
        for sign in (1.0, -1.0):
            cmds += [(0.0, sign * f * vy, 0.0), (0.0, 0.0, sign * f * wz)]
    cmds += [
        (vx, 0.0, wz),
        (bx, 0.0, -wz),
        (vx, vy, 0.0),
        (0.5 * vx, -vy, 0.5 * wz),
        (vx, -vy, -wz),
        (bx, vy, wz),
    ]
    return cmds


def envelope_configs(
    methods: list[str],
    scaler: list[bool],
    commands: list[Command],
    seconds: float,
    overrides: tuple[tuple[str, Any], ...] = (),
) -> list[EpisodeConfig]:
    out = []
    for method in methods:
        for on in scaler:
            if on and METHODS[method].stepping is None:
                continue  # the scaler acts on the stepping QP: 'fixed' has none
            for vx, vy, wz in commands:
                session = SessionConfig(
                    scenario="walk",
                    method=method,
                    dsp_scaler=on,
                    vx_mps=vx,
                    vy_mps=vy,
                    yaw_rate_radps=wz,
                    overrides=overrides,
                )
                out.append(EpisodeConfig(session=session, duration_s=seconds))
    return out


@dataclass(frozen=True)
class EnvelopeRow:
    method: str
    dsp_scaler: bool
    vx_mps: float
    vy_mps: float
    yaw_rate_radps: float
    survived: bool
    fell_at_s: float | None
    max_cp_error_m: float
    t_dsp_min_s: float
    t_dsp_max_s: float
    t_dsp_nominal_s: float
    heading_turned_deg: float
    mpc_failures: int
    mpc_statuses: dict[str, int]
    stepping_failures: int
    wall_s: float

    @property
    def dsp_within(self) -> float:
        """Largest relative change of a double support from its nominal."""
        nom = self.t_dsp_nominal_s
        return max(abs(self.t_dsp_min_s - nom), abs(self.t_dsp_max_s - nom)) / nom

    def ok(self, dsp_tolerance: float = 0.05) -> bool:
        """Survived, no MPC failure, and no double support changed by more than 5 %."""
        return self.survived and self.mpc_failures == 0 and self.dsp_within <= dsp_tolerance


def run_envelope_episode(config: EpisodeConfig) -> EnvelopeRow:
    """One row: run the episode, summarise it (module level: it is pickled to workers)."""
    r = run_episode(config)
    s = config.session
    # Double supports between two landed steps; the last (still open) one is left out.
    dsps = [st["t_dsp_s"] for st in r.steps[:-1]] or [s.t_dsp_s]
    yaw = r.heading_turned_rad if r.heading_turned_rad is not None else 0.0
    return EnvelopeRow(
        method=s.method,
        dsp_scaler=s.dsp_scaler,
        vx_mps=s.vx_mps,
        vy_mps=s.vy_mps,
        yaw_rate_radps=s.yaw_rate_radps,
        survived=r.survived,
        fell_at_s=r.fell_at_s,
        max_cp_error_m=r.max_cp_error_m or 0.0,
        t_dsp_min_s=min(dsps),
        t_dsp_max_s=max(dsps),
        t_dsp_nominal_s=s.t_dsp_s,
        heading_turned_deg=math.degrees(yaw),
        mpc_failures=r.mpc_failures,
        mpc_statuses=dict(r.mpc_failure_statuses),
        stepping_failures=r.stepping_failures,
        wall_s=r.timing["wall_s"],
    )


def format_table(rows: list[EnvelopeRow]) -> str:
    head = (
        f"{'method':14s} {'dsp':3s} {'vx':>5s} {'vy':>5s} {'yaw':>5s}  {'result':12s} "
        f"{'turned':>7s} {'maxCPerr':>8s} {'DSP min-max [s]':>15s} {'MPCfail':>7s} "
        f"{'QPfail':>6s}  ok"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        result = "survived" if r.survived else f"fell {r.fell_at_s:.1f} s"
        lines.append(
            f"{r.method:14s} {'on' if r.dsp_scaler else 'off':3s} {r.vx_mps:+5.2f} "
            f"{r.vy_mps:+5.2f} {r.yaw_rate_radps:+5.2f}  {result:12s} "
            f"{r.heading_turned_deg:+6.0f}° {r.max_cp_error_m:8.3f} "
            f"{r.t_dsp_min_s:7.3f}-{r.t_dsp_max_s:.3f} {r.mpc_failures:7d} "
            f"{r.stepping_failures:6d}  {'yes' if r.ok() else 'NO'}"
        )
    n_ok = sum(r.ok() for r in rows)
    lines.append(f"{n_ok} of {len(rows)} rows ok (survived, 0 MPC failures, DSP within 5 %)")
    return "\n".join(lines)


def run_envelope(
    methods: list[str],
    scaler: list[bool],
    grid: str,
    seconds: float,
    workers: int | None = None,
    overrides: tuple[tuple[str, Any], ...] = (),
) -> tuple[list[EnvelopeRow], float]:
    configs = envelope_configs(methods, scaler, envelope_commands(grid=grid), seconds, overrides)
    engine = make_engine("local", workers=workers)
    t0 = time.perf_counter()
    try:
        rows = engine.map(run_envelope_episode, configs)
    finally:
        engine.close()
    return rows, time.perf_counter() - t0
