"""The live lab's loop: one Session in one thread, paced to wall time, driven by queued commands.

Why a queue: viser callbacks run in viser's thread pool and HTTP handlers in uvicorn's, but
MuJoCo's data and the controller belong to one thread (piqp and pinocchio hold the GIL, and a
half-applied command would break determinism). So every outside request is a small frozen
command (app/lab/commands.py) put on a deque; the loop drains it *between ticks* and nothing
else touches the sim.

Pacing (mjlab's viewer loop): a sim-time budget accumulates wall time × speed; the loop runs
ticks while the budget lasts, at most `max_burst_wall_s` of wall time per burst, then throws
away any budget beyond `max_backlog_s` (0.1 s) — a short stall is caught up, but a sim
slower than real time runs as fast as it can and reports its real-time factor, it never
builds a longer backlog to catch up on later.

State out: at ~30 Hz the loop publishes an immutable `LabSnapshot` (app/lab/snapshot.py: geom
poses, markers, a JSON-able info dict); a lock-guarded ring (app/lab/plots.py) keeps a few
seconds of decimated telemetry for the plots. Readers (viser UI, FastAPI) only ever read
those. What became of each push: app/lab/push_log.py. Each episode is recorded to its own
.rrd (app/lab/recording.py).
"""

from __future__ import annotations

import collections
import dataclasses
import gc
import logging
import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from app.core.contact_forces import sole_contact_forces
from app.core.episode import SETTLE_S, push_point_xyz
from app.core.inputs import Input, PushInput, WalkInput
from app.core.pushes import Push, PushError
from app.core.robot_bodies import robot_mass_kg
from app.core.session import Session, SessionConfig, scenario_pushes
from app.lab import malloc
from app.lab.commands import (
    PAPER_FIGURES,
    Command,
    CompareCommand,
    CompareWith,
    ConfigCommand,
    LabError,
    NotFound,
    PaperCommand,
    PlayCommand,
    PushCommand,
    RateLimited,
    ReplayCommand,
    ResetCommand,
    SpeedCommand,
    StepCommand,
    Ticket,
    WalkCommand,
    rate_kind,
    rate_message,
    variant_label,
)
from app.lab.config import LabConfig
from app.lab.plots import PaperRing, PlotRing, ghost_row
from app.lab.push_log import OPEN_OUTCOMES, PUSH_SETTLE_S, PushRecord
from app.lab.rate_limit import TokenBucket
from app.lab.recording import EpisodeRecording, RecorderFactory, make_recorder
from app.lab.recordings import list_recordings, recording_file
from app.lab.scene import support_polygon_xy
from app.lab.snapshot import LabSnapshot, LoopStats, budget_info, markers, settings_json
from app.lab.whatif import GHOST_LINGER_S, GhostRun, WhatIfPool
from app.lab.whatif_worker import state_sha
from controller.capture_region import region_of_telemetry, step_box_corners_xy
from controller.methods import method_names
from controller.telemetry import Telemetry, TickSummary

log = logging.getLogger(__name__)

# Pushes whose live trace (the what-if plots' live line) is kept: ~250 rows of 8 floats each.
TRACES_KEPT = 5
BUDGET_EVERY_WALL_S = 1.0  # the real-time budget into the recording once a wall second
# /api/state's and the UI's budget (percentiles of ~4500 timings, ~0.3 ms) at 2 Hz, not at the
# snapshot's 30 Hz: the loop thread's time is the simulation's.
BUDGET_INFO_EVERY_WALL_S = 0.5


def settle_heap() -> float:
    """Collect once, then freeze what survives (gc.freeze): the cyclic GC's full passes then
    only scan objects made since, instead of the ~10^5 objects of the app, viser and the
    session — a full pass over those took ~35 ms, a stall the loop turned into dropped sim
    time (`pushlab bench --lab`: real-time factor 0.965 -> 0.987 with a browser connected).
    Unfreezing first lets the previous episode's garbage go (measured: with recording off,
    80 episodes of resets leave the RSS flat, so the freeze itself keeps nothing). Then the
    C heap gives its free pages back (app/lab/malloc.py `trim`). Called by `serve()` at
    start-up and by the loop at each reset (the robot is standing then); returns its wall
    time [s]."""
    t0 = time.perf_counter()
    gc.unfreeze()
    gc.collect()
    gc.freeze()
    malloc.trim()
    return time.perf_counter() - t0


