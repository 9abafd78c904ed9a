"""Rerun (.rrd) recordings of one episode: the paper's Fig. 3(a)/4(a) signals, events and pushes.

Why it is built this way:

- The control loop runs at 2 kHz and one `rec.log(path, rr.Scalars(v))` costs ≈ 37 µs, so
  logging ~30 series per tick would eat most of the 0.5 ms budget. `log_tick` therefore only
  *samples* every `decimation`-th tick (default 10 → 200 Hz, plenty for 0.6 s steps) and
  appends one tuple of Python floats to a list (≈ 3 µs per sample, ≈ 0.1 µs on the other
  ticks). Every `flush_every_samples` samples (default 200 = 1 s of sim time) the block is
  turned into one numpy array and sent with one `send_columns` call per series.
- Absent values (no stepping QP this tick, ZMP unknown in the air) are logged as NaN; ±inf
  becomes NaN too so one bad number cannot wreck a plot's autoscale. Nothing in `log_tick`
  raises into the control loop: a failing sample or flush is logged (`logging`) and dropped.
- Series styles (names, colours) and the episode's metadata are logged once, as static.
- One `RecordingStream` per episode writes one file; `default_blueprint()` is saved with it so
  the file opens on the useful plots on the `sim_time` timeline.

Usage in a loop (see `app/core/episode.py`)::

    with EpisodeRecorder(path, episode_metadata(config)) as recorder:
        for _ in range(n_ticks):
            session.tick()
            if session.telemetry is not None:
                recorder.log_tick(session.telemetry)
        recorder.log_footsteps(session.steps_report())
"""

from __future__ import annotations

import functools
import logging
import math
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, NamedTuple

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from app.core.recorder_robot import (
    ROBOT_PATH,
    BodyGeoms,
    RobotSamples,
    log_robot_geometry,
    robot_geometry,
    robot_samples,
    samples_every,
)
from app.core.sample_row import COLUMN_INDEX as _C
from app.core.sample_row import SAMPLE_COLUMNS as _ROW
from app.core.sample_row import sample as _sample
from controller.assets import CONTROL_DT_S, SOLE_HALF_XY_M
from controller.telemetry import Telemetry

logger = logging.getLogger(__name__)

APPLICATION_ID = "pushlab"
TIMELINE = "sim_time"
DEFAULT_DECIMATION = 10  # 2 kHz control ticks → 200 Hz samples
DEFAULT_FLUSH_EVERY_SAMPLES = 200  # 1 s of sim time at 200 Hz
PUSH_ARROW_M_PER_N = 0.002  # 225 N → a 0.45 m arrow
# The sole box as drawn: the model's half length and width, 5 mm thick.
SOLE_HALF_SIZE_M = (*SOLE_HALF_XY_M, 0.005)
# rerun writes the file in its own thread and tells Python nothing when a write fails; a
# blocking flush does raise then ("File-writer thread shut down prematurely"). One per
# `flush()` (every 1 s of sim time by default, 5 s in the live lab) costs ~0.25 ms (p90
# 0.4 ms, max 4 ms measured here); waiting longer than this on a slow disk is not worth a
# stall of the control loop.
WRITE_CHECK_TIMEOUT_S = 0.2
CLOSE_FLUSH_TIMEOUT_S = 5.0  # a healthy close flush takes milliseconds
# Streams whose file writer died in a way that makes every later flush hang (see
# `park_stream`). Process-wide because rerun's own registry of streams is.
_PARKED_STREAMS: list[rr.RecordingStream] = []

# Layout of one sample (a tuple of floats); `_sample` must produce exactly this order.

Block = np.ndarray  # (n_samples, len(_ROW)) float64


class Series(NamedTuple):
    """One plotted line: its entity path, legend name, colour and how to get it from a block."""

    path: str
    name: str
    color: tuple[int, int, int]
    values: Callable[[Block], np.ndarray]
    width: float = 1.5
    step: bool = False  # draw as a staircase (flags)


def _col(name: str, scale: float = 1.0) -> Callable[[Block], np.ndarray]:
    i = _C[name]
    if scale == 1.0:
        return lambda b: b[:, i]
    return lambda b: b[:, i] * scale


def _diff(a: str, b: str) -> Callable[[Block], np.ndarray]:
    i, j = _C[a], _C[b]
    return lambda blk: blk[:, i] - blk[:, j]


_BLUE, _ORANGE, _GREEN, _RED = (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40)
_PURPLE, _GREY, _BLACK, _BROWN = (148, 103, 189), (150, 150, 150), (40, 40, 40), (140, 86, 75)


