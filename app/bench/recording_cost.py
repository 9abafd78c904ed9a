"""`pushlab bench --recording`: what a .rrd recording costs per control tick, and its size.

One process runs the same episode (Fig. 3(a) by default) without a recording and with the
recordings the tools write, interleaved (A B C D A B C D ...) so the machine's load drifts
over all of them alike, and prints for each: the loop time per tick (physics + controller +
recording; the fastest round, the one least disturbed by other work on the machine) and its
ratio to the unrecorded loop's; the recorder's own time per tick measured inside the same
runs (every call into it timed, its close included: the cost without the load drift between
runs) and its share of the loop; the file size and MB per minute of sim time. Variants: the
plots only (what the recordings held before the robot), and plots + robot (body poses, sole
forces, capture region at 50 Hz), with the live lab's 5 s batches and `pushlab run`'s 1 s.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from app.core.episode import EpisodeConfig, EpisodeRun
from app.core.recorder import DEFAULT_FLUSH_EVERY_SAMPLES, EpisodeRecorder, episode_metadata
from app.core.session import Session, SessionConfig
from app.lab.recording import LAB_FLUSH_EVERY_SAMPLES

# name -> (record?, attach the robot?, samples per batch)
VARIANTS: dict[str, tuple[bool, bool, int]] = {
    "no recording": (False, False, 0),
    "plots only, lab batches (5 s)": (True, False, LAB_FLUSH_EVERY_SAMPLES),
    "plots + robot, lab batches (5 s)": (True, True, LAB_FLUSH_EVERY_SAMPLES),
    "plots + robot, run batches (1 s)": (True, True, DEFAULT_FLUSH_EVERY_SAMPLES),
}


class _Timed:
    """The recorder with the wall time of every call into it summed (`spent_s`)."""

    def __init__(self, inner: EpisodeRecorder) -> None:
        self._inner = inner
        self.spent_s = 0.0

    def __getattr__(self, name: str) -> Any:
        fn = getattr(self._inner, name)
        if not callable(fn):
            return fn

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.spent_s += time.perf_counter() - t0

        return timed


def _one(
    scenario: str, record: bool, robot: bool, flush: int, folder: Path, i: int
) -> tuple[float, float, int | None, float]:
    """(loop time per tick, recorder time per tick, file bytes, sim seconds) of one run."""
    session_cfg = SessionConfig(scenario=scenario)
    session = Session(session_cfg)
    config = EpisodeConfig(session=session_cfg)
    if not record:
        run = EpisodeRun(config, session)
        run.advance()
        return run.wall_s / run.ticks_run, 0.0, None, run.ticks_run * session.sim.dt_s
    path = folder / f"run{i}.rrd"
    rec = _Timed(EpisodeRecorder(path, episode_metadata(session_cfg), flush_every_samples=flush))
    if robot:
        rec.attach_robot(session.sim, session.walker.omega if session.walker else None)
    run = EpisodeRun(config, session, rec)
    run.advance()
    rec.log_footsteps(session.steps_report())
    rec.close()
    n = run.ticks_run
    return run.wall_s / n, rec.spent_s / n, path.stat().st_size, n * session.sim.dt_s


def run_recording_bench(scenario: str = "paper-fig3a", repeats: int = 3) -> str:
    """The table (module docstring); `repeats` rounds over all variants."""
    loop: dict[str, list[float]] = {k: [] for k in VARIANTS}
    inside: dict[str, list[float]] = {k: [] for k in VARIANTS}
    size_b: dict[str, int] = {}
    sim_s = 0.0
    with tempfile.TemporaryDirectory(prefix="pushlab-rec-bench-") as tmp:
        i = 0
        for _ in range(repeats):
            for name, (record, robot, flush) in VARIANTS.items():
                tick_s, rec_s, size, sim_s = _one(scenario, record, robot, flush, Path(tmp), i)
                i += 1
                loop[name].append(tick_s)
                inside[name].append(rec_s)
                if size is not None:
                    size_b[name] = size
    base = min(loop["no recording"])
    lines = [
        f"recording cost: {scenario}, {sim_s:.1f} s of sim time, {repeats} interleaved rounds",
        "loop = physics + controller + recording per tick (fastest round) and its ratio to no "
        "recording; recorder = time inside the recorder per tick in the same runs (median) "
        "and its share of the loop",
        f"{'variant':<34}{'loop [us]':>10}{'ratio':>7}{'recorder [us]':>14}{'share':>7}"
        f"{'file [MB]':>10}{'MB/min':>8}",
    ]
    for name in VARIANTS:
        t = min(loop[name])
        r = statistics.median(inside[name])
        share = statistics.median(rs / ts for rs, ts in zip(inside[name], loop[name], strict=True))
        mb = size_b.get(name)
        size_txt = (
            f"{mb / 1e6:>10.2f}{mb / 1e6 / (sim_s / 60.0):>8.2f}" if mb else f"{'-':>10}{'-':>8}"
        )
        lines.append(
            f"{name:<34}{t * 1e6:>10.1f}{t / base:>7.3f}{r * 1e6:>14.1f}{share:>7.1%}{size_txt}"
        )
    return "\n".join(lines)
