"""The live lab: one Session in one loop thread, paced to wall time, driven by queued commands.

Why a queue: viser callbacks run in viser's thread pool and HTTP handlers in uvicorn's, but
MuJoCo's data and the controller belong to one thread (piqp and pinocchio hold the GIL, and a
half-applied command would break determinism). So every outside request is a small frozen
command put on a deque; the loop drains it *between ticks* and nothing else touches the sim.

Pacing (mjlab's viewer loop): a sim-time budget accumulates wall time × speed; the loop runs
ticks while the budget lasts, at most `max_burst_wall_s` of wall time per burst, then throws
away any budget beyond `max_backlog_s` (0.1 s) — a short stall is caught up, but a sim
slower than real time runs as fast as it can and reports its real-time factor, it never
builds a longer backlog to catch up on later.

State out: at ~30 Hz the loop publishes an immutable `LabSnapshot` (geom poses, markers, a
JSON-able info dict); a lock-guarded ring buffer keeps a few seconds of decimated telemetry
for the plots. Readers (viser UI, FastAPI) only ever read those.

Each episode (reset to reset) is recorded to its own .rrd by app/recorder.py's
EpisodeRecorder, closed (complete file) when the episode ends and on `stop()`; an episode
longer than LabConfig.max_recording_s continues in a new file. The folder is kept to the
newest LabConfig.max_recordings files (app/recordings.py); when it cannot be written or the
disk is nearly full, the lab runs on without recording and says so (`recording_error`).
"""

from __future__ import annotations

import collections
import gc
import logging
import math
import re
import stat
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np

from app import malloc
from app.overrides import parse_overrides
from app.pushes import Push, PushError
from app.rate_limit import TokenBucket
from app.recordings import free_disk_mb, mark_incomplete, prune_recordings
from app.scene import support_polygon_xy
from app.session import Session, SessionConfig
from controller.methods import method_names
from controller.telemetry import Telemetry

log = logging.getLogger(__name__)

SPEED_MIN, SPEED_MAX = 0.125, 1.0
T_DSP_RANGE_S = (0.05, 0.6)
SSP_START_FRACTION_MIN = 0.0  # a push at "0 % of the SSP remaining" is at touchdown
# After the push ends, how long the robot has to stay up for the push to count as recovered.
PUSH_SETTLE_S = 2.0
# CP error [m] under which the robot counts as back on its reference (for "steps taken").
CP_RECOVERED_M = 0.03
DISK_CHECK_EVERY_S = 2.0  # wall seconds between free-space checks while recording
MARKERS = ("cp", "cp_ref", "zmp_des", "zmp_meas", "planned", "f_des", "f_fix")
RECORDING_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*\.rrd$")


class LabError(ValueError):
    """A refused lab command; the message names the value and what is allowed."""


class RateLimited(LabError):
    """A command beyond the lab's documented rate (LabConfig.max_*_per_s) or with the queue
    full: try again after `retry_after_s` (HTTP 429 with Retry-After)."""

    def __init__(self, message: str, retry_after_s: float) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s


# --- commands (frozen: built in any thread, applied in the loop thread) -----------------------
@dataclass(frozen=True)
class PushCommand:
    """A push on the pelvis. timing 'now' starts it at the next tick; 'ssp' starts it when
    `remaining_fraction` of the next single support (the current one if still ahead) is left."""

    force_n: float
    direction_deg: float
    duration_s: float = 0.2
    timing: Literal["now", "ssp"] = "now"
    remaining_fraction: float = 0.7

    def validate(self) -> None:
        Push(self.force_n, self.direction_deg, 0.0, self.duration_s)  # raises PushError
        if self.timing not in ("now", "ssp"):
            raise LabError(f"timing={self.timing!r} is unknown; allowed: 'now', 'ssp'")
        f = float(self.remaining_fraction)
        if not (math.isfinite(f) and 0.0 < f <= 1.0):
            raise LabError(f"remaining_fraction={f} is outside the allowed range (0, 1]")