def _axis_series(ax: str) -> list[Series]:
    def col(name: str) -> Callable[[Block], np.ndarray]:
        return _col(f"{name}_{ax}")

    thin = 1.0
    return [
        Series(f"plots/cp/{ax}/measured", f"ξ_{ax} measured [m]", _BLUE, col("cp")),
        Series(f"plots/cp/{ax}/ref", f"ξ_{ax} ref [m]", _ORANGE, col("cp_ref")),
        Series(f"plots/cp/{ax}/error", f"ξ_err,{ax} [m]", _RED, _diff(f"cp_{ax}", f"cp_ref_{ax}")),
        Series(f"plots/zmp/{ax}/desired", f"p_{ax} (MPC) [m]", _BLUE, col("zmp_des")),
        Series(f"plots/zmp/{ax}/ref", f"p_{ax} ref [m]", _ORANGE, col("zmp_ref")),
        Series(f"plots/zmp/{ax}/measured", f"p_{ax} measured (F/T) [m]", _GREEN, col("zmp_meas")),
        Series(f"plots/zmp/{ax}/lower", f"p_{ax} lower bound [m]", _GREY, col("zmp_lb"), thin),
        Series(f"plots/zmp/{ax}/upper", f"p_{ax} upper bound [m]", _GREY, col("zmp_ub"), thin),
        Series(f"plots/step/dF1/{ax}", f"ΔF_{ax},1 [m]", _PURPLE, col("df1")),
        Series(f"plots/step/f_opt/{ax}", f"F_{ax} opt [m]", _RED, col("f_opt")),
        Series(f"plots/step/f_fix/{ax}", f"F_{ax} fix [m]", _BLACK, col("f_fix")),
        Series(f"plots/step/f_des/{ax}", f"F_{ax} des [m]", _GREEN, col("f_des")),
        Series(f"plots/dsp/S/{ax}", f"S_{ax} [m]", _PURPLE if ax == "x" else _BROWN, col("dsp_S")),
    ]


_PCT = 100.0 / CONTROL_DT_S  # [s] of one tick -> % of its budget
SERIES: tuple[Series, ...] = (
    *_axis_series("x"),
    *_axis_series("y"),
    Series("plots/step/t_ssp_opt", "T_ssp opt [s]", _RED, _col("t_ssp_opt_s")),
    Series("plots/dsp/s", "s (DSP scale)", _GREEN, _col("dsp_s")),
    Series("plots/phase/ssp_flag", "SSP flag", _BLACK, _col("ssp_flag"), step=True),
    Series("plots/phase/step_index", "step index", _GREY, _col("step_index"), step=True),
    Series("plots/solver/mpc_ms", "CP-MPC solve [ms]", _BLUE, _col("mpc_solve_s", 1e3)),
    Series("plots/solver/stepping_us", "stepping QP [µs]", _ORANGE, _col("stepping_solve_s", 1e6)),
    # The control tick's wall time (physics + controller) as a share of its 0.5 ms of sim
    # time, mean and worst over each sample's ticks: above 100 % the loop is slower than
    # real time. NaN where the caller did not time its ticks (a what-if's ghost).
    Series("plots/budget/tick_mean", "tick, mean [% of 0.5 ms]", _BLUE, _col("tick_mean_s", _PCT)),
    Series(
        "plots/budget/tick_max", "tick, worst [% of 0.5 ms]", _RED, _col("tick_max_s", _PCT), 1.0
    ),
)
# Logged at events and about once a second (`log_budget`), not per sample.
BUDGET_SERIES = {
    "rtf": ("plots/budget/rtf", "real-time factor", _GREEN),
    "dropped": ("plots/budget/dropped_sim_s", "sim time dropped [s]", _BROWN),
}
MPC_FAILURES_PATH = "plots/budget/mpc_failures"
# Ground projections in the 3D view, one point per sample (x column, y column, colour).
POINTS: tuple[tuple[str, str, str, tuple[int, int, int]], ...] = (
    ("world/robot/cp", "cp_x", "cp_y", _BLUE),
    ("world/robot/com", "com_x", "com_y", _BLACK),
    ("world/robot/zmp_des", "zmp_des_x", "zmp_des_y", _ORANGE),
)

_EVENT_LEVELS = {
    "fall": rr.TextLogLevel.ERROR,
    "solver_failure": rr.TextLogLevel.WARN,
    "push_start": rr.TextLogLevel.WARN,
    "push_end": rr.TextLogLevel.INFO,
}


