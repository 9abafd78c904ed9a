"""One episode, start to end, with no wall-clock pacing: the unit of every batch experiment.

`run_episode(config)` is a pure function of a frozen, picklable config, so the CLI, tests and
sweep workers all run the identical code.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from app.core.pushes import Push
from app.core.session import SCENARIOS, ScenarioError, Session, SessionConfig
from controller.frames import wrap_angle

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
    t_dsp_s: float  # nominal double support
    wholebody_hz: float  # rate of the controller's whole-body layer (README, "Rates")
    # controller settings changed from their defaults (`--set`, app/core/overrides.py): {key: value}
    overrides: dict[str, Any]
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
    # MPC failures by the solver's status (or the fallback's reason), e.g. {"PIQP_MAX_ITER": 1}
    mpc_failure_statuses: dict[str, int]
    # Every MPC solve by the solver that answered it: {"ACTIVE_SET_SOLVED": n} when the
    # active set solved them all; "PIQP_SOLVED" counts its hand-overs to piqp (README, "The
    # MPC's solver"); failures appear under their status as above.
    mpc_solve_statuses: dict[str, int]
    stepping_failures: int
    # Sim time [s] from the first push on that each limit bound the MPC's or the stepping QP's
    # solution (controller/walking/limits.py names them), e.g. {"zmp_x": 0.12, "step_x": 0.3}
    limits_bound_s: dict[str, float]
    # The same over the pushed step only: from the push to the first landing after it (the
    # first SSP that ends), where what stopped a method is decided (docs/fidelity.md)
    limits_bound_pushed_step_s: dict[str, float]
    # Heading change of the pelvis over the episode, unwrapped [rad] (several turns > 2π)
    heading_turned_rad: float | None
    # sha256 of the final MjData.qpos + qvel bytes: two runs that agree here ended in the
    # same state bit for bit (a what-if's ghost against `pushlab run`, tests/test_whatif.py)
    final_state_sha256: str
    timing: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


BUDGET_EVERY_TICKS = 2000  # the real-time budget in the .rrd once per sim second


def push_point_xyz(session: Session, t_s: float) -> np.ndarray | None:
    """Where the push arrow in a recording ends at `t_s`: the point the newest acting push
    acts on (its body's CoM plus its offset, app/core/sim.py), None when none acts. The one
    place the headless runs and the lab take it from."""
    sim = session.sim
    active = sim.active_push(t_s)
    return None if active is None else sim.push_point(active)


def _record(recorder: Any, session: Session, tick: int, tick_wall_s: float) -> None:
    """Telemetry every tick (the recorder decimates); pushes at 200 Hz and as events."""
    sim = session.sim
    t = sim.time_s
    # The telemetry is built when read: only for the ticks the recorder keeps.
    recorder.log_tick(session.telemetry if recorder.samples_next_tick else None, tick_wall_s)
    for push in sim.pushes:
        if push.start_s <= t < push.start_s + sim.dt_s:
            recorder.log_event(t, "push_start", push.describe())
        elif push.end_s <= t < push.end_s + sim.dt_s:
            recorder.log_event(
                t,
                "push_end",
                f"{push.impulse_ns:g} N s (Δv {push.delta_v_mps:.3f} m/s) delivered to the "
                f"{push.body}",
            )
    if tick % 10 == 0:
        point = push_point_xyz(session, t)
        if point is not None:  # the arrow ends where the newest push acts
            recorder.log_push(t, sim.push_force(t), point)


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
        run = EpisodeRun(config, session)
        run.advance()
        return run.result()
    from app.core.recorder import EpisodeRecorder, episode_metadata

    with EpisodeRecorder(config.rrd_path, episode_metadata(config.session)) as recorder:
        recorder.attach_robot(session.sim, None if session.walker is None else session.walker.omega)
        run = EpisodeRun(config, session, recorder)
        run.advance()
        result = run.result()
        run.log_budget()
        recorder.log_footsteps(session.steps_report())
    return result


class EpisodeRun:
    """The loop of one episode, with everything it accumulates, advanced tick by tick.

    `run_episode` advances it to the end in one go. The sweep instead advances a push-free copy
    up to the push (`advance(until_s=...)`), keeps it, and forks every trial from it
    (app/batch/fork_at_push.py): so that a forked trial reports exactly what a full run does, every
    per-episode accumulator lives here, not in local variables.

    `push_start_s` is when the pelvis reference for the push displacement is taken: the first
    push's start by default; a push-free history passes the start of the pushes it will get.
    """

    def __init__(
        self,
        config: EpisodeConfig,
        session: Session,
        recorder: Any = None,
        *,
        push_start_s: float | None = None,
    ) -> None:
        self.config = config
        self.session = session
        self.recorder = recorder
        pushes = config.session.pushes
        if pushes and push_start_s is not None and push_start_s != pushes[0].start_s:
            raise ScenarioError(
                f"push_start_s={push_start_s} s contradicts the first push's start "
                f"{pushes[0].start_s} s; pass it only for a push-free config"
            )
        self.push_start_s = pushes[0].start_s if pushes else push_start_s
        self.n_ticks = int(round(_duration(config, session) / session.sim.dt_s))
        self.ticks_run = 0
        self.pelvis_at_push: np.ndarray | None = None
        self.peak_m = 0.0
        self.max_cp_err_m = 0.0
        self.mpc_failures = 0
        self.mpc_failure_statuses: dict[str, int] = {}
        self.mpc_solve_statuses: dict[str, int] = {}
        self._yaw_last = session.sim.pelvis_yaw_rad()
        self.turned_rad = 0.0
        self.stepping_failures = 0
        self.limits_bound_s: dict[str, float] = {}
        self.limits_bound_pushed_step_s: dict[str, float] = {}
        # The pushed step's window: "before" the push, "open" from it to the first landing
        # after it (the controller's phase leaves "ssp"), then "closed".
        self._pushed_step = "before"
        self._phase_last: str | None = None
        self.mpc_times_s: list[float] = []
        self.step_times_s: list[float] = []
        self.tick_s: list[float] = []
        # The controller refreshes its telemetry on whole-body ticks only (500 Hz by default);
        # the joint-servo ticks in between hand back the same object, counted once.
        self._last_summary: object | None = None
        self.wall_s = 0.0

    @property
    def finished(self) -> bool:
        return self.ticks_run >= self.n_ticks or self.session.sim.fallen

    def _push_dir(self) -> np.ndarray | None:
        pushes = self.config.session.pushes
        if not pushes:
            return None
        f = pushes[0].force_vector()
        return np.asarray(f / max(float(np.linalg.norm(f)), 1e-12))

    def advance(self, until_s: float | None = None, *, until_tick: int | None = None) -> None:
        """Tick until the end (fall or duration), or until sim time >= `until_s` [s], or until
        `until_tick` ticks have run in all.

        With `until_s` the last tick run is the last one that starts before `until_s`: a push
        starting at `until_s` has not acted yet. `until_tick` is for replaying a live episode's
        inputs at the ticks they came in (app/core/inputs.py).
        """
        session, sim, recorder = self.session, self.session.sim, self.recorder
        push_dir = self._push_dir()
        mpc_every = session.mpc_every_ticks  # the ticks the balance MPC solves on
        wall0 = time.perf_counter()
        while (
            not self.finished
            and (until_s is None or sim.time_s < until_s)
            and (until_tick is None or self.ticks_run < until_tick)
        ):
            i = self.ticks_run
            t0 = time.perf_counter()
            session.tick()
            tick_wall_s = time.perf_counter() - t0
            self.tick_s.append(tick_wall_s)
            self.ticks_run = i + 1
            summary = session.tick_summary
            if recorder is not None:
                _record(recorder, session, i, tick_wall_s)
                if (i + 1) % BUDGET_EVERY_TICKS == 0:
                    self.log_budget(wall0)
            if summary is not None and summary is not self._last_summary:
                self._last_summary = summary
                self.max_cp_err_m = max(self.max_cp_err_m, summary.cp_error_m)
                if i % mpc_every == 0:
                    self.mpc_times_s.append(summary.mpc_solve_time_s)
                    ss = self.mpc_solve_statuses
                    ss[summary.mpc_status] = ss.get(summary.mpc_status, 0) + 1
                    if not summary.mpc_found:
                        self.mpc_failures += 1
                        st = self.mpc_failure_statuses
                        st[summary.mpc_status] = st.get(summary.mpc_status, 0) + 1
                    yaw = sim.pelvis_yaw_rad()  # unwrapped at 50 Hz: < π between samples
                    self.turned_rad += wrap_angle(yaw - self._yaw_last)
                    self._yaw_last = yaw
                if summary.stepping_ran:
                    self.step_times_s.append(summary.stepping_solve_time_s)
                    self.stepping_failures += not summary.stepping_found
            if self.push_start_s is not None and sim.time_s >= self.push_start_s:
                if self.pelvis_at_push is None:
                    self.pelvis_at_push = sim.pelvis_position()
                # A push-free history (no direction yet) skips this only on the tick that takes
                # the reference, where the displacement is exactly 0 and the peak stays 0.0.
                if push_dir is not None:
                    disp = float((sim.pelvis_position() - self.pelvis_at_push) @ push_dir)
                    self.peak_m = max(self.peak_m, disp)
                # (nothing to count once the pushed step has landed and no limit binds)
                if summary is not None and (summary.limits or self._pushed_step != "closed"):
                    self._log_limits(summary.limits, summary.phase, sim.dt_s)
            if summary is not None:
                self._phase_last = summary.phase
            if sim.fallen:
                if recorder is not None:
                    recorder.log_event(sim.time_s, "fall", sim.fall_reason or "fell")
                break
        self.wall_s += time.perf_counter() - wall0

    def _log_limits(self, limits: tuple[str, ...], phase: str, dt_s: float) -> None:
        """Count one tick after the push: the limits on their bound, over the whole rest of
        the episode and, until the pushed step lands, over that step."""
        if self._pushed_step == "before":
            self._pushed_step = "open"
        elif self._pushed_step == "open" and self._phase_last == "ssp" and phase != "ssp":
            self._pushed_step = "closed"  # this tick is the landing's: the next step's
        for name in limits:
            self.limits_bound_s[name] = self.limits_bound_s.get(name, 0.0) + dt_s
            if self._pushed_step == "open":
                step = self.limits_bound_pushed_step_s
                step[name] = step.get(name, 0.0) + dt_s

    def log_budget(self, wall0: float | None = None) -> None:
        """The real-time budget so far into the recording: real-time factor (sim time over
        the wall time of this run's ticks, the recorder's own cost included), no dropped time
        (nothing is dropped without pacing), MPC failures by status."""
        if self.recorder is None:
            return
        wall_s = self.wall_s + (0.0 if wall0 is None else time.perf_counter() - wall0)
        sim_s = self.ticks_run * self.session.sim.dt_s
        rtf = sim_s / wall_s if wall_s > 0 else math.nan
        self.recorder.log_budget(self.session.time_s, rtf, 0.0, self.mpc_failure_statuses)

    def continue_as(self, config: EpisodeConfig) -> None:
        """Go on as the episode `config`: this run's session plus pushes not yet started.

        Used on a push-free history that stopped at `push_start_s`: the pushes must all start
        at or after it, and the first one exactly then (its displacement reference is taken).
        """
        pushes = config.session.pushes
        if not pushes:
            raise ScenarioError("continue_as needs a config with at least one push")
        if self.config.session.pushes:
            raise ScenarioError("continue_as applies to a push-free run; this one has pushes")
        if pushes[0].start_s != self.push_start_s:
            raise ScenarioError(
                f"first push starts at {pushes[0].start_s!r} s; this history stops at "
                f"{self.push_start_s!r} s"
            )
        late = [p.start_s for p in pushes if p.start_s < pushes[0].start_s]
        if late:
            raise ScenarioError(f"pushes at {late} s start before the first push")
        if config.rrd_path is not None or self.recorder is not None:
            raise ScenarioError("a recorded episode cannot be continued from a history")
        n_ticks = int(round(_duration(config, self.session) / self.session.sim.dt_s))
        if n_ticks < self.ticks_run:
            raise ScenarioError(
                f"episode of {n_ticks} ticks is shorter than the {self.ticks_run} already run"
            )
        self.session.adopt(config.session)
        self.config = config
        self.n_ticks = n_ticks

    def add_push(self, push: Push) -> None:
        """A push that arrives while the episode runs (a live episode's, replayed by
        app/core/inputs.py): from here on the run is the one of `config` plus `push`, as if
        the push had been in its config from the start (it has not acted yet: refused if it
        starts before the next tick). Pushes that ended are dropped from the simulation
        first, as the live lab does (app/lab/loop.py), which does not change the force."""
        if push.start_s <= self.session.last_tick_start_s:
            raise ScenarioError(
                f"push start_s={push.start_s} s would have acted on the tick at "
                f"{self.session.last_tick_start_s} s already run; allowed: after it"
            )
        session = dataclasses.replace(
            self.config.session, pushes=(*self.config.session.pushes, push)
        )
        self.config = dataclasses.replace(self.config, session=session)
        if self.push_start_s is None:
            self.push_start_s = push.start_s
            if self.session.sim.time_s >= push.start_s and self.pelvis_at_push is None:
                # A full run took the displacement reference after the tick that reached the
                # push's start, i.e. in the state we stand in now (a push starting 'now').
                self.pelvis_at_push = self.session.sim.pelvis_position()
        self.session.sim.forget_finished_pushes()
        self.session.add_push(push)

    def final_qpos_qvel(self) -> tuple[bytes, bytes]:
        """The simulation's generalized position and velocity now, as raw float64 bytes."""
        data = self.session.sim.data
        return data.qpos.tobytes(), data.qvel.tobytes()

    def result(self) -> EpisodeResult:
        config, session, sim = self.config, self.session, self.session.sim
        push_dir = self._push_dir()
        final = None
        if self.pelvis_at_push is not None and push_dir is not None:
            final = float((sim.pelvis_position() - self.pelvis_at_push) @ push_dir)
        wall, ticks = self.wall_s, self.ticks_run
        timing: dict[str, float] = {
            "wall_s": wall,
            "realtime_factor": sim.time_s / wall if wall > 0 else math.inf,
            "control_tick_p50_us": float(np.median(self.tick_s) * 1e6) if ticks else 0.0,
            "ticks": ticks,
        }
        if self.mpc_times_s:
            timing["mpc_solve_p50_ms"] = float(np.percentile(self.mpc_times_s, 50) * 1e3)
            timing["mpc_solve_p99_ms"] = float(np.percentile(self.mpc_times_s, 99) * 1e3)
        if self.step_times_s:
            timing["stepping_solve_p50_us"] = float(np.percentile(self.step_times_s, 50) * 1e6)
            timing["stepping_solve_p99_us"] = float(np.percentile(self.step_times_s, 99) * 1e6)
        pushes = [p.to_dict() for p in config.session.pushes]
        has_push_ref = self.pelvis_at_push is not None and push_dir is not None
        return EpisodeResult(
            scenario=config.session.scenario,
            method=config.session.method,
            dsp_scaler=config.session.dsp_scaler,
            t_dsp_s=config.session.t_dsp_s,
            wholebody_hz=config.session.wholebody_hz,
            overrides=dict(config.session.overrides),
            duration_s=sim.time_s,
            survived=not sim.fallen,
            fell_at_s=sim.fell_at_s,
            fall_reason=sim.fall_reason,
            push=pushes[0] if pushes else None,
            pushes=pushes,
            push_peak_displacement_m=self.peak_m if has_push_ref else None,
            push_final_displacement_m=final,
            max_cp_error_m=self.max_cp_err_m if session.walker is not None else None,
            steps=session.steps_report(),
            mpc_failures=self.mpc_failures,
            mpc_failure_statuses=dict(self.mpc_failure_statuses),
            mpc_solve_statuses=dict(self.mpc_solve_statuses),
            stepping_failures=self.stepping_failures,
            limits_bound_s={k: round(v, 6) for k, v in sorted(self.limits_bound_s.items())},
            limits_bound_pushed_step_s={
                k: round(v, 6) for k, v in sorted(self.limits_bound_pushed_step_s.items())
            },
            heading_turned_rad=self.turned_rad if session.walker is not None else None,
            final_state_sha256=hashlib.sha256(b"".join(self.final_qpos_qvel())).hexdigest(),
            timing=timing,
        )