@dataclass(frozen=True)
class ConfigCommand:
    """Change method / DSP scaler / nominal DSP time / controller overrides. They define an
    episode, so they take effect with a new Session: `apply='now'` restarts with a fresh robot
    standing (then it walks again), `apply='reset'` waits for the next reset (button, API or
    after a fall). `overrides`: "section.field=value" texts, as `--set` takes them
    (app/overrides.py); they replace the lab's overrides as a whole ([] clears them)."""

    method: str | None = None
    dsp_scaler: bool | None = None
    t_dsp_s: float | None = None
    apply: Literal["now", "reset"] = "now"
    overrides: tuple[str, ...] | None = None

    def parsed_overrides(self) -> tuple[tuple[str, Any], ...]:
        """The overrides as typed (key, value) pairs; LabError naming a bad one."""
        try:
            parsed = parse_overrides(self.overrides or ())
            SessionConfig(overrides=parsed)  # an override that cannot apply is refused here
        except ValueError as e:
            raise LabError(str(e)) from None
        return parsed

    def validate(self) -> None:
        if self.method is not None and self.method not in method_names():
            raise LabError(
                f"method={self.method!r} is unknown; valid methods: {', '.join(method_names())}"
            )
        if self.t_dsp_s is not None:
            lo, hi = T_DSP_RANGE_S
            t = float(self.t_dsp_s)
            if not (math.isfinite(t) and lo <= t <= hi):
                raise LabError(f"t_dsp_s={t} is outside the allowed range [{lo}, {hi}] s")
        if self.apply not in ("now", "reset"):
            raise LabError(f"apply={self.apply!r} is unknown; allowed: 'now', 'reset'")
        self.parsed_overrides()


@dataclass(frozen=True)
class WalkCommand:
    """mode 'in_place' (zero velocity), 'velocity' (vx [m/s], vy [m/s], yaw rate [rad/s]) or
    'stop' (feet together, stand). Applied live through the velocity planner; walking again
    after a stop needs a new episode, which the lab starts by itself."""

    mode: Literal["in_place", "velocity", "stop"] = "in_place"
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    yaw_rate_radps: float = 0.0

    def validate(self) -> None:
        if self.mode not in ("in_place", "velocity", "stop"):
            raise LabError(f"mode={self.mode!r} is unknown; allowed: in_place, velocity, stop")
        from controller.footsteps import StepLimits

        try:
            StepLimits().check(self.vx_mps, self.vy_mps, self.yaw_rate_radps)
        except ValueError as exc:
            raise LabError(str(exc)) from None


@dataclass(frozen=True)
class ResetCommand:
    reason: str = "reset requested"


@dataclass(frozen=True)
class PlayCommand:
    playing: bool


@dataclass(frozen=True)
class StepCommand:
    """Advance this many 0.5 ms ticks (pauses first)."""

    ticks: int = 20

    def validate(self) -> None:
        if not (isinstance(self.ticks, int) and 1 <= self.ticks <= 20000):
            raise LabError(f"ticks={self.ticks!r} is outside the allowed range [1, 20000]")


@dataclass(frozen=True)
class SpeedCommand:
    speed: float

    def validate(self) -> None:
        s = float(self.speed)
        if not (math.isfinite(s) and SPEED_MIN <= s <= SPEED_MAX):
            raise LabError(f"speed={s} is outside the allowed range [{SPEED_MIN}, {SPEED_MAX}]")


Command = (
    PushCommand
    | ConfigCommand
    | WalkCommand
    | ResetCommand
    | PlayCommand
    | StepCommand
    | SpeedCommand
)


class Ticket:
    """The fate of one submitted command: `wait()` until the loop applied or refused it."""

    def __init__(self, command: Command) -> None:
        self.command = command
        self.submitted_wall_s = time.perf_counter()
        self.applied_wall_s: float | None = None
        self.error: str | None = None
        self.result: dict[str, Any] = {}
        self._done = threading.Event()

    def finish(self, error: str | None = None, **result: Any) -> None:
        self.error = error
        self.result = result
        self.applied_wall_s = time.perf_counter()
        self._done.set()

    def wait(self, timeout_s: float = 2.0) -> bool:
        return self._done.wait(timeout_s)


# --- recording hook ---------------------------------------------------------------------------
class Recorder(Protocol):
    """What the lab needs of app/recorder.py's EpisodeRecorder (tests may pass their own)."""

    def log_tick(self, tel: Telemetry | None) -> None: ...
    def log_event(self, time_s: float, kind: str, text: str) -> None: ...
    def log_push(self, time_s: float, force_vector_xyz: Any, pelvis_xyz: Any) -> None: ...
    def log_footsteps(self, steps_report: Any) -> None: ...
    def close(self) -> None: ...

    # Why the file stopped being written (disk full, folder gone), else None.
    @property
    def error(self) -> str | None: ...