@functools.cache
def default_blueprint() -> rrb.Blueprint:
    """The paper's plots on top (CP/ZMP per axis, step location and timing), world + log below.

    Built once per process, so every recording gets the same one. Why: each view and
    container draws a fresh uuid4 when it is built, and the blueprint is logged under entity
    paths made of those ids (`view/<id>/...`); rerun interns entity path parts in a global
    table it never frees (re_string_interner: "the interned strings are never freed"), so a
    new blueprint per episode left ~20 kB per episode behind in the live lab for good
    (measured: 80 recordings with a fresh blueprint +22 kB each, with this one +6 kB; 100
    fresh entity paths per recording +27 kB, the same 100 paths +4 kB). Logging a blueprint
    does not change it, so sharing it is safe."""
    plots = rrb.Grid(
        rrb.TimeSeriesView(origin="plots/cp/x", name="CP x"),
        rrb.TimeSeriesView(origin="plots/zmp/x", name="ZMP x with bounds"),
        rrb.TimeSeriesView(origin="plots/cp/y", name="CP y"),
        rrb.TimeSeriesView(origin="plots/zmp/y", name="ZMP y with bounds"),
        rrb.TimeSeriesView(
            name="Step location x (ΔF, F_opt, F_fix, F_des)",
            contents=[f"plots/step/{k}/x" for k in ("dF1", "f_opt", "f_fix", "f_des")],
        ),
        rrb.TimeSeriesView(
            name="Step timing (T_ssp opt, SSP flag, s)",
            contents=["plots/step/t_ssp_opt", "plots/phase/ssp_flag", "plots/dsp/s"],
        ),
        grid_columns=2,
        name="Paper figures",
    )
    robot = rrb.Spatial3DView(
        origin="world",
        name="Robot, sole forces, capture region, footsteps, push",
        # About 2.7 m from the robot, slightly from its side, following the pelvis.
        eye_controls=rrb.EyeControls3D(
            kind=rrb.Eye3DKind.Orbital,
            position=(1.6, -2.2, 1.3),
            look_target=(0.0, 0.0, 0.7),
            eye_up=(0.0, 0.0, 1.0),
            tracking_entity=f"{ROBOT_PATH}/pelvis",
        ),
    )
    below = rrb.Tabs(
        rrb.TimeSeriesView(origin="plots/budget", name="Real-time budget"),
        rrb.TimeSeriesView(origin="plots/solver", name="Solver times"),
        rrb.TextLogView(origin="events", name="Events"),
        rrb.TextDocumentView(origin="episode", name="Episode"),
        rrb.TimeSeriesView(origin="plots/dsp/S", name="DSP scaler S"),
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(robot, below, row_shares=[3.0, 1.0]),
            plots,
            column_shares=[1.0, 1.2],
        ),
        rrb.TimePanel(timeline=TIMELINE),
        collapse_panels=True,
    )


def push_arrow(force_xyz: np.ndarray, point_xyz: np.ndarray) -> rr.Arrows3D:
    """The push as drawn: an arrow of PUSH_ARROW_M_PER_N per newton whose head is at the
    point the force acts on (the pelvis today: the sim pushes there, app/core/sim.py; when a
    push record carries its own application point, pass that instead)."""
    vector = force_xyz * PUSH_ARROW_M_PER_N
    return rr.Arrows3D(
        origins=[point_xyz - vector],
        vectors=[vector],
        colors=[_RED],
        radii=0.01,
        labels=[f"{float(np.linalg.norm(force_xyz)):.0f} N"],
    )


def _entity_part(text: str) -> str:
    """`text` as one entity path part (solver statuses hold spaces and parentheses)."""
    return "".join(ch if ch.isalnum() or ch in "_-" else "_" for ch in text)[:60] or "unknown"


def episode_metadata(config: Any) -> dict[str, Any]:
    """Title fields of a `SessionConfig` (duck-typed to keep this module import-light)."""
    return {
        "scenario": config.scenario,
        "method": config.method,
        "dsp_scaler": config.dsp_scaler,
        "t_dsp_s": config.t_dsp_s,
        "t_ssp_s": config.t_ssp_s,
        "pushes": [p.to_dict() for p in config.pushes],
        "overrides": [f"{k}={v}" for k, v in getattr(config, "overrides", ())],
    }


