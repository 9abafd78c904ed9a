"""What one rerun recording leaves in this process, without the simulation (issue 13).

Usage: .venv/bin/python docs/soak/rerun_recordings.py MODE [N]   (N recordings, default 300)

Each of N recordings is opened, written as MODE says, closed and freed (as the lab does),
then gc + malloc_trim, then the resident set is read. Printed: the RSS growth per recording
(least squares over all but the first 20, Newey-West standard error) and in each half.

MODE:
  bare            a RecordingStream saved to a file, flushed, disconnected, released
  blueprint       ... plus a freshly built default blueprint (new view / container ids)
  same-blueprint  ... plus one blueprint built once (the same ids every time)
  paths-unique    ... plus 100 static TextLogs at entity paths never seen before
  paths-same      ... plus 100 static TextLogs at the same 100 paths every time
  recorder        app.core.recorder.EpisodeRecorder opened and closed (as the lab's episodes)
  recorder-data   ... with 3 s of samples (600 rows) and 5 events

SRC=DIR runs another source tree's `app` (e.g. `git archive` of an older commit).
"""

from __future__ import annotations

import gc
import os
import sys
import tempfile
import uuid
from pathlib import Path

sys.path.insert(0, os.environ.get("SRC", str(Path(__file__).resolve().parents[2])))

import numpy as np  # noqa: E402
import rerun as rr  # noqa: E402

from app.bench.process_stats import process_sample  # noqa: E402
from app.bench.soak_stats import fit_slope_hac  # noqa: E402
from app.core import recorder as R  # noqa: E402
from app.lab import malloc  # noqa: E402

MODES = (
    "bare",
    "blueprint",
    "same-blueprint",
    "paths-unique",
    "paths-same",
    "recorder",
    "recorder-data",
)


def fresh_blueprint() -> object:
    """A newly built default blueprint (new ids), whether or not this tree caches it."""
    return getattr(R.default_blueprint, "__wrapped__", R.default_blueprint)()


def one(mode: str, path: Path, k: int, shared: list[object]) -> None:
    if mode.startswith("recorder"):
        meta = {"scenario": "walk", "method": "proposed", "episode": k}
        er = R.EpisodeRecorder(path, meta, flush_every_samples=1000)
        if mode == "recorder-data":
            block = np.random.default_rng(k).normal(size=(600, len(R._ROW)))
            block[:, 0] = np.arange(600) * 0.005
            er._send_block(block)
            for j in range(5):
                er.log_event(0.5 * j, "push", f"push {j}")
        er.close()
        return
    rec = rr.RecordingStream(R.APPLICATION_ID, recording_id=f"pushlab-{uuid.uuid4().hex[:12]}")
    rec.save(path)
    if mode == "blueprint":
        R.send_blueprint(rec, fresh_blueprint())  # type: ignore[arg-type]
    elif mode == "same-blueprint":
        if not shared:
            shared.append(fresh_blueprint())
        R.send_blueprint(rec, shared[0])  # type: ignore[arg-type]
    elif mode.startswith("paths"):
        for j in range(100):
            tag = uuid.uuid4().hex if mode == "paths-unique" else f"{j:032x}"
            rec.log(f"view/{tag}", rr.TextLog("x"), static=True)
    rec.flush(timeout_sec=5)
    rec.disconnect()
    del rec
    R.release_streams()


def main() -> int:
    mode = sys.argv[1] if len(sys.argv) > 1 else "recorder"
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 300
    if mode not in MODES:
        raise SystemExit(f"MODE={mode!r} is unknown; one of {', '.join(MODES)}")
    malloc.limit_arenas(2)  # as `pushlab serve`
    tmp = Path(tempfile.mkdtemp(prefix="pushlab-rerun-recordings-"))
    rss: list[float] = []
    shared: list[object] = []
    for k in range(n):
        one(mode, tmp / f"r{k % 5}.rrd", k, shared)
        gc.collect()
        malloc.trim()
        rss.append(process_sample().rss_mb)
    late = np.array(rss[20:])
    h = len(late) // 2
    fits = [fit_slope_hac(np.arange(len(y)), y, 10) for y in (late, late[:h], late[h:])]
    f, f1, f2 = (1e3 * x.slope for x in fits)
    s, s1, s2 = (1e3 * x.se for x in fits)
    print(
        f"{mode}: {n} recordings, RSS {rss[20]:.1f} -> {rss[-1]:.1f} MB after the first 20: "
        f"{f:+.1f} ± {s:.1f} kB/recording (first half {f1:+.1f} ± {s1:.1f}, second half "
        f"{f2:+.1f} ± {s2:.1f})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