RecorderFactory = Callable[[Path, dict[str, Any]], Recorder]


# Samples per send_columns batch in the lab's recordings: 5 s of sim time at 200 Hz, not
# the recorder's default 1 s. Why: rerun holds per-chunk bookkeeping for a file until it is
# closed (measured in the live lab: the RSS grew 3.0 MB per minute of one episode with 1 s
# batches, 1.2 MB with 5 s ones, and not at all with recording off); fewer, longer chunks
# hold less. A crash loses at most these 5 s.
LAB_FLUSH_EVERY_SAMPLES = 1000


def make_recorder(path: Path, metadata: dict[str, Any]) -> Recorder:
    """One episode's .rrd: app/recorder.py's EpisodeRecorder (fed every tick, it samples at
    200 Hz and batches with send_columns)."""
    from app.recorder import EpisodeRecorder

    return EpisodeRecorder(path, metadata, flush_every_samples=LAB_FLUSH_EVERY_SAMPLES)


# --- configuration and published state -------------------------------------------------------
@dataclass(frozen=True)
class LabConfig:
    """The lab's knobs. Times in wall seconds unless the name says sim."""

    method: str = "proposed"
    dsp_scaler: bool = False
    t_dsp_s: float = 0.3
    recordings_dir: str = "recordings"
    record: bool = True
    speed: float = 1.0
    max_burst_wall_s: float = 1.0 / 60.0  # ticks per burst, at most this much wall time
    # Sim time owed beyond this is dropped, not caught up. 0.1 s, not 20 ms: with a
    # software-rendered browser on the same 2 cores the process stalls for 20-100 ms at
    # times; at ~2x real time the loop catches such a stall up within a burst or two, and
    # dropping it instead cost 3-4 % of real time (`pushlab bench --lab`).
    max_backlog_s: float = 0.1
    snapshot_hz: float = 30.0
    ring_s: float = 6.0  # sim seconds of plot history
    ring_every_ticks: int = 20  # 100 Hz plot / recording rate
    fall_reset_s: float = 3.0  # auto reset this long after a fall
    max_errors: int = 3  # this many controller errors within `error_window_s` pause the lab
    error_window_s: float = 10.0
    # Recordings retention (app/recordings.py): before each new recording the oldest lab
    # files go until at most this many remain, holding at most this much. A typical episode
    # is ~0.8 MB, so the defaults keep the last few hundred episodes.
    max_recordings: int = 300
    max_recordings_mb: float = 2000.0
    # No recording is started, and the current one is closed (complete), below this much
    # free disk space; the lab runs on and says so in /api/state and the UI.
    min_free_disk_mb: float = 200.0
    # An episode longer than this much sim time continues in a new file (`...-part2.rrd`):
    # what rerun holds for an open file grows with it (~1.2 MB per minute, see
    # LAB_FLUSH_EVERY_SAMPLES), so this bounds it for an episode that walks for hours.
    max_recording_s: float = 300.0
    # Command rates (app/rate_limit.py), per second, each with a burst of one second's
    # worth: pushes; episode restarts (reset, controller switch; each builds a new robot,
    # ~0.1 s of the loop); everything else. Beyond them, and with `max_queued_commands`
    # waiting, a command is refused (RateLimited, HTTP 429).
    max_pushes_per_s: float = 20.0
    max_resets_per_s: float = 2.0
    max_commands_per_s: float = 50.0
    max_queued_commands: int = 200
    # /api/state lists this many pushes (the newest) and counts the rest.
    pushes_listed: int = 20


RING_COLUMNS = (
    "t",
    "cp_x",
    "cp_y",
    "cp_ref_x",
    "cp_ref_y",
    "zmp_des_x",
    "zmp_des_y",
    "zmp_meas_x",
    "zmp_meas_y",
    "zmp_lb_x",
    "zmp_lb_y",
    "zmp_ub_x",
    "zmp_ub_y",
    "dsp_s",
)


def settle_heap() -> float:
    """Collect once, then freeze what survives (gc.freeze): the cyclic GC's full passes then
    only scan objects made since, instead of the ~10^5 objects of the app, viser and the
    session — a full pass over those took ~35 ms, a stall the loop turned into dropped sim
    time (`pushlab bench --lab`: real-time factor 0.965 -> 0.987 with a browser connected).
    Unfreezing first lets the previous episode's garbage go (measured: with recording off,
    80 episodes of resets leave the RSS flat, so the freeze itself keeps nothing). Then the
    C heap gives its free pages back (app/malloc.py `trim`). Called by `serve()` at start-up and by
    the loop at each reset (the robot is standing then); returns its wall time [s]."""
    t0 = time.perf_counter()
    gc.unfreeze()
    gc.collect()
    gc.freeze()
    malloc.trim()
    return time.perf_counter() - t0