def metadata_markdown(metadata: Mapping[str, Any]) -> str:
    """A small markdown document: one bullet per field, lists (pushes) as nested bullets."""
    title = " / ".join(str(metadata[k]) for k in ("scenario", "method") if k in metadata)
    lines = [f"# pushlab episode{': ' + title if title else ''}", ""]
    for key, value in metadata.items():
        if isinstance(value, list | tuple):
            lines.append(f"- **{key}**: {len(value)}" if value else f"- **{key}**: none")
            lines.extend(f"  - {_fmt(v)}" for v in value)
        else:
            lines.append(f"- **{key}**: {_fmt(value)}")
    return "\n".join(lines) + "\n"


def _fmt(value: Any) -> str:
    if isinstance(value, Mapping):
        return ", ".join(f"{k}={_fmt(v)}" for k, v in value.items())
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def to_block(samples: Sequence[tuple[float, ...]]) -> Block:
    """Samples → (n, len(_ROW)) float64 with ±inf → NaN; rows without a finite time dropped."""
    block = np.array(samples, dtype=np.float64).reshape(len(samples), len(_ROW))
    block[np.isinf(block)] = np.nan
    return block[np.isfinite(block[:, 0])]


def park_stream(rec: rr.RecordingStream) -> None:
    """Keep a hung stream alive, untouched, until the process ends.

    Why: after its writer died (EFBIG, ENOSPC), rerun 0.41 sometimes leaves a stream whose
    flush never completes; flushing it, disconnecting it, dropping it (Rust flushes on drop),
    `flush_and_cleanup_orphaned_recordings` (it flushes every stream) and rerun's at-exit
    shutdown then all block for ever — measured: a process in that state did not exit in
    60 s, and exited in 2 s with this. So: one leaked reference to the native stream (never
    dropped), rerun's at-exit flush unregistered (every recorder closes its own stream), and
    `release_streams` does nothing from now on (closed streams are then freed only when the
    process ends: a lab that hit a write failure should be restarted when convenient)."""
    import ctypes

    ctypes.pythonapi.Py_IncRef(ctypes.py_object(rec.to_native()))
    _PARKED_STREAMS.append(rec)
    rr.unregister_shutdown()
    logger.error(
        "a rerun stream hangs after a write failure: parked; closed recordings are no longer "
        "freed until the lab restarts"
    )


def release_streams() -> None:
    """Free the native side of every RecordingStream nobody references any more.

    Why: rerun 0.41 keeps each stream in a process-wide registry after its last Python
    reference is gone; `disconnect()` closes the file but the stream's two threads (batcher
    and sink) and its buffers stay. Measured in the live lab: +2 threads and ~4 MB of RSS per
    episode, none of it visible to tracemalloc (it is Rust memory). Only
    `flush_and_cleanup_orphaned_recordings` (what `rr.init` calls) lets them go; it also
    flushes the streams still in use, which costs nothing when the caller has just closed its
    own (the lab closes one episode's recording before it opens the next). Never raises.
    """
    if _PARKED_STREAMS:  # it would flush the parked stream too, and block for ever
        return
    try:
        from rerun_bindings import flush_and_cleanup_orphaned_recordings

        flush_and_cleanup_orphaned_recordings()
    except Exception as exc:  # noqa: BLE001 - a leak is better than a crash on close
        logger.warning("could not free closed rerun streams: %r", exc)


def _size_b(path: Path) -> int:
    try:
        return path.stat().st_size
    except OSError:
        return -1


def _has_footer(path: Path) -> bool:
    """Did rerun finish the file (the footer it writes last)? False if it cannot be read."""
    try:
        from rerun_bindings import check_for_rrd_footer

        return bool(check_for_rrd_footer(str(path)))
    except Exception:  # noqa: BLE001 - unreadable or gone: not a complete recording
        return False


