"""The live lab's recording of the current episode: one .rrd per episode (or per part).

Each episode (reset to reset) is recorded by app/core/recorder.py's EpisodeRecorder, closed
(a complete file) when the episode ends and on `Lab.stop()`; an episode longer than
LabConfig.max_recording_s continues in a new file. Before each file the folder is pruned to
LabConfig's retention (app/lab/recordings.py). When the folder cannot be written or the disk
is nearly full, the lab runs on without recording and says why (`error`, shown as
`recording_error` in /api/state and the UI); the next episode tries again.

`EpisodeRecording` belongs to the loop thread, like the session it records.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from app.core.session import Session
from app.lab.config import LabConfig
from app.lab.recordings import free_disk_mb, mark_incomplete, prune_recordings
from controller.telemetry import Telemetry

log = logging.getLogger(__name__)

DISK_CHECK_EVERY_S = 2.0  # wall seconds between free-space checks while recording


class Recorder(Protocol):
    """What the lab needs of app/core/recorder.py's EpisodeRecorder (tests may pass their own)."""

    # True when the next log_tick keeps its telemetry (the lab builds it only then)
    @property
    def samples_next_tick(self) -> bool: ...
    def log_tick(self, tel: Telemetry | None, tick_wall_s: float = ...) -> None: ...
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
    """One episode's .rrd: app/core/recorder.py's EpisodeRecorder (fed every tick, it samples at
    200 Hz and batches with send_columns)."""
    from app.core.recorder import EpisodeRecorder

    return EpisodeRecorder(path, metadata, flush_every_samples=LAB_FLUSH_EVERY_SAMPLES)


class EpisodeRecording:
    """The file being written for this episode, if any, and why not when there is none.

    `recorder`: what the loop feeds (None when not recording); `path`: its file; `error`: why
    this episode is not being recorded (None while it is, or with recording off). `on_error`
    is told each such reason (the lab logs it as an event)."""

    def __init__(
        self, folder: Path, factory: RecorderFactory, on_error: Callable[[str], None]
    ) -> None:
        self.folder = folder
        self._factory = factory
        self._on_error = on_error
        self.recorder: Recorder | None = None
        self.path: Path | None = None
        self.error: str | None = None
        self._next_disk_check_s = 0.0
        self.part = 1  # file number within the episode
        self.start_s = 0.0  # sim time the current file starts at

    def open(
        self, cfg: LabConfig, part: int, start_s: float, label: str, metadata: dict[str, Any]
    ) -> None:
        """Start file `part` of an episode at sim time `start_s` (0 for the first part):
        `lab-<stamp>-<label>[-partN].rrd`, unless recording is off or cannot start."""
        self.path = None
        self.error = None
        self.part = part
        self.start_s = start_s
        if not cfg.record:
            return
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            free_mb = free_disk_mb(self.folder)
            if free_mb < cfg.min_free_disk_mb:
                raise OSError(
                    f"only {free_mb:.0f} MB free on the disk of {self.folder}, "
                    f"below LabConfig.min_free_disk_mb={cfg.min_free_disk_mb:g}"
                )
            # Room for this one: at most max_recordings files once it exists.
            prune_recordings(self.folder, cfg.max_recordings - 1, cfg.max_recordings_mb)
            stamp = time.strftime("%Y%m%d-%H%M%S")
            suffix = f"-part{part}" if part > 1 else ""
            path = self.folder / f"lab-{stamp}-{label}{suffix}.rrd"
            self.recorder = self._factory(path, metadata)
            self.path = path
        except Exception as exc:  # noqa: BLE001 — no recording is better than no lab
            self.recorder = None
            self._not_recording(f"recording not started: {exc}")

    def close(self, reason: str, session: Session) -> None:
        """End the file (a complete one): the episode's end event and footsteps, then close."""
        rec, self.recorder = self.recorder, None
        if rec is None:
            return
        try:
            rec.log_event(session.time_s, "episode_end", reason)
            rec.log_footsteps(session.steps_report())
            rec.close()
        except Exception:  # noqa: BLE001
            log.exception("could not close the recording %s", self.path)
        if rec.error is not None:
            self._lost(rec.error)

    def failed(self) -> bool:
        """True (and the file marked incomplete) when rerun's writer died: disk full, folder
        gone; the lab then runs on without recording."""
        rec = self.recorder
        if rec is None or rec.error is None:
            return False
        self.recorder = None
        rec.close()
        self._lost(rec.error)
        return True

    def check_disk(self, cfg: LabConfig, now: float, session: Session) -> None:
        """Every DISK_CHECK_EVERY_S wall seconds: below LabConfig.min_free_disk_mb the file
        is closed while there is still room, so it stays complete, and recording stops."""
        if now < self._next_disk_check_s:
            return
        self._next_disk_check_s = now + DISK_CHECK_EVERY_S
        try:
            free_mb = free_disk_mb(self.folder)
        except OSError as exc:
            free_mb, why = 0.0, f"the recordings folder is gone ({exc})"
        else:
            why = (
                f"only {free_mb:.0f} MB free on the disk, below "
                f"LabConfig.min_free_disk_mb={cfg.min_free_disk_mb:g}"
            )
        if free_mb < cfg.min_free_disk_mb:
            self.close("disk nearly full", session)
            if self.error is None:  # closed complete: keep it, stop recording
                self.path = None
                self._not_recording(f"recording stopped: {why}")

    def _lost(self, error: str) -> None:
        kept = mark_incomplete(self.path) if self.path else None
        self.path = None
        tail = f"; what was written is kept as {kept.name}" if kept is not None else ""
        self._not_recording(f"recording failed: {error}{tail}")

    def _not_recording(self, why: str) -> None:
        self.error = why
        self._on_error(why)