@dataclass(frozen=True)
class LabSnapshot:
    """What the loop published last: never mutated after publication.

    geom_xpos (ngeom, 3) [m] and geom_xmat (ngeom, 9) in world; markers: name -> (x, y, z) or
    None; support_xy (K, 2) hull of the feet in contact; push_force: world force [N] acting
    now (or None) applied at push_point; info: JSON-able state (GET /api/state)."""

    seq: int
    geom_xpos: np.ndarray
    geom_xmat: np.ndarray
    markers: dict[str, tuple[float, float, float] | None]
    support_xy: np.ndarray
    push_force: np.ndarray | None
    push_point: np.ndarray
    pelvis: np.ndarray
    info: dict[str, Any]


@dataclass
class PushRecord:
    id: int
    push: Push
    source: str
    timing: str
    submitted_wall_s: float
    step_index_at_start: int | None = None
    support_at_start: str | None = None
    first_force_wall_s: float | None = None
    outcome: str = "scheduled"  # scheduled|acting|settling|recovered|fell|reset|superseded
    # Touchdowns from the push's start until the CP is back within CP_RECOVERED_M of its
    # reference after the push (0: recovered within the step it hit).
    steps_taken: int = 0
    max_cp_error_m: float = 0.0
    max_step_shift_m: float = 0.0  # largest move of a landing away from its plan [m]
    recovered_at_s: float | None = None
    _last_step: int | None = None

    def to_dict(self) -> dict[str, Any]:
        latency = (
            None
            if self.first_force_wall_s is None
            else 1e3 * (self.first_force_wall_s - self.submitted_wall_s)
        )
        return {
            "id": self.id,
            **self.push.to_dict(),
            "source": self.source,
            "timing": self.timing,
            "outcome": self.outcome,
            "steps_taken": self.steps_taken,
            "max_cp_error_m": self.max_cp_error_m,
            "max_step_shift_m": self.max_step_shift_m,
            "step_index_at_start": self.step_index_at_start,
            "support_at_start": self.support_at_start,
            "latency_ms": latency,
        }


@dataclass
class _Stats:
    """Loop timing, owned by the loop thread, published through the snapshot."""

    rtf_window: collections.deque[tuple[float, float]] = field(
        default_factory=lambda: collections.deque(maxlen=40)  # 2 s at 20 Hz
    )
    lag_s: collections.deque[float] = field(default_factory=lambda: collections.deque(maxlen=600))
    tick_s: collections.deque[float] = field(default_factory=lambda: collections.deque(maxlen=2000))
    sim_total_s: float = 0.0
    dropped_sim_s: float = 0.0
    rtf: float = 0.0


def _settings_json(settings: dict[str, Any]) -> dict[str, Any]:
    """Episode settings for JSON: the overrides as {key: value}, as the reports write them."""
    out = dict(settings)
    if "overrides" in out:
        out["overrides"] = dict(out["overrides"])
    return out