def send_blueprint(rec: rr.RecordingStream, blueprint: rrb.Blueprint) -> None:
    """`rec.send_blueprint(blueprint, make_active=True, make_default=True)`, minus its leak.

    Why not the one-liner: rerun 0.41 builds the blueprint in a temporary blueprint stream
    with a memory sink, and that sink's storage and the stream hold each other, so the
    stream (two threads, its buffers) outlives everything: measured +2 threads and ~2 MB of
    RSS per episode in the live lab. This does the same steps (rerun's
    `create_in_memory_blueprint`) and then disconnects the temporary stream, which breaks
    the cycle so `release_streams()` can free it. The same bytes reach the file (checked
    with `rerun rrd print`). Falls back to the one-liner if rerun's internals moved.
    """
    try:
        import rerun_bindings as bindings

        stream = rr.RecordingStream._from_native(
            bindings.new_blueprint(
                application_id=APPLICATION_ID,
                make_default=False,
                make_thread_default=False,
                default_enabled=True,
            )
        )
        stream.set_time("blueprint", sequence=0)
        blueprint.to_blueprint()._log_to_stream(stream)
    except (AttributeError, ImportError, TypeError) as exc:
        logger.warning("rerun internals changed (%r): sending the blueprint the leaky way", exc)
        rec.send_blueprint(blueprint, make_active=True, make_default=True)
        return
    try:
        storage = bindings.memory_recording(recording=stream.to_native())
        if storage is None:
            raise RuntimeError("rerun gave no memory sink for the blueprint stream")
        bindings.send_blueprint(storage, True, True, recording=rec.to_native())
    finally:
        stream.disconnect()