class Lab:
    """One live simulation. `start()` the loop thread, `submit()` commands, read `snapshot`."""

    def __init__(
        self, config: LabConfig | None = None, recorder_factory: RecorderFactory | None = None
    ) -> None:
        self.config = cfg = config or LabConfig()
        ConfigCommand(cfg.method, cfg.dsp_scaler, cfg.t_dsp_s).validate()
        SpeedCommand(cfg.speed).validate()
        for name, value, lo in (
            ("max_recordings", cfg.max_recordings, 1),
            ("max_recordings_mb", cfg.max_recordings_mb, 0.0),
            ("min_free_disk_mb", cfg.min_free_disk_mb, 0.0),
            ("max_recording_s", cfg.max_recording_s, 1.0),
            ("max_queued_commands", cfg.max_queued_commands, 1),
            ("pushes_listed", cfg.pushes_listed, 1),
        ):
            if not value >= lo:
                raise LabError(f"LabConfig.{name}={value!r} is outside the allowed range >= {lo}")
        self.recordings_dir = Path(cfg.recordings_dir).resolve()
        self._commands: collections.deque[Ticket] = collections.deque()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._ring = PlotRing(cfg.ring_s, cfg.ring_every_ticks)
        # Loop-thread state (read by others only through the snapshot):
        self._settings: dict[str, Any] = {
            "method": cfg.method,
            "dsp_scaler": cfg.dsp_scaler,
            "t_dsp_s": cfg.t_dsp_s,
            "overrides": (),
        }
        self._pending: dict[str, Any] = {}
        self._walk = WalkCommand()
        self.speed = cfg.speed
        self.playing = True
        self._step_ticks = 0
        self._episode = 0
        self._pushes: collections.deque[PushRecord] = collections.deque(maxlen=cfg.pushes_listed)
        self._push_seq = 0  # pushes since the lab started (also their ids)
        self._pushes_in_episode = 0
        self._buckets = {
            kind: TokenBucket(rate, max(1.0, rate))
            for kind, rate in (
                ("push", cfg.max_pushes_per_s),
                ("reset", cfg.max_resets_per_s),
                ("command", cfg.max_commands_per_s),
            )
        }
        self._events: collections.deque[dict[str, Any]] = collections.deque(maxlen=30)
        self._errors: collections.deque[float] = collections.deque(maxlen=10)
        self.last_error: str | None = None
        self._fall_wall_s: float | None = None
        self._recording = EpisodeRecording(
            self.recordings_dir, recorder_factory or make_recorder, self._not_recording
        )
        self._stats = LoopStats()
        self._seq = 0
        self._last_step_index = -1
        self._planned_landing: tuple[int, tuple[float, float]] | None = None
        # What-ifs (app/lab/whatif.py): this episode's inputs, the UI's "compare with", the
        # ghost runs to start once the commands being drained are all applied, paper mode.
        self._whatif = WhatIfPool(cfg.whatif_nice, cfg.whatif_keep)
        self._inputs: list[Input] = []
        self._compare: CompareWith | None = None
        self._compare_label: str | None = None  # its name in /api/state and the UI
        self._ghost_jobs: list[dict[str, Any]] = []
        self._tick_sent_wall_s = 0.0
        self._next_budget_wall_s = 0.0
        self._budget_summary: TickSummary | None = None
        self._budget_info: dict[str, Any] | None = None
        self._budget_info_wall_s = -math.inf
        # /api/state's lag and tick percentiles, refreshed with the budget (2 Hz): at the
        # snapshot's 30 Hz they were ~3 % of the loop thread's samples (py-spy, soak)
        self._timing_pct: dict[str, float] = {}
        self._paper_next: tuple[str, CompareWith | None] | None = None
        self.paper: str | None = None  # the paper figure this episode runs ("3a", "4a")
        self._paper_ring = PaperRing()
        self.session: Session = self._new_session()
        self.snapshot: LabSnapshot = self._make_snapshot()

    # -- public, any thread ------------------------------------------------------------------
    def submit(self, command: Command, source: str = "api") -> Ticket:
        """Validate (raising PushError/LabError with the value and range) and queue; beyond
        the command rates or with the queue full, RateLimited (with how long to wait)."""
        validate = getattr(command, "validate", None)
        if validate is not None:
            validate()
        cfg = self.config
        if len(self._commands) >= cfg.max_queued_commands:
            raise RateLimited(
                f"{len(self._commands)} commands are waiting for the simulation loop "
                f"(at most {cfg.max_queued_commands}); try again shortly",
                retry_after_s=0.5,
            )
        kind = rate_kind(command)
        wait_s = self._buckets[kind].take()
        if wait_s > 0.0:
            raise RateLimited(rate_message(kind, cfg, wait_s), retry_after_s=wait_s)
        ticket = Ticket(command)
        ticket.result["source"] = source
        self._commands.append(ticket)
        self._wake.set()
        return ticket

    def rate_wait_s(self, kind: str) -> float:
        """Seconds until a command of `kind` ('push', 'reset', 'command') would be accepted
        by its rate limit (0.0: now); spends nothing (for refusing early and cheaply)."""
        return self._buckets[kind].wait_s()

    def start(self) -> None:
        if self._thread is not None:
            return
        if self.config.whatif_warm:
            self._whatif.start()
        self._thread = threading.Thread(target=self._run, name="pushlab-lab-loop", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the loop and close the current recording (a complete file).

        The loop thread closes the recording itself as it exits (it owns the recorder, and
        may be mid-flush when the signal comes); this thread only closes it when no loop
        ran. A loop that does not stop in `timeout_s` is left alone rather than raced."""
        self._stop.set()
        self._wake.set()
        thread = self._thread
        if thread is not None:
            thread.join(timeout_s)
            if thread.is_alive():
                log.error("the lab loop did not stop within %g s; not closing under it", timeout_s)
                return
            self._thread = None
        self._whatif.stop()
        self._close_recording("shutdown")

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def whatif(self) -> WhatIfPool:
        """The what-if worker and its ghosts (read-only for the UI and the API)."""
        return self._whatif

    def push_trace(self, push_id: int) -> list[tuple[float, ...]]:
        """The live run's trace of push `push_id` (TRACE_COLUMNS rows; [] if not listed)."""
        rec = next((r for r in self._pushes if r.id == push_id), None)
        return [] if rec is None else list(rec.trace)

    def paper_ring(self) -> dict[str, np.ndarray]:
        """Paper mode's traces of this episode (app/lab/plots.py `PaperRing.read`)."""
        return self._paper_ring.read()

    def ring(self) -> dict[str, np.ndarray]:
        """The plot history of this episode, oldest first (app/lab/plots.py `PlotRing.read`)."""
        return self._ring.read()

    @property
    def recording_path(self) -> Path | None:
        """The .rrd being written for this episode, if any."""
        return self._recording.path

    @property
    def recording_error(self) -> str | None:
        """Why the current episode is not being recorded (None while it is, or with record
        off)."""
        return self._recording.error

    def recordings(self) -> list[dict[str, Any]]:
        """Our .rrd files, newest first (app/lab/recordings.py `list_recordings`)."""
        current = self.recording_path.name if self.recording_path is not None else None
        return list_recordings(self.recordings_dir, current)

    def recording_file(self, name: str) -> Path | None:
        """The path of one of our recordings, or None for anything else (no path tricks)."""
        return recording_file(self.recordings_dir, name)

    # -- the loop ----------------------------------------------------------------------------
    def _run(self) -> None:
        log.info("lab loop started (speed ×%g)", self.speed)
        try:
            self._loop()
        finally:
            self._close_recording("shutdown")  # the owner closes: it may be mid-flush
            log.info("lab loop stopped")

    def _loop(self) -> None:
        cfg = self.config
        dt = self.session.sim.dt_s
        snap_every = 1.0 / cfg.snapshot_hz
        budget = 0.0
        wall_prev = time.perf_counter()
        next_snap = wall_prev
        while not self._stop.is_set():
            try:
                self._drain()
                now = time.perf_counter()
                if self.playing:
                    budget += (now - wall_prev) * self.speed
                wall_prev = now
                burst_end = now + cfg.max_burst_wall_s
                while self._step_ticks > 0 and time.perf_counter() < burst_end:
                    self._tick()
                    self._step_ticks -= 1
                    self._drain()
                while self.playing and budget >= dt and time.perf_counter() < burst_end:
                    self._tick()
                    budget -= dt
                    if self._commands:
                        self._drain()
                if not self.playing:
                    budget = 0.0
                elif budget > cfg.max_backlog_s:
                    # Slower than real time: drop what we could not do, never catch up later.
                    self._stats.dropped_sim_s += budget - cfg.max_backlog_s
                    budget = cfg.max_backlog_s
                self._stats.lag_s.append(budget if self.playing else 0.0)
                now = time.perf_counter()
                w = self._stats.rtf_window
                if not w or now - w[-1][0] >= 0.05:
                    w.append((now, self._stats.sim_total_s))
                self._housekeeping(now)
                if now >= next_snap:
                    self.snapshot = self._make_snapshot()
                    next_snap = max(next_snap + snap_every, now)
                # Sleep until a couple of ticks are owed, the next snapshot, or a command.
                owed = (4 * dt - budget) / self.speed if self.playing else snap_every
                pause = min(max(owed, 0.0), next_snap - now, snap_every)
                if pause > 2e-4 and not self._step_ticks:
                    self._wake.wait(pause)
                    self._wake.clear()
            except Exception as exc:  # noqa: BLE001 — the loop must never die
                self._on_error(exc)
                budget = 0.0
                wall_prev = time.perf_counter()

    def _tick(self) -> None:
        session = self.session
        rec = self._pushes[-1] if self._pushes else None
        t0 = time.perf_counter()
        session.tick()
        t1 = time.perf_counter()
        stats = self._stats
        stats.tick_s.append(t1 - t0)
        stats.sim_total_s += session.sim.dt_s
        summary = session.tick_summary
        if summary is not None and summary is not self._budget_summary:
            self._budget_summary = summary  # a new one on whole-body ticks only: count each once
            if (session.ticks - 1) % session.mpc_every_ticks == 0:
                stats.mpc_s.append(summary.mpc_solve_time_s)
            if summary.stepping_ran:
                stats.stepping_s.append(summary.stepping_solve_time_s)
        if (
            rec is not None
            and rec.first_force_wall_s is None
            and rec.push.start_s <= (session.time_s - session.sim.dt_s)
        ):
            rec.first_force_wall_s = t1
        recorder = self._recording.recorder
        if recorder is not None:
            # decimates by itself, never raises; the telemetry is built only for its samples
            tel = session.telemetry if recorder.samples_next_tick else None
            recorder.log_tick(tel, t1 - t0)
        if session.ticks % self.config.ring_every_ticks == 0:
            tel = session.telemetry
            if tel is not None:
                self._sample(tel)
        if session.sim.fallen and self._fall_wall_s is None:
            self._fall_wall_s = t1
            text = f"fell at t={session.sim.fell_at_s:.3f} s: {session.sim.fall_reason}"
            log.warning("episode %d %s", self._episode, text)
            self._event("fall", text)

    def _sample(self, tel: Telemetry) -> None:
        """100 Hz: plot ring, recording, per-step log, push outcome."""
        self._ring.add(tel)
        recorder = self._recording.recorder
        if recorder is not None and self.session.sim.pushes:
            force = self.session.sim.push_force(tel.time_s)
            point = push_point_xyz(self.session, tel.time_s)
            if np.any(force != 0.0) and point is not None:
                recorder.log_push(tel.time_s, force, point)
        k = tel.step_index
        if k != self._last_step_index:
            if self._last_step_index >= 0:
                self._log_step(self._last_step_index, tel.dsp_s)
            self._last_step_index = k
            sched = getattr(self.session, "schedule", None)
            if sched is not None and 0 <= k < sched.n_steps:
                # The landing as planned when the step began, before the stepping QP moves it.
                self._planned_landing = (k, sched.landing_xy(k))
        self._update_push_outcome(tel)
        if self._pushes:
            rec = self._pushes[-1]
            if rec.episode == self._episode and (
                rec.outcome in OPEN_OUTCOMES or rec.ghost_ids and len(rec.trace) < 400
            ):
                rec.trace.append(ghost_row(self.session.ticks, tel))
        if self.paper is not None:
            self._paper_ring.add(tel, self.session.sim)

    def _log_step(self, k: int, dsp_s: float) -> None:
        sched = getattr(self.session, "schedule", None)
        if sched is None or not (0 <= k < sched.n_steps):
            return
        st = sched.step(k)
        nxt = sched.step(k + 1) if k + 1 < sched.n_steps else None
        t_dsp = st.t_dsp_out_s + (nxt.t_dsp_in_s if nxt is not None else st.t_dsp_out_s)
        self._ring.add_step(k, st.t_ssp_s, t_dsp, dsp_s)

    def _update_push_outcome(self, tel: Telemetry) -> None:
        if not self._pushes:
            return
        event = self._pushes[-1].follow(
            tel,
            fallen=self.session.sim.fallen,
            schedule=getattr(self.session, "schedule", None),
            planned_landing=self._planned_landing,
        )
        if event is not None:
            rec = self._pushes[-1]
            if rec.outcome == "fell":
                rec.fell_at_s = self.session.sim.fell_at_s
            self._event("push", event)

    def _housekeeping(self, now: float) -> None:
        self._check_recording(now)
        if now >= self._next_budget_wall_s:
            self._next_budget_wall_s = now + BUDGET_EVERY_WALL_S
            self._log_budget()
        if self._whatif.started:
            if now - self._tick_sent_wall_s >= 0.05:  # the worker follows at 20 Hz
                self._tick_sent_wall_s = now
                self._whatif.live_tick(self._episode, self.session.ticks)
            self._log_finished_ghosts()
        if self._fall_wall_s is not None and now - self._fall_wall_s >= self.config.fall_reset_s:
            self._reset("auto reset after a fall")

    # -- commands ----------------------------------------------------------------------------
    def _drain(self) -> None:
        if not self._commands:
            return
        done: list[tuple[Ticket, str | None, dict[str, Any]]] = []
        while self._commands:
            ticket = self._commands.popleft()
            error: str | None = None
            result: dict[str, Any] = {}
            try:
                result = self._apply(ticket) or {}
                result.update(applied_tick=self.session.ticks, applied_time_s=self.session.time_s)
            except (PushError, LabError, ValueError, RuntimeError) as exc:
                log.warning("command %s refused: %s", ticket.command, exc)
                error = str(exc)
                ticket.error_kind = type(exc)
            except Exception as exc:  # noqa: BLE001
                log.exception("command %s failed", ticket.command)
                error = f"{type(exc).__name__}: {exc}"
            done.append((ticket, error, result))
        # Ghosts go to the worker once every command of this drain is applied and logged: an
        # input applied on the same tick after the push must reach the worker before the fork.
        self._start_ghosts()
        for _, _, result in done:
            pushed = result.get("push")
            if pushed is not None:  # the answer to a what-if names its ghost
                rec = next((r for r in self._pushes if r.id == pushed["id"]), None)
                pushed["ghosts"] = [] if rec is None else list(rec.ghost_ids)
        # Publish first, so a reader right after `ticket.wait()` sees the command's effect.
        self.snapshot = self._make_snapshot()
        for ticket, error, result in done:
            ticket.finish(error, **result)

    def _apply(self, ticket: Ticket) -> dict[str, Any] | None:
        cmd = ticket.command
        if isinstance(cmd, PushCommand):
            return self._apply_push(cmd, ticket)
        if isinstance(cmd, ConfigCommand):
            changes = {
                k: v
                for k, v in (
                    ("method", cmd.method),
                    ("dsp_scaler", cmd.dsp_scaler),
                    ("t_dsp_s", cmd.t_dsp_s),
                    ("overrides", None if cmd.overrides is None else cmd.parsed_overrides()),
                )
                if v is not None
            }
            self._pending.update(changes)
            if cmd.apply == "now" and self._pending:
                self._reset(f"config change {changes}")
                return {"applied": "now", "episode": self._episode}
            self._event("config", f"pending until the next reset: {self._pending}")
            return {"applied": "at next reset", "pending": settings_json(self._pending)}
        if isinstance(cmd, WalkCommand):
            tick = self.session.ticks
            out = self._apply_walk(cmd)
            if not out.get("restarted"):  # a restart begins a new episode: not an input
                vel = (cmd.vx_mps, cmd.vy_mps, cmd.yaw_rate_radps)
                self._log_input(WalkInput(tick, cmd.mode, vel))
            return out
        if isinstance(cmd, ReplayCommand):
            return self._apply_replay(cmd)
        if isinstance(cmd, CompareCommand):
            self._compare = cmd.compare_with
            self._follow()
            return {"compare_with": self._compare_label}
        if isinstance(cmd, PaperCommand):
            self._paper_next = (cmd.figure, cmd.compare_with)
            self._reset(f"paper mode: Fig. {cmd.figure}")
            return {"paper": cmd.figure, "episode": self._episode}
        if isinstance(cmd, ResetCommand):
            self._reset(cmd.reason)
            return {"episode": self._episode}
        if isinstance(cmd, PlayCommand):
            self.playing = bool(cmd.playing)
            return {"playing": self.playing}
        if isinstance(cmd, StepCommand):
            self.playing = False
            self._step_ticks += cmd.ticks
            return {"ticks": cmd.ticks}
        if isinstance(cmd, SpeedCommand):
            self.speed = float(cmd.speed)
            return {"speed": self.speed}
        raise LabError(f"command {cmd!r} is not a lab command")

    def _apply_push(self, cmd: PushCommand, ticket: Ticket) -> dict[str, Any]:
        session = self.session
        t = session.time_s
        start = t
        if cmd.timing == "ssp":
            start = self._ssp_time(t, cmd.remaining_fraction)
        elif cmd.chain and self._pushes and self._pushes[-1].episode == self._episode:
            start = max(t, self._pushes[-1].push.end_s)
        push = cmd.push(start)
        # A live episode can last hours: the sim only keeps the pushes still to act (it sums
        # them every tick), the lab counts the rest.
        session.sim.forget_finished_pushes()
        session.add_push(push)
        self._push_seq += 1
        self._pushes_in_episode += 1
        if self._pushes and self._pushes[-1].outcome in OPEN_OUTCOMES:
            self._pushes[-1].outcome = "superseded"
        for old in list(self._pushes)[:-TRACES_KEPT]:
            old.trace.clear()  # the plots overlay the newest pushes only
        rec = PushRecord(
            self._push_seq,
            push,
            str(ticket.result.get("source", "api")),
            cmd.timing,
            ticket.submitted_wall_s,
        )
        self._pushes.append(rec)
        rec.episode, rec.tick = self._episode, session.ticks
        rec.state_sha = state_sha(session.sim.data)
        self._event("push", f"push {rec.id}: {push.describe()} from t={start:.3f} s")
        self._log_input(PushInput(session.ticks, push, rec.id))
        if cmd.compare_with is not None:
            self._ghost_jobs.append({"rec": rec, "compare": cmd.compare_with, "kind": "what-if"})
        return {"push": rec.to_dict()}

    # -- what-ifs and replays (app/lab/whatif.py) ------------------------------------------
    def _log_input(self, inp: Input) -> None:
        self._inputs.append(inp)
        self._whatif.add_inputs(self._episode, [inp])

    def _variant(
        self, compare: CompareWith, base: SessionConfig | None = None
    ) -> tuple[SessionConfig, str]:
        try:
            variant = compare.variant(base or self.session.config)
        except ValueError as exc:
            raise LabError(f"compare_with: {exc}") from None
        return variant, variant_label(variant, base or self.session.config)

    def _follow(self, base: SessionConfig | None = None) -> None:
        """Keep the "compare with" controller's history of this episode warm in the worker."""
        self._compare_label = (
            None if self._compare is None else self._variant(self._compare, base)[1]
        )
        if self._compare is None:
            if self._whatif.started:
                self._whatif.follow(self._episode, [])
            return
        variant, _ = self._variant(self._compare, base)
        self._whatif.follow(self._episode, [variant])

    def _start_ghost(
        self,
        rec: PushRecord,
        compare: CompareWith,
        kind: str,
        push: Push | None = None,
    ) -> GhostRun:
        variant, label = self._variant(compare)
        own_push = push is not None and push != rec.push
        push = push or rec.push
        end_s = push.end_s + PUSH_SETTLE_S + 0.05
        if self.paper is not None and rec.tick == 0:
            # The paper's run lasts as `pushlab run --scenario paper-fig…` does.
            end_s = max(self.session.walk_end_s(), push.end_s) + SETTLE_S
        same_settings = variant == self.session.config and not own_push
        ghost = self._whatif.submit(
            label,
            settings_json(
                {
                    "method": variant.method,
                    "dsp_scaler": variant.dsp_scaler,
                    "t_dsp_s": variant.t_dsp_s,
                    "overrides": variant.overrides,
                }
            ),
            episode=self._episode,
            variant=variant,
            fork_tick=rec.tick,
            push=push,
            push_id=rec.id,
            end_s=end_s,
            kind=kind,
            extra_push=own_push,
            live_sha=rec.state_sha if same_settings else None,
        )
        rec.ghost_ids.append(ghost.id)
        self._event("whatif", f"{kind} {ghost.id} of push {rec.id} on {label}")
        return ghost

    def _start_ghosts(self) -> None:
        jobs, self._ghost_jobs = self._ghost_jobs, []
        for job in jobs:
            try:
                self._start_ghost(**job)
            except Exception as exc:  # noqa: BLE001 - a what-if never stops the live loop
                log.exception("what-if of push %d not started", job["rec"].id)
                self._event("error", f"what-if of push {job['rec'].id} not started: {exc}")

    def _apply_replay(self, cmd: ReplayCommand) -> dict[str, Any]:
        rec = next(
            (r for r in self._pushes if r.id == cmd.push_id and r.episode == self._episode), None
        )
        if rec is None:
            ids = [r.id for r in self._pushes if r.episode == self._episode]
            raise NotFound(
                f"push_id={cmd.push_id} is not a push of this episode (episode "
                f"{self._episode}); its pushes: {ids or 'none yet'}"
            )
        p = rec.push
        # The same body, point and profile; replace() validates the new values again.
        push = dataclasses.replace(
            p,
            force_n=p.force_n if cmd.force_n is None else cmd.force_n,
            direction_deg=p.direction_deg if cmd.direction_deg is None else cmd.direction_deg,
            duration_s=p.duration_s if cmd.duration_s is None else cmd.duration_s,
        )
        ghost = self._start_ghost(rec, cmd.compare_with, "replay", push)
        return {"ghost": ghost.to_dict()}

    def _log_finished_ghosts(self) -> None:
        """A finished ghost of this episode goes into its .rrd under ghost/<id>-<label>/."""
        recorder = self._recording.recorder
        for g in self._whatif.ghosts():
            if g.logged or not g.finished:
                continue
            g.logged = True
            if g.job.episode != self._episode:
                continue
            out = g.outcome or {}
            text = f"push {g.job.push_id} {g.job.kind} on {g.label}: " + (
                f"failed: {g.error}" if g.error else str(out.get("outcome"))
            )
            self._event("whatif", text)
            log_ghost = getattr(recorder, "log_ghost", None)
            if log_ghost is not None and g.samples:
                name = f"{g.id}-{g.label.replace(' ', '_').replace('/', '_')}"
                log_ghost(name, g.samples, g.steps, text)

    def _ghost_view(self, t: float) -> tuple[dict[str, Any] | None, Any]:
        """The ghost to show now (the newest of this episode) as a dict, and its frame."""
        ghosts = [g for g in self._whatif.ghosts() if g.job.episode == self._episode]
        if not ghosts:
            return None, None
        g = ghosts[-1]
        info = g.to_dict()
        rec = next((r for r in self._pushes if r.id == g.job.push_id), None)
        info["live"] = None if rec is None else rec.to_dict()
        span = g.span_s()
        frame = None
        if span is not None:
            if g.display_offset_s is None:
                # A what-if is shown at the live robot's own time; a replay from now on, and
                # so is a what-if that came in late (its worker was starved): delayed, whole.
                ahead = g.job.kind == "what-if" and span[1] >= t
                g.display_offset_s = 0.0 if ahead else t - span[0]
            info["shown_behind_live_s"] = g.display_offset_s
            shown = t - g.display_offset_s
            if shown <= span[1] + GHOST_LINGER_S:
                frame = g.frame_at(shown)
            info["shown_at_s"] = shown
        return info, frame

    def _ssp_time(self, t: float, remaining: float) -> float:
        sched = getattr(self.session, "schedule", None)
        if sched is None:
            raise LabError("timing='ssp' needs a walking episode (this one has no steps)")
        k = max(sched.locate(t).k, 0)
        for kk in (k, k + 1, k + 2):
            if kk >= sched.n_steps:
                break
            start = sched.t_ssp_start_s(kk) + (1.0 - remaining) * sched.step(kk).t_ssp_s
            if start >= t:
                return start
        raise LabError("no single support ahead: the walk has ended (walk again or reset)")

    def _apply_walk(self, cmd: WalkCommand) -> dict[str, Any]:
        walker = self.session.walker
        self._walk = cmd
        if cmd.mode == "stop":
            if walker is not None:
                walker.stop_walking()
            return {"walking": "stop"}
        vel = (
            (0.0, 0.0, 0.0)
            if cmd.mode == "in_place"
            else (
                cmd.vx_mps,
                cmd.vy_mps,
                cmd.yaw_rate_radps,
            )
        )
        if walker is None or walker.walking_stopped:
            self._reset("walking again after a stop")
            return {"walking": cmd.mode, "restarted": True}
        try:
            walker.command_walk(*vel)
        except RuntimeError:  # a stop is pending in the planner: start afresh
            self._reset("walking again after a stop")
            return {"walking": cmd.mode, "restarted": True}
        return {"walking": cmd.mode}

    # -- episodes ----------------------------------------------------------------------------
    def _session_config(self) -> SessionConfig:
        if self._paper_next is not None:
            # As `pushlab run --scenario paper-fig3a|paper-fig4a` builds it (app/cli/run.py).
            scenario = PAPER_FIGURES[self._paper_next[0]]
            paper = SessionConfig(
                scenario=scenario,
                method="proposed",
                dsp_scaler=self._paper_next[0] == "4a",
                wholebody_hz=self.config.wholebody_hz,
            )
            return dataclasses.replace(paper, pushes=scenario_pushes(scenario, paper))
        walk = self._walk if self._walk.mode != "stop" else WalkCommand()
        moving = walk.mode == "velocity"
        return SessionConfig(
            scenario="walk",
            method=str(self._settings["method"]),
            dsp_scaler=bool(self._settings["dsp_scaler"]),
            t_dsp_s=float(self._settings["t_dsp_s"]),
            overrides=tuple(self._settings["overrides"]),
            vx_mps=walk.vx_mps if moving else 0.0,
            vy_mps=walk.vy_mps if moving else 0.0,
            yaw_rate_radps=walk.yaw_rate_radps if moving else 0.0,
            wholebody_hz=self.config.wholebody_hz,
        )

    def _new_session(self) -> Session:
        self._settings.update(self._pending)
        self._pending = {}
        if self._walk.mode == "stop":
            self._walk = WalkCommand()
        try:
            session = Session(self._session_config())
        except Exception:  # noqa: BLE001 — fall back to the defaults rather than die
            log.exception("could not build a session with %s; using defaults", self._settings)
            self._settings = {
                "method": SessionConfig.method,
                "dsp_scaler": SessionConfig.dsp_scaler,
                "t_dsp_s": SessionConfig.t_dsp_s,
                "overrides": (),
            }
            session = Session(self._session_config())
        self._episode += 1
        self.paper, paper_compare = self._paper_next or (None, None)
        self._paper_next = None
        self._paper_ring.clear()
        self._inputs = []
        self._whatif.new_episode(self._episode, session.config)
        if self.paper is not None:
            self._paper_episode(session, paper_compare)
        elif self._compare is not None:
            self._follow(session.config)
        self._pushes_in_episode = 0
        self._fall_wall_s = None
        self._last_step_index = -1
        self._planned_landing = None
        self._ring.clear()
        self._open_recording(session=session)
        return session

    def _reset(self, reason: str) -> None:
        log.info("episode %d ends: %s", self._episode, reason)
        self._event("reset", reason)
        for rec in self._pushes:
            if rec.outcome in OPEN_OUTCOMES:
                rec.outcome = "reset"
        self._close_recording(reason)
        self.session = self._new_session()
        log.info("heap settled in %.0f ms", 1e3 * settle_heap())
        self.snapshot = self._make_snapshot()

    def _paper_episode(self, session: Session, compare: CompareWith | None) -> None:
        """The paper's push as this episode's first push record, and its ghost: by default
        Fig. 4(a) against the DSP scaler off (the paper: "the robot could not maintain the
        balance when the DSP scaler is not used")."""
        push = session.config.pushes[0]
        self._push_seq += 1
        self._pushes_in_episode += 1
        rec = PushRecord(self._push_seq, push, "paper", "ssp", time.perf_counter())
        rec.episode, rec.tick, rec.state_sha = self._episode, 0, state_sha(session.sim.data)
        self._pushes.append(rec)
        if compare is None and self.paper == "4a":
            compare = CompareWith(flip_dsp_scaler=True)
        if compare is not None:
            self._ghost_jobs.append({"rec": rec, "compare": compare, "kind": "what-if"})

    # -- recording (app/lab/recording.py) -----------------------------------------------------
    def _open_recording(self, part: int = 1, session: Session | None = None) -> None:
        session = session or self.session
        start_s = session.time_s if part > 1 else 0.0
        meta = {
            "scenario": "walk (live lab)",
            **settings_json(self._settings),
            "episode": self._episode,
            "walking": self._walk.mode,
            **({"part": part, "from_sim_time_s": start_s} if part > 1 else {}),
        }
        label = f"ep{self._episode:03d}-{self._settings['method']}"
        self._recording.open(self.config, part, start_s, label, meta)
        attach = getattr(self._recording.recorder, "attach_robot", None)
        if attach is not None:  # the robot's geoms, poses, sole forces, capture region
            attach(session.sim, None if session.walker is None else session.walker.omega)

    def _close_recording(self, reason: str) -> None:
        self._recording.close(reason, self.session)

    def _check_recording(self, now: float) -> None:
        """Stop recording, the lab running on, when the file can no longer be written or the
        disk is nearly full; continue in a new file after LabConfig.max_recording_s of sim
        time."""
        rec = self._recording
        if rec.recorder is None or rec.failed():
            return
        if self.session.time_s - rec.start_s >= self.config.max_recording_s:
            part = rec.part + 1
            self._close_recording(f"continued in part {part}")
            self._open_recording(part)
            return
        rec.check_disk(self.config, now, self.session)

    def _budget_now(self) -> dict[str, Any]:
        """The budget (snapshot.py `budget_info`), recomputed every BUDGET_INFO_EVERY_WALL_S."""
        now = time.perf_counter()
        if self._budget_info is None or now - self._budget_info_wall_s >= BUDGET_INFO_EVERY_WALL_S:
            walker = self.session.walker
            failures = {} if walker is None else walker.mpc_failure_counts
            self._budget_info = budget_info(self._stats, self.session.sim.dt_s, failures)
            self._budget_info_wall_s = now
            stats = self._stats
            lag = np.array(stats.lag_s) if stats.lag_s else np.zeros(1)
            ticks = np.array(stats.tick_s) if stats.tick_s else np.zeros(1)
            self._timing_pct = {
                "lag_ms_p50": float(np.percentile(lag, 50) * 1e3),
                "lag_ms_p99": float(np.percentile(lag, 99) * 1e3),
                "tick_us_p50": float(np.percentile(ticks, 50) * 1e6),
            }
        return self._budget_info

    def _log_budget(self) -> None:
        """The real-time budget into the recording (app/core/recorder.py `log_budget`)."""
        log_budget = getattr(self._recording.recorder, "log_budget", None)
        if log_budget is None:
            return
        walker = self.session.walker
        failures = {} if walker is None else dict(walker.mpc_failure_counts)
        stats = self._stats
        log_budget(self.session.time_s, stats.rtf(), stats.dropped_sim_s, failures)

    def _not_recording(self, why: str) -> None:
        """The lab runs on without a recording for this episode; /api/state and the UI say
        why (`recording_error`), and the next episode tries again."""
        log.warning("episode %d: %s", self._episode, why)
        self._event("error", why)

    def _event(self, kind: str, text: str) -> None:
        t = self.session.time_s if hasattr(self, "session") else 0.0
        self._events.append({"t_s": t, "kind": kind, "text": text, "episode": self._episode})
        recorder = self._recording.recorder
        if recorder is not None:
            try:
                recorder.log_event(t, kind, text)
            except Exception:  # noqa: BLE001
                log.exception("recorder failed on an event")

    def _on_error(self, exc: Exception) -> None:
        now = time.perf_counter()
        self._errors.append(now)
        t = self.session.time_s
        self.last_error = f"{type(exc).__name__} at t={t:.3f} s: {exc}"
        log.exception("lab loop error (episode %d), resetting", self._episode)
        self._event("error", self.last_error)
        recent = [e for e in self._errors if now - e <= self.config.error_window_s]
        try:
            self._reset(f"error: {self.last_error}")
        except Exception:  # noqa: BLE001
            log.exception("reset after an error failed")
        if len(recent) >= self.config.max_errors:
            self.playing = False
            self.last_error += f" — {len(recent)} errors in a row: paused, press play or reset"

    # -- snapshot (app/lab/snapshot.py) -----------------------------------------------------
    def _make_snapshot(self) -> LabSnapshot:
        session = self.session
        sim = session.sim
        data, model = sim.data, sim.model
        tel = session.telemetry
        t = session.time_s
        force = sim.push_force(t)
        active = bool(np.any(force != 0.0))
        acting = sim.active_push(t)
        push_point = self._push_point(t)
        contacts = sim.foot_contacts()
        support = support_polygon_xy(model, data, contacts)
        walker = session.walker
        capture = None
        if tel is not None and walker is not None:
            capture = region_of_telemetry(tel, walker.omega)
        step_box = None
        if capture is not None and tel is not None and tel.step_box_local is not None:
            step_box = step_box_corners_xy(*tel.step_box_local, tel.step_box_yaw_rad)
        pelvis = sim.pelvis_position()
        stats = self._stats
        rtf = stats.rtf()
        budget = self._budget_now()  # with the lag and tick percentiles, at its 2 Hz
        self._seq += 1
        last_push = self._pushes[-1].to_dict() if self._pushes else None
        ghost_info, ghost_frame = self._ghost_view(t)
        info: dict[str, Any] = {
            "seq": self._seq,
            "episode": self._episode,
            "time_s": t,
            "playing": self.playing,
            "speed": self.speed,
            "realtime_factor": rtf,
            **self._timing_pct,
            "dropped_sim_s": stats.dropped_sim_s,
            "budget": budget,
            "capture_region": None
            if capture is None
            else {
                "region_xy": capture.region_xy.tolist(),
                "reachable_xy": capture.reachable_xy.tolist(),
                "capturable_in_reach": capture.capturable_in_reach,
                "touchdown_in_s": list(capture.t_range_s),
            },
            "settings": settings_json(self._settings),
            # what this episode runs (paper mode runs its own, whatever the settings say)
            "episode_settings": {
                "scenario": session.config.scenario,
                "method": session.config.method,
                "dsp_scaler": session.config.dsp_scaler,
            },
            "pending": settings_json(self._pending),
            "wholebody_hz": session.config.wholebody_hz,  # `pushlab serve --wholebody-hz`
            "walking": {
                "mode": self._walk.mode,
                "vx_mps": self._walk.vx_mps,
                "vy_mps": self._walk.vy_mps,
                "yaw_rate_radps": self._walk.yaw_rate_radps,
            },
            "methods": method_names(),
            "phase": tel.phase if tel is not None else "stand",
            "step_index": tel.step_index if tel is not None else -1,
            "contacts": {"left": contacts[0], "right": contacts[1]},
            "pelvis_xyz": [float(v) for v in pelvis],
            "cp_xy": None if tel is None else [float(v) for v in tel.cp_xy],
            "cp_ref_xy": None if tel is None else [float(v) for v in tel.cp_ref_xy],
            "zmp_des_xy": None if tel is None else [float(v) for v in tel.zmp_des_xy],
            "dsp_s": None if tel is None else float(tel.dsp_s),
            # failed MPC solves of this episode by solver status (0 on a well-posed walk)
            "mpc_failures": (
                {} if self.session.walker is None else dict(self.session.walker.mpc_failure_counts)
            ),
            "fallen": sim.fallen,
            "fall_reason": sim.fall_reason,
            "fell_at_s": sim.fell_at_s,
            "auto_reset_in_s": (
                None
                if self._fall_wall_s is None
                else max(0.0, self.config.fall_reset_s - (time.perf_counter() - self._fall_wall_s))
            ),
            "push_active": active,
            "push_force_xyz": [float(v) for v in force],
            # where the acting push lands (world [m]) and on which body; None between pushes
            "push_point_xyz": None if acting is None else [float(v) for v in push_point],
            "push_body": None if acting is None else acting.body,
            "robot_mass_kg": robot_mass_kg(),
            "last_push": last_push,
            # The newest LabConfig.pushes_listed pushes, so the state stays the same size
            # however many an episode holds; the counts cover the rest.
            "pushes": [r.to_dict() for r in self._pushes],
            "pushes_total": self._push_seq,
            "pushes_in_episode": self._pushes_in_episode,
            "pushes_not_listed": self._push_seq - len(self._pushes),
            "n_pushes_in_sim": len(sim.pushes),
            "sim_total_s": stats.sim_total_s,
            "recording": None if self.recording_path is None else self.recording_path.name,
            "recording_error": self.recording_error,
            "last_error": self.last_error,
            "events": list(self._events)[-10:],
            "loop_alive": True,
            "paper": self.paper,
            "whatif": {
                "compare_with": self._compare_label,
                # the choice itself (CompareWith's fields), so every GUI can show it
                "compare": None if self._compare is None else dataclasses.asdict(self._compare),
                "current": ghost_info,
                "ghosts": [
                    g.to_dict() for g in self._whatif.ghosts() if g.job.episode == self._episode
                ],
                "worker": self._whatif.status(),
            },
        }
        return LabSnapshot(
            seq=self._seq,
            geom_xpos=data.geom_xpos.copy(),
            geom_xmat=data.geom_xmat.copy(),
            markers=markers(tel, self._planned_landing),
            support_xy=support,
            push_force=force.copy() if active else None,
            push_point=push_point,
            pelvis=pelvis,
            info=info,
            ghost=ghost_frame,
            contacts=sole_contact_forces(model, data, (sim.foot_body["l"], sim.foot_body["r"])),
            capture=capture,
            step_box_xy=step_box,
        )

    def _push_point(self, t_s: float) -> np.ndarray:
        """Where the arrow ends: the acting push's point (as the recordings have it), else the
        pelvis CoM (the preview's anchor)."""
        point = push_point_xyz(self.session, t_s)
        sim = self.session.sim
        return sim.data.xipos[sim.pelvis_id].copy() if point is None else point

    def state(self) -> dict[str, Any]:
        """GET /api/state: the last snapshot's info, plus whether the loop thread is alive."""
        info = dict(self.snapshot.info)
        info["loop_alive"] = self.alive
        return info