# --- the lab --------------------------------------------------------------------------------
class Lab:
    """One live simulation. `start()` the loop thread, `submit()` commands, read `snapshot`."""

    def __init__(self, config: LabConfig | None = None, recorder_factory: Any = None) -> None:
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
        self._recorder_factory: RecorderFactory = recorder_factory or make_recorder
        self._commands: collections.deque[Ticket] = collections.deque()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._ring_lock = threading.Lock()
        n_rows = int(cfg.ring_s / (0.0005 * cfg.ring_every_ticks))
        self._ring = np.full((n_rows, len(RING_COLUMNS)), np.nan)
        self._ring_n = 0  # rows written in this episode
        self._steps_log: collections.deque[dict[str, float]] = collections.deque(maxlen=24)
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
        self._recorder: Recorder | None = None
        self.recording_path: Path | None = None
        # Why the current episode is not being recorded (None while it is, or with record off).
        self.recording_error: str | None = None
        self._next_disk_check_s = 0.0
        self._recording_part = 1  # file number within the episode
        self._recording_start_s = 0.0  # sim time the current file starts at
        self._stats = _Stats()
        self._seq = 0
        self._last_step_index = -1
        self._planned_landing: tuple[int, tuple[float, float]] | None = None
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
        kind = _rate_kind(command)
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
        self._close_recording("shutdown")

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def ring(self) -> dict[str, np.ndarray]:
        """The plot history of this episode, oldest first, one array per RING_COLUMNS name."""
        with self._ring_lock:
            n = min(self._ring_n, len(self._ring))
            start = self._ring_n % len(self._ring)
            rows = (
                np.roll(self._ring, -start, axis=0)[-n:]
                if self._ring_n > len(self._ring)
                else self._ring[:n].copy()
            )
            steps = list(self._steps_log)
        out = {name: rows[:, i].copy() for i, name in enumerate(RING_COLUMNS)}
        for key in ("index", "t_ssp_s", "t_dsp_s", "dsp_s"):
            out[f"step_{key}"] = np.array([s[key] for s in steps], dtype=float)
        return out

    def recordings(self) -> list[dict[str, Any]]:
        """Our .rrd files, newest first: those `recording_file` serves (a symlink out of the
        folder is not ours, and listing it would show the outside file's size and date); a
        file deleted by retention meanwhile is skipped."""
        current = self.recording_path.name if self.recording_path is not None else None
        out: list[dict[str, Any]] = []
        try:
            paths = list(self.recordings_dir.iterdir())
        except OSError:  # no folder (yet), not a folder, or unreadable: nothing to list
            return []
        for p in paths:
            if RECORDING_NAME.match(p.name) and self.recording_file(p.name) is not None:
                try:
                    st = p.stat()
                except OSError:
                    continue
                if not stat.S_ISREG(st.st_mode):
                    continue
                out.append(
                    {
                        "name": p.name,
                        "bytes": st.st_size,
                        "modified_s": st.st_mtime,
                        "current": p.name == current,
                    }
                )
        out.sort(key=lambda r: r["modified_s"], reverse=True)
        return out

    def recording_file(self, name: str) -> Path | None:
        """The path of one of our recordings, or None for anything else (no path tricks)."""
        if not RECORDING_NAME.match(name) or "/" in name or "\\" in name or ".." in name:
            return None
        path = (self.recordings_dir / name).resolve()
        if path.parent != self.recordings_dir or not path.is_file():
            return None
        return path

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
        if (
            rec is not None
            and rec.first_force_wall_s is None
            and rec.push.start_s <= (session.time_s - session.sim.dt_s)
        ):
            rec.first_force_wall_s = t1
        tel = session.telemetry
        if self._recorder is not None:
            self._recorder.log_tick(tel)  # decimates by itself; never raises
        if session.ticks % self.config.ring_every_ticks == 0 and tel is not None:
            self._sample(tel)
        if session.sim.fallen and self._fall_wall_s is None:
            self._fall_wall_s = t1
            text = f"fell at t={session.sim.fell_at_s:.3f} s: {session.sim.fall_reason}"
            log.warning("episode %d %s", self._episode, text)
            self._event("fall", text)

    def _sample(self, tel: Telemetry) -> None:
        """100 Hz: plot ring, recording, per-step log, push outcome."""
        row = (
            tel.time_s,
            *tel.cp_xy,
            *tel.cp_ref_xy,
            *tel.zmp_des_xy,
            *tel.zmp_meas_xy,
            *tel.zmp_lb_xy,
            *tel.zmp_ub_xy,
            tel.dsp_s,
        )
        with self._ring_lock:
            self._ring[self._ring_n % len(self._ring)] = row
            self._ring_n += 1
        if self._recorder is not None and self.session.sim.pushes:
            force = self.session.sim.push_force(tel.time_s)
            if np.any(force != 0.0):
                self._recorder.log_push(tel.time_s, force, self.session.sim.pelvis_position())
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

    def _log_step(self, k: int, dsp_s: float) -> None:
        sched = getattr(self.session, "schedule", None)
        if sched is None or not (0 <= k < sched.n_steps):
            return
        st = sched.step(k)
        nxt = sched.step(k + 1) if k + 1 < sched.n_steps else None
        t_dsp = st.t_dsp_out_s + (nxt.t_dsp_in_s if nxt is not None else st.t_dsp_out_s)
        with self._ring_lock:
            self._steps_log.append(
                {"index": float(k), "t_ssp_s": st.t_ssp_s, "t_dsp_s": t_dsp, "dsp_s": dsp_s}
            )

    def _update_push_outcome(self, tel: Telemetry) -> None:
        if not self._pushes:
            return
        rec = self._pushes[-1]
        t = tel.time_s
        if rec.outcome in ("recovered", "fell", "reset") or t < rec.push.start_s:
            return
        if rec.outcome == "scheduled":
            rec.outcome = "acting"
            rec.step_index_at_start = tel.step_index
            rec._last_step = tel.step_index
            sched = getattr(self.session, "schedule", None)
            if sched is not None and 0 <= tel.step_index < sched.n_steps:
                rec.support_at_start = sched.step(tel.step_index).support
        if self.session.sim.fallen:
            rec.outcome = "fell"
            self._event("push", f"push {rec.id}: fell")
            return
        err = float(np.hypot(*(tel.cp_xy - tel.cp_ref_xy)))
        rec.max_cp_error_m = max(rec.max_cp_error_m, err)
        if tel.step_index != rec._last_step:
            if rec.recovered_at_s is None:
                rec.steps_taken += 1
            rec._last_step = tel.step_index
        if tel.phase == "ssp" and tel.f_des_xy is not None and self._planned_landing is not None:
            k_planned, xy = self._planned_landing
            if k_planned == tel.step_index:
                shift = float(np.hypot(*(tel.f_des_xy - np.asarray(xy))))
                rec.max_step_shift_m = max(rec.max_step_shift_m, shift)
        if t >= rec.push.end_s:
            if rec.outcome == "acting":
                rec.outcome = "settling"
            if rec.recovered_at_s is None and err < CP_RECOVERED_M:
                rec.recovered_at_s = t
            if t >= rec.push.end_s + PUSH_SETTLE_S:
                rec.outcome = "recovered"
                self._event("push", f"push {rec.id}: recovered, {rec.steps_taken} step(s) taken")

    def _housekeeping(self, now: float) -> None:
        self._check_recording(now)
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
            except Exception as exc:  # noqa: BLE001
                log.exception("command %s failed", ticket.command)
                error = f"{type(exc).__name__}: {exc}"
            done.append((ticket, error, result))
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
            return {"applied": "at next reset", "pending": _settings_json(self._pending)}
        if isinstance(cmd, WalkCommand):
            return self._apply_walk(cmd)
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
        push = Push(cmd.force_n, cmd.direction_deg, start, cmd.duration_s)
        # A live episode can last hours: the sim only keeps the pushes still to act (it sums
        # them every tick), the lab counts the rest.
        session.sim.forget_finished_pushes()
        session.add_push(push)
        self._push_seq += 1
        self._pushes_in_episode += 1
        if self._pushes and self._pushes[-1].outcome in ("scheduled", "acting", "settling"):
            self._pushes[-1].outcome = "superseded"
        rec = PushRecord(
            self._push_seq,
            push,
            str(ticket.result.get("source", "api")),
            cmd.timing,
            ticket.submitted_wall_s,
        )
        self._pushes.append(rec)
        self._event(
            "push",
            f"push {rec.id}: {push.force_n:g} N at {push.direction_deg:g} deg for "
            f"{push.duration_s:g} s from t={start:.3f} s ({push.impulse_ns:g} N s)",
        )
        return {"push": rec.to_dict()}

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
                "method": "proposed",
                "dsp_scaler": False,
                "t_dsp_s": 0.3,
                "overrides": (),
            }
            session = Session(self._session_config())
        self._episode += 1
        self._pushes_in_episode = 0
        self._fall_wall_s = None
        self._last_step_index = -1
        self._planned_landing = None
        with self._ring_lock:
            self._ring[:] = np.nan
            self._ring_n = 0
            self._steps_log.clear()
        self._open_recording()
        return session

    def _reset(self, reason: str) -> None:
        log.info("episode %d ends: %s", self._episode, reason)
        self._event("reset", reason)
        for rec in self._pushes:
            if rec.outcome in ("scheduled", "acting", "settling"):
                rec.outcome = "reset"
        self._close_recording(reason)
        self.session = self._new_session()
        log.info("heap settled in %.0f ms", 1e3 * settle_heap())
        self.snapshot = self._make_snapshot()

    def _open_recording(self, part: int = 1) -> None:
        self.recording_path = None
        self.recording_error = None
        self._recording_part = part
        self._recording_start_s = self.session.time_s if part > 1 else 0.0
        cfg = self.config
        if not cfg.record:
            return
        try:
            self.recordings_dir.mkdir(parents=True, exist_ok=True)
            free_mb = free_disk_mb(self.recordings_dir)
            if free_mb < cfg.min_free_disk_mb:
                raise OSError(
                    f"only {free_mb:.0f} MB free on the disk of {self.recordings_dir}, "
                    f"below LabConfig.min_free_disk_mb={cfg.min_free_disk_mb:g}"
                )
            # Room for this one: at most max_recordings files once it exists.
            prune_recordings(self.recordings_dir, cfg.max_recordings - 1, cfg.max_recordings_mb)
            stamp = time.strftime("%Y%m%d-%H%M%S")
            suffix = f"-part{part}" if part > 1 else ""
            name = f"lab-{stamp}-ep{self._episode:03d}-{self._settings['method']}{suffix}.rrd"
            path = self.recordings_dir / name
            meta = {
                "scenario": "walk (live lab)",
                **_settings_json(self._settings),
                "episode": self._episode,
                "walking": self._walk.mode,
                **({"part": part, "from_sim_time_s": self._recording_start_s} if part > 1 else {}),
            }
            self._recorder = self._recorder_factory(path, meta)
            self.recording_path = path
        except Exception as exc:  # noqa: BLE001 — no recording is better than no lab
            self._recorder = None
            self._not_recording(f"recording not started: {exc}")

    def _close_recording(self, reason: str) -> None:
        rec, self._recorder = self._recorder, None
        if rec is None:
            return
        try:
            rec.log_event(self.session.time_s, "episode_end", reason)
            rec.log_footsteps(self.session.steps_report())
            rec.close()
        except Exception:  # noqa: BLE001
            log.exception("could not close the recording %s", self.recording_path)
        if rec.error is not None:
            self._recording_lost(rec.error)

    def _check_recording(self, now: float) -> None:
        """Stop recording, the lab running on, when the file can no longer be written
        (rerun's writer died: disk full, folder gone) or the disk is nearly full (then the
        file is closed while there is still room, so it stays complete); continue in a new
        file after LabConfig.max_recording_s of sim time."""
        rec = self._recorder
        if rec is None:
            return
        if rec.error is not None:
            self._recorder = None
            rec.close()
            self._recording_lost(rec.error)
            return
        if self.session.time_s - self._recording_start_s >= self.config.max_recording_s:
            part = self._recording_part + 1
            self._close_recording(f"continued in part {part}")
            self._open_recording(part)
            return
        if now < self._next_disk_check_s:
            return
        self._next_disk_check_s = now + DISK_CHECK_EVERY_S
        try:
            free_mb = free_disk_mb(self.recordings_dir)
        except OSError as exc:
            free_mb, why = 0.0, f"the recordings folder is gone ({exc})"
        else:
            why = (
                f"only {free_mb:.0f} MB free on the disk, below "
                f"LabConfig.min_free_disk_mb={self.config.min_free_disk_mb:g}"
            )
        if free_mb < self.config.min_free_disk_mb:
            self._close_recording("disk nearly full")
            if self.recording_error is None:  # closed complete: keep it, stop recording
                self.recording_path = None
                self._not_recording(f"recording stopped: {why}")

    def _recording_lost(self, error: str) -> None:
        kept = mark_incomplete(self.recording_path) if self.recording_path else None
        self.recording_path = None
        tail = f"; what was written is kept as {kept.name}" if kept is not None else ""
        self._not_recording(f"recording failed: {error}{tail}")

    def _not_recording(self, why: str) -> None:
        """The lab runs on without a recording for this episode; /api/state and the UI say
        why (`recording_error`), and the next episode tries again."""
        self.recording_error = why
        log.warning("episode %d: %s", self._episode, why)
        self._event("error", why)

    def _event(self, kind: str, text: str) -> None:
        t = self.session.time_s if hasattr(self, "session") else 0.0
        self._events.append({"t_s": t, "kind": kind, "text": text, "episode": self._episode})
        if self._recorder is not None:
            try:
                self._recorder.log_event(t, kind, text)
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

    # -- snapshot ----------------------------------------------------------------------------
    def _markers(self, tel: Telemetry | None) -> dict[str, tuple[float, float, float] | None]:
        def at(xy: Any, z: float = 0.0) -> tuple[float, float, float] | None:
            if xy is None:
                return None
            a = np.asarray(xy, dtype=float)
            if not np.all(np.isfinite(a)):
                return None
            return (float(a[0]), float(a[1]), z)

        if tel is None or tel.step_index < 0:
            return {
                k: None
                for k in ("cp", "cp_ref", "zmp_des", "zmp_meas", "planned", "f_des", "f_fix")
            }
        planned = None
        if tel.phase == "ssp" and self._planned_landing is not None:
            k_planned, xy = self._planned_landing
            planned = xy if k_planned == tel.step_index else None
        return {
            "cp": at(tel.cp_xy),
            "cp_ref": at(tel.cp_ref_xy),
            "zmp_des": at(tel.zmp_des_xy),
            "zmp_meas": at(tel.zmp_meas_xy),
            "planned": at(planned),
            "f_des": at(tel.f_des_xy) if tel.phase == "ssp" else None,
            "f_fix": at(tel.f_fix_xy) if tel.phase == "ssp" else None,
        }

    def _make_snapshot(self) -> LabSnapshot:
        session = self.session
        sim = session.sim
        data, model = sim.data, sim.model
        tel = session.telemetry
        t = session.time_s
        force = sim.push_force(t)
        active = bool(np.any(force != 0.0))
        contacts = sim.foot_contacts()
        support = support_polygon_xy(model, data, contacts)
        pelvis = sim.pelvis_position()
        stats = self._stats
        rtf = self._rtf()
        lag = np.array(stats.lag_s) if stats.lag_s else np.zeros(1)
        ticks = np.array(stats.tick_s) if stats.tick_s else np.zeros(1)
        self._seq += 1
        last_push = self._pushes[-1].to_dict() if self._pushes else None
        info: dict[str, Any] = {
            "seq": self._seq,
            "episode": self._episode,
            "time_s": t,
            "playing": self.playing,
            "speed": self.speed,
            "realtime_factor": rtf,
            "lag_ms_p50": float(np.percentile(lag, 50) * 1e3),
            "lag_ms_p99": float(np.percentile(lag, 99) * 1e3),
            "tick_us_p50": float(np.percentile(ticks, 50) * 1e6),
            "dropped_sim_s": stats.dropped_sim_s,
            "settings": _settings_json(self._settings),
            "pending": _settings_json(self._pending),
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
        }
        return LabSnapshot(
            seq=self._seq,
            geom_xpos=data.geom_xpos.copy(),
            geom_xmat=data.geom_xmat.copy(),
            markers=self._markers(tel),
            support_xy=support,
            push_force=force.copy() if active else None,
            push_point=data.xipos[sim.pelvis_id].copy(),
            pelvis=pelvis,
            info=info,
        )

    def _rtf(self) -> float:
        w = self._stats.rtf_window
        if len(w) < 2:
            return 0.0
        (w0, s0), (w1, s1) = w[0], w[-1]
        return (s1 - s0) / (w1 - w0) if w1 > w0 else 0.0

    def state(self) -> dict[str, Any]:
        """GET /api/state: the last snapshot's info, plus whether the loop thread is alive."""
        info = dict(self.snapshot.info)
        info["loop_alive"] = self.alive
        return info


# Rate-limit kinds: what they cover (for messages) and the LabConfig field of their rate.
RATE_KINDS = {
    "push": ("pushes", "max_pushes_per_s"),
    "reset": ("resets and controller switches", "max_resets_per_s"),
    "command": ("other commands", "max_commands_per_s"),
}


def _rate_kind(command: Command) -> str:
    """Which rate limit a command counts against (a key of RATE_KINDS)."""
    if isinstance(command, PushCommand):
        return "push"
    if isinstance(command, ResetCommand) or (
        isinstance(command, ConfigCommand) and command.apply == "now"
    ):
        return "reset"
    return "command"


def rate_message(kind: str, cfg: LabConfig, wait_s: float) -> str:
    """The refusal of a command over its rate: the rate, where it is set, when to retry."""
    what, field_name = RATE_KINDS[kind]
    rate = getattr(cfg, field_name)
    return (
        f"too many {what}: at most {rate:g} per second (LabConfig.{field_name}); "
        f"try again in {wait_s:.2f} s"
    )


def replace_config(config: LabConfig, **changes: Any) -> LabConfig:
    """A copy of `config` with `changes` (for the CLI and tests)."""
    return replace(config, **changes)