class EpisodeRecorder:
    """Writes one episode to one .rrd file. Owned by the loop's thread; not thread-safe.

    path: the .rrd file (parent folders are created); metadata: title fields (scenario,
    method, dsp_scaler, pushes, ...) shown as a static markdown document at `episode`;
    decimation: sample every n-th `log_tick` call; flush_every_samples: samples per
    `send_columns` batch.
    """

    def __init__(
        self,
        path: str | Path,
        metadata: Mapping[str, Any] | None = None,
        *,
        decimation: int = DEFAULT_DECIMATION,
        flush_every_samples: int = DEFAULT_FLUSH_EVERY_SAMPLES,
        recording_id: str | None = None,
    ) -> None:
        if decimation < 1:
            raise ValueError(f"decimation={decimation} must be >= 1 (1 = every tick)")
        if flush_every_samples < 1:
            raise ValueError(f"flush_every_samples={flush_every_samples} must be >= 1")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.decimation = decimation
        self.flush_every_samples = flush_every_samples
        self._countdown = 1  # sample the first tick
        self._samples: list[tuple[float, ...]] = []
        self._closed = False
        self._closing = False
        self._size_at_check_b = -1  # file size at the last write check [bytes]
        self._push_shown_until_s: float | None = None
        self._mpc_failing = False
        self._stepping_failing = False
        self._errors = 0
        # Wall time of the ticks since the last sample (log_tick's tick_wall_s) [s]
        self._tick_sum_s = 0.0
        self._tick_max_s = 0.0
        self._tick_n = 0
        # The robot (attach_robot): its geometry, its pose samples, every how many samples
        self._bodies: list[BodyGeoms] = []
        self._robot: RobotSamples | None = None
        self._robot_every = 1
        self._robot_countdown = 1
        self._mpc_failures_logged: dict[str, int] = {}
        # Why this recording stopped being written, if it did (the file is then incomplete).
        self.error: str | None = None
        self._rec = rr.RecordingStream(
            APPLICATION_ID, recording_id=recording_id or f"pushlab-{uuid.uuid4().hex[:12]}"
        )
        # Only sim time matters; wall-clock `log_time`/`log_tick` would clutter the timelines.
        self._rec.set_log_time_enabled(False)
        self._rec.set_log_tick_enabled(False)
        self._rec.save(self.path)
        # Active, not only default: the viewer would otherwise reuse a layout it remembers
        # for the "pushlab" application id from an earlier session.
        send_blueprint(self._rec, default_blueprint())
        meta = dict(metadata or {})
        name = " / ".join(str(meta[k]) for k in ("scenario", "method") if k in meta)
        self._rec.send_recording_name(name or self.path.stem)
        self._rec.log(
            "episode",
            rr.TextDocument(metadata_markdown(meta), media_type=rr.MediaType.MARKDOWN),
            static=True,
        )
        self._log_styles()

    # -- context manager ---------------------------------------------------------------------
    def __enter__(self) -> EpisodeRecorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc is not None:
            self.log_event(self._last_time_s(), "error", f"{type(exc).__name__}: {exc}")
        self.close()

    def attach_robot(self, sim: Any, omega_per_s: float | None) -> None:
        """Record the robot of `sim` (app/core/sim.py Sim) from now on: its geoms now
        (static), its body poses, sole contact forces and capture region (with the LIPM's
        `omega_per_s`; None: no region) at ROBOT_HZ of sim time. `sim.data` is read at the
        samples, so attach the sim that is being stepped. Never raises."""

        def attach() -> None:
            self._bodies = robot_geometry(sim.model)
            log_robot_geometry(self._rec, self._bodies)
            self._robot = robot_samples(sim, omega_per_s)
            self._robot_every = samples_every(self.decimation, CONTROL_DT_S)
            self._robot_countdown = 1

        if not self._closed:
            self._safe(attach)

    # -- the hot path ------------------------------------------------------------------------
    @property
    def samples_next_tick(self) -> bool:
        """True when the next `log_tick` keeps its telemetry (the others only count the
        tick's wall time): a caller whose telemetry costs something to make passes None on
        the other ticks."""
        return self._countdown <= 1

    def log_tick(self, tel: Telemetry | None, tick_wall_s: float = math.nan) -> None:
        """Call every control tick (`tick_wall_s`: its wall time, physics + controller).
        Buffers every `decimation`-th; never raises."""
        self._tick_sum_s += tick_wall_s
        self._tick_n += 1
        if tick_wall_s > self._tick_max_s:
            self._tick_max_s = tick_wall_s
        self._countdown -= 1
        if self._countdown > 0 or tel is None or self._closed:
            return
        self._countdown = self.decimation
        n, total, worst = self._tick_n, self._tick_sum_s, self._tick_max_s
        self._tick_sum_s, self._tick_max_s, self._tick_n = 0.0, 0.0, 0
        try:
            worst_s = worst if total == total else math.nan  # an untimed tick: NaN, not 0
            self._samples.append((*_sample(tel), total / n, worst_s))
            if self._robot is not None:
                self._robot_countdown -= 1
                if self._robot_countdown <= 0:
                    self._robot_countdown = self._robot_every
                    self._robot.add(float(self._robot.data.time), tel)
            self._watch_solvers(tel)
            if self._push_shown_until_s is not None and tel.time_s > self._push_shown_until_s:
                self._clear_push(self._push_shown_until_s)
        except Exception as exc:  # noqa: BLE001 - a bad sample must not stop the robot
            self._report("sample dropped", exc)
        if len(self._samples) >= self.flush_every_samples:
            self.flush()

    def flush(self) -> None:
        """Send the buffered samples (one `send_columns` per series) and check that the file
        is still being written (else `error` says why and the recorder closes); never raises."""
        if self._send_samples() and not self._closing:
            self._check_written()

    def _send_samples(self) -> bool:
        samples, self._samples = self._samples, []
        if not samples or self._closed:
            return False
        try:
            self._send_block(to_block(samples))
        except Exception as exc:  # noqa: BLE001 - losing 1 s of plots beats a crash
            self._report(f"{len(samples)} samples dropped", exc)
        if self._robot is not None:
            try:
                self._robot.send(self._rec, TIMELINE, self._bodies)
            except Exception as exc:  # noqa: BLE001
                self._robot.clear()
                self._report("robot samples dropped", exc)
        return True

    def _check_written(self) -> None:
        """Has the file writer died (disk full, folder gone)? Then stop: `error` says why.

        rerun reports a dead writer either as "File-writer thread shut down prematurely" or,
        depending on a race inside rerun, as a flush that times out — and then every later
        flush or disconnect of that stream blocks for ever (measured). So a timed-out flush
        with a file that has not grown since the last check (a batch of samples sent since)
        counts as dead too, and such a stream is parked, never touched again (`_park`)."""
        try:
            self._rec.flush(timeout_sec=WRITE_CHECK_TIMEOUT_S)
        except Exception as exc:  # noqa: BLE001
            size_b = _size_b(self.path)
            shut_down = "shut down" in str(exc)
            if not shut_down and size_b != self._size_at_check_b:
                self._size_at_check_b = size_b
                self._report("slow flush (the file still grows)", exc)
                return
            self._fail(f"writing {self.path.name} failed (disk full or folder unwritable?): {exc}")
            if shut_down:
                self.close()  # this kind of dead stream still closes (and frees) normally
            else:
                self._park()
            return
        self._size_at_check_b = _size_b(self.path)

    def _fail(self, error: str) -> None:
        self.error = error
        logger.warning("recorder %s: %s", self.path, error)

    def _park(self) -> None:
        """Give up on a stream whose flushes hang: keep it alive and untouched for the rest of
        the process (see `park_stream`), so nothing ever waits on it."""
        self._closed = True
        park_stream(self._rec)
        del self._rec

    def _send_block(self, block: Block, prefix: str = "") -> None:
        if len(block) == 0:
            return
        times = [rr.TimeColumn(TIMELINE, duration=block[:, 0])]
        for s in SERIES:
            self._rec.send_columns(
                prefix + s.path,
                indexes=times,
                columns=rr.Scalars.columns(scalars=s.values(block)),
            )
        zeros = np.zeros(len(block))
        for path, cx, cy, _ in POINTS:
            xyz = np.column_stack((block[:, _C[cx]], block[:, _C[cy]], zeros))
            self._rec.send_columns(
                prefix + path, indexes=times, columns=rr.Points3D.columns(positions=xyz)
            )

    def log_ghost(
        self,
        name: str,
        samples: Sequence[tuple[float, ...]],
        steps_report: Sequence[Mapping[str, Any]],
        summary: str,
    ) -> None:
        """A what-if's other run (app/lab/whatif.py) beside this episode's: the same series,
        points and footsteps under `ghost/<name>/` (`ghost/<name>/plots/cp/x/measured`, ...),
        its styles named after it, and `summary` as an event at its first sample. One
        `send_columns` per series, once per ghost; never raises."""
        if self._closed or not samples:
            return
        prefix = f"ghost/{name}/"
        block = to_block(samples)

        def log() -> None:
            for s in SERIES:
                self._rec.log(
                    prefix + s.path,
                    rr.SeriesLines(colors=[s.color], names=[f"{s.name} ({name})"]),
                    static=True,
                )
            self._send_block(block, prefix)
            for key, solid in (("planned_xy", False), ("landed_xy", True)):
                kind = "landed" if solid else "planned"
                self._log_feet(prefix + f"world/footsteps/{kind}", steps_report, key, solid)

        if self._safe(log) and len(block):
            self.log_event(float(block[0, 0]), "whatif", f"{name}: {summary}")

    def _watch_solvers(self, tel: Telemetry) -> None:
        """A solver failure becomes an event when it starts, not on every failing sample."""
        if tel.mpc_found == self._mpc_failing:
            self._mpc_failing = not tel.mpc_found
            if self._mpc_failing:
                self.log_event(
                    tel.time_s,
                    "solver_failure",
                    f"CP-MPC failed at step {tel.step_index}: {tel.mpc_status}",
                )
        if tel.stepping_found == self._stepping_failing:
            self._stepping_failing = not tel.stepping_found
            if self._stepping_failing:
                self.log_event(
                    tel.time_s, "solver_failure", f"stepping QP failed at step {tel.step_index}"
                )

    # -- discrete things (tens of µs each: call them at events or the sample rate) -----------
    def log_budget(
        self,
        time_s: float,
        realtime_factor: float,
        dropped_sim_s: float,
        mpc_failures: Mapping[str, int],
    ) -> None:
        """The real-time budget at `time_s` (call about once a second): the real-time
        factor, sim time dropped so far [s], and MPC failures so far by solver status (one
        series per status, logged when its count changes)."""
        if self._closed:
            return
        for key, value in (("rtf", realtime_factor), ("dropped", dropped_sim_s)):
            if math.isfinite(value):
                self._safe(self._log_at, time_s, BUDGET_SERIES[key][0], rr.Scalars(value))
        for status, count in mpc_failures.items():
            if self._mpc_failures_logged.get(status) != count:
                self._mpc_failures_logged[status] = count
                path = f"{MPC_FAILURES_PATH}/{_entity_part(status)}"
                self._safe(self._log_at, time_s, path, rr.Scalars(float(count)))

    def log_event(self, time_s: float, kind: str, text: str) -> None:
        """A text line on `events` at `time_s` (push_start/push_end/method_switch/fall/...)."""
        if self._closed:
            return
        level = _EVENT_LEVELS.get(kind, rr.TextLogLevel.INFO)
        self._safe(self._log_at, time_s, "events", rr.TextLog(f"[{kind}] {text}", level=level))

    def log_push(
        self, time_s: float, force_vector_xyz: Iterable[float], pelvis_xyz: Iterable[float]
    ) -> None:
        """An arrow at `world/push` ending at the pelvis, 2 mm per N; call while a push acts.

        The arrow is cleared automatically one sample period after the last call.
        """
        if self._closed:
            return
        force = np.asarray(force_vector_xyz, dtype=np.float64).reshape(3)
        pelvis = np.asarray(pelvis_xyz, dtype=np.float64).reshape(3)
        magnitude_n = float(np.linalg.norm(force))
        if not (math.isfinite(magnitude_n) and np.all(np.isfinite(pelvis))) or magnitude_n == 0:
            self._clear_push(time_s)
            return
        if self._safe(self._log_at, time_s, "world/push", push_arrow(force, pelvis)):
            self._push_shown_until_s = time_s + 1.5 * self.decimation * CONTROL_DT_S

    def _clear_push(self, time_s: float) -> None:
        self._push_shown_until_s = None
        self._safe(self._log_at, time_s, "world/push", rr.Clear(recursive=False))

    def log_footsteps(self, steps_report: Sequence[Mapping[str, Any]]) -> None:
        """Planned (wireframe) and landed (solid) sole boxes, static: call at the end (or again)."""
        if self._closed:
            return
        self._safe(self._log_feet, "world/footsteps/planned", steps_report, "planned_xy", False)
        self._safe(self._log_feet, "world/footsteps/landed", steps_report, "landed_xy", True)

    def _log_feet(
        self, path: str, steps: Sequence[Mapping[str, Any]], key: str, solid: bool
    ) -> None:
        rows = [s for s in steps if s.get(key) is not None and np.all(np.isfinite(s[key]))]
        if not rows:
            return
        hz = SOLE_HALF_SIZE_M[2]
        centers = [(float(s[key][0]), float(s[key][1]), hz) for s in rows]
        # The swing foot lands: support "L" means the right foot stepped.
        colors = [(_RED if s.get("support") == "L" else _BLUE) for s in rows]
        self._rec.log(
            path,
            rr.Boxes3D(
                centers=centers,
                half_sizes=[SOLE_HALF_SIZE_M] * len(rows),
                colors=colors if solid else [_GREY] * len(rows),
                labels=[f"step {s.get('index', '?')}" for s in rows],
                fill_mode=rr.components.FillMode.Solid
                if solid
                else rr.components.FillMode.MajorWireframe,
                show_labels=not solid,
            ),
            static=True,
        )

    # -- end ---------------------------------------------------------------------------------
    def close(self) -> None:
        """Flush the buffers and finish the file (footer). Idempotent; never raises."""
        if self._closed:
            return
        self._closing = True  # close() checks the file itself (blocking flush, footer)
        self.flush()
        self._closed = True
        try:
            self._rec.flush(timeout_sec=CLOSE_FLUSH_TIMEOUT_S)
        except Exception as exc:  # noqa: BLE001 - also called on error paths
            if "shut down" not in str(exc):  # a hung stream: disconnect would block for ever
                self._fail(f"closing {self.path.name} failed: {exc}")
                park_stream(self._rec)
                del self._rec
                return
            self._report("closing the recording failed", exc)
        try:
            self._rec.disconnect()
        except Exception as exc:  # noqa: BLE001
            self._report("disconnecting the recording failed", exc)
        # Drop the last reference, then have rerun free the stream: see release_streams().
        del self._rec
        release_streams()
        if self.error is None and not _has_footer(self.path):
            self.error = f"{self.path.name} is incomplete (no rrd footer): a write failed"
            logger.warning("recorder %s: %s", self.path, self.error)

    @property
    def closed(self) -> bool:
        return self._closed

    # -- helpers -----------------------------------------------------------------------------
    def _log_styles(self) -> None:
        for s in SERIES:
            interpolation = rr.components.InterpolationMode.StepAfter if s.step else None
            self._rec.log(
                s.path,
                rr.SeriesLines(
                    colors=[s.color], names=[s.name], widths=[s.width],
                    interpolation_mode=interpolation,
                ),
                static=True,
            )  # fmt: skip
        for path, _, _, color in POINTS:
            self._rec.log(path, rr.Points3D.from_fields(colors=[color], radii=[0.015]), static=True)
        for path, name, color in BUDGET_SERIES.values():
            self._rec.log(path, rr.SeriesLines(colors=[color], names=[name]), static=True)

    def _log_at(self, time_s: float, path: str, entity: Any) -> None:
        self._rec.set_time(TIMELINE, duration=float(time_s) if math.isfinite(time_s) else 0.0)
        self._rec.log(path, entity)

    def _last_time_s(self) -> float:
        return self._samples[-1][0] if self._samples else 0.0

    def _safe(self, fn: Callable[..., None], *args: Any) -> bool:
        try:
            fn(*args)
        except Exception as exc:  # noqa: BLE001 - recording is best effort by design
            self._report(f"{getattr(fn, '__name__', fn)} failed", exc)
            return False
        return True

    def _report(self, what: str, exc: BaseException) -> None:
        self._errors += 1
        if self._errors <= 10:  # a broken stream would otherwise flood the log at 200 Hz
            logger.warning("recorder %s: %s: %r", self.path, what, exc)
