"""The live lab's knobs (`LabConfig`): pacing, plots, recordings, retention and command rates.

The episode settings a lab starts with (method, DSP scaler, nominal DSP time) default to the
session's own (app/core/session.py `SessionConfig`), so a default exists once.
"""

from __future__ import annotations

from dataclasses import dataclass

from app.core.session import SessionConfig


@dataclass(frozen=True)
class LabConfig:
    """The lab's knobs. Times in wall seconds unless the name says sim."""

    method: str = SessionConfig.method
    dsp_scaler: bool = SessionConfig.dsp_scaler
    t_dsp_s: float = SessionConfig.t_dsp_s
    # The whole-body layer's rate for every episode (paper mode and what-ifs too): README,
    # "Rates"; `pushlab serve --wholebody-hz`
    wholebody_hz: float = SessionConfig.wholebody_hz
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
    # Recordings retention (app/lab/recordings.py): before each new recording the oldest lab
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
    # Command rates (app/lab/rate_limit.py), per second, each with a burst of one second's
    # worth: pushes; episode restarts (reset, controller switch; each builds a new robot,
    # ~0.1 s of the loop); everything else. Beyond them, and with `max_queued_commands`
    # waiting, a command is refused (RateLimited, HTTP 429).
    max_pushes_per_s: float = 20.0
    max_resets_per_s: float = 2.0
    max_commands_per_s: float = 50.0
    max_queued_commands: int = 200
    # /api/state lists this many pushes (the newest) and counts the rest.
    pushes_listed: int = 20
    # What-ifs and replays (app/lab/whatif.py): a second process, started with the loop when
    # `whatif_warm` (`pushlab serve` does), else on the first what-if. It replays the episode
    # on the other controller as the live loop runs (~0.2-0.25 of a core at x1, as much as
    # the live simulation), at this nice level (its ghost runs 5 more), so that the live
    # loop comes first when the cores are short. Measured with `pushlab bench --lab
    # --lab-seconds 40 --whatif krause` (one headless Chromium) on the 2 cores with nothing
    # else running, 2026-12-22 (the loop ~2.5 bare physics steps a tick), real-time factor /
    # Push -> the ghost's first frame: nice 10: 1.000, 1.000, 0.997 / p50 4.8, 4.8, 11.7 s,
    # growing push after push (0.8 -> 12 s: the history could not keep up with the live
    # loop at that weight beside the browser); nice 5: 1.000, 1.000 / 0.47-1.23 s over 8
    # pushes each, not growing; nice 0: 0.985, 0.995 (0.2-0.6 s of sim time dropped) /
    # 0.15-0.45 s. (On a machine loaded by other work, load average 4-10, an older loop
    # measured nice 10 best: 0.93 / 3.6 s, nice 5 0.90 / 7.9 s.) The newest `whatif_keep`
    # ghosts are kept (with their frames, ~0.3 MB each).
    whatif_warm: bool = False
    whatif_nice: int = 5
    whatif_keep: int = 8
