"""One episode, start to end, with no wall-clock pacing: the unit of every batch experiment.

`run_episode(config)` is a pure function of a frozen, picklable config, so the CLI, tests and
sweep workers all run the identical code.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from app.session import SCENARIOS, ScenarioError, Session, SessionConfig

__all__ = ["SCENARIOS", "EpisodeConfig", "EpisodeResult", "ScenarioError", "run_episode"]

# After the walk (or the last push) the robot must keep standing this long to count as survived.
SETTLE_S = 2.0


@dataclass(frozen=True)
class EpisodeConfig:
    session: SessionConfig = field(default_factory=SessionConfig)
    # None: until the walk ends (+ SETTLE_S), or 10 s for standing / 20 s for 'walk'.
    duration_s: float | None = None
    rrd_path: str | None = None  # write a rerun recording of the episode here

    def __post_init__(self) -> None:
        if self.duration_s is not None and not (0.0 < self.duration_s <= 3600.0):
            raise ScenarioError(f"duration_s={self.duration_s} is outside (0, 3600] s")


@dataclass
class EpisodeResult:
    scenario: str
    method: str
    dsp_scaler: bool
    duration_s: float
    survived: bool
    fell_at_s: float | None
    fall_reason: str | None
    push: dict[str, float] | None
    pushes: list[dict[str, float]]
    # Peak pelvis displacement [m] along the (first) push's direction after it starts,
    # relative to where the pelvis was when it began; and where it ended up.
    push_peak_displacement_m: float | None
    push_final_displacement_m: float | None
    max_cp_error_m: float | None
    steps: list[dict[str, Any]]
    mpc_failures: int
    stepping_failures: int
    timing: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _record(recorder: Any, session: Session, tick: int) -> None:
    """Telemetry every tick (the recorder decimates); pushes at 200 Hz and as events."""
    sim = session.sim
    t = sim.time_s
    recorder.log_tick(session.telemetry)
    for push in sim.pushes:
        if push.start_s <= t < push.start_s + sim.dt_s:
            recorder.log_event(
                t,
                "push_start",
                f"{push.force_n:g} N at {push.direction_deg:g} deg for {push.duration_s:g} s",
            )
        elif push.end_s <= t < push.end_s + sim.dt_s:
            recorder.log_event(t, "push_end", f"{push.impulse_ns:g} N s delivered")
    if tick % 10 == 0 and any(p.active(t) for p in sim.pushes):
        recorder.log_push(t, sim.push_force(t), sim.pelvis_position())


def _duration(config: EpisodeConfig, session: Session) -> float:
    if config.duration_s is not None:
        return config.duration_s
    scenario = config.session.scenario
    if scenario == "stand":
        return 10.0
    if scenario == "walk":
        return 20.0
    end = session.walk_end_s()
    last_push = max((p.end_s for p in config.session.pushes), default=0.0)
    return max(end, last_push) + SETTLE_S


def run_episode(config: EpisodeConfig) -> EpisodeResult:
    session = Session(config.session)
    if config.rrd_path is None:
        return _run(config, session, None)
    from app.recorder import EpisodeRecorder, episode_metadata

    with EpisodeRecorder(config.rrd_path, episode_metadata(config.session)) as recorder:
        result = _run(config, session, recorder)
        recorder.log_footsteps(session.steps_report())
    return result


def _run(config: EpisodeConfig, session: Session, recorder: Any) -> EpisodeResult:
    sim = session.sim
    duration = _duration(config, session)
    first_push = config.session.pushes[0] if config.session.pushes else None

    n_ticks = int(round(duration / sim.dt_s))
    push_dir = None
    pelvis_at_push = None
    peak = 0.0
    max_cp_err = 0.0
    mpc_fail = 0
    step_fail = 0
    mpc_times: list[float] = []
    step_times: list[float] = []
    tick_s = np.empty(max(n_ticks, 1))
    ticks_run = 0
    wall0 = time.perf_counter()
    for i in range(n_ticks):
        t0 = time.perf_counter()
        session.tick()
        tick_s[i] = time.perf_counter() - t0
        ticks_run = i + 1
        tel = session.telemetry
        if recorder is not None:
            _record(recorder, session, i)
        if tel is not None:
            max_cp_err = max(max_cp_err, float(np.linalg.norm(tel.cp_xy - tel.cp_ref_xy)))
            if i % 40 == 0:
                mpc_times.append(tel.mpc_solve_time_s)
                mpc_fail += not tel.mpc_found
            if tel.f_opt_xy is not None:
                step_times.append(tel.stepping_solve_time_s)
                step_fail += not tel.stepping_found
        if first_push is not None and sim.time_s >= first_push.start_s:
            if pelvis_at_push is None:
                pelvis_at_push = sim.pelvis_position()
                f = first_push.force_vector()
                push_dir = f / max(float(np.linalg.norm(f)), 1e-12)
            assert push_dir is not None
            peak = max(peak, float((sim.pelvis_position() - pelvis_at_push) @ push_dir))
        if sim.fallen:
            if recorder is not None:
                recorder.log_event(sim.time_s, "fall", sim.fall_reason or "fell")
            break
    wall = time.perf_counter() - wall0

    final = None
    if pelvis_at_push is not None and push_dir is not None:
        final = float((sim.pelvis_position() - pelvis_at_push) @ push_dir)
    timing: dict[str, float] = {
        "wall_s": wall,
        "realtime_factor": sim.time_s / wall if wall > 0 else math.inf,
        "control_tick_p50_us": float(np.median(tick_s[:ticks_run]) * 1e6) if ticks_run else 0.0,
        "ticks": ticks_run,
    }
    if mpc_times:
        timing["mpc_solve_p50_ms"] = float(np.percentile(mpc_times, 50) * 1e3)
        timing["mpc_solve_p99_ms"] = float(np.percentile(mpc_times, 99) * 1e3)
    if step_times:
        timing["stepping_solve_p50_us"] = float(np.percentile(step_times, 50) * 1e6)
        timing["stepping_solve_p99_us"] = float(np.percentile(step_times, 99) * 1e6)
    pushes = [p.to_dict() for p in config.session.pushes]
    return EpisodeResult(
        scenario=config.session.scenario,
        method=config.session.method,
        dsp_scaler=config.session.dsp_scaler,
        duration_s=sim.time_s,
        survived=not sim.fallen,
        fell_at_s=sim.fell_at_s,
        fall_reason=sim.fall_reason,
        push=pushes[0] if pushes else None,
        pushes=pushes,
        push_peak_displacement_m=peak if pelvis_at_push is not None else None,
        push_final_displacement_m=final,
        max_cp_error_m=max_cp_err if session.walker is not None else None,
        steps=session.steps_report(),
        mpc_failures=mpc_fail,
        stepping_failures=step_fail,
        timing=timing,
    )
