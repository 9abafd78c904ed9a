"""`pushlab bench --recording`: what a .rrd recording costs per control tick, and its size.

One process runs the same episode (Fig. 3(a) by default) without a recording and with the
recordings the tools write, interleaved (A B C D A B C D ...) so the machine's load drifts
over all of them alike, and prints each one's mean loop time per tick (physics + controller +
recording) beside the unrecorded one's as a ratio, its file size and MB per minute of sim
time. Variants: the plots only (what the recordings held before the robot), and plots +
robot (body poses, sole forces, capture region at 50 Hz), with the live lab's 5 s batches
and with `pushlab run`'s 1 s ones.
"""

from __future__ import annotations

import statistics
import tempfile
from pathlib import Path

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


def _one(scenario: str, record: bool, robot: bool, flush: int, folder: Path, i: int):
    session_cfg = SessionConfig(scenario=scenario)
    session = Session(session_cfg)
    config = EpisodeConfig(session=session_cfg)
    path = folder / f"run{i}.rrd"
    if not record:
        run = EpisodeRun(config, session)
        run.advance()
        return run.wall_s / run.ticks_run, None, run.ticks_run * session.sim.dt_s
    with EpisodeRecorder(path, episode_metadata(session_cfg), flush_every_samples=flush) as rec:
        if robot:
            rec.attach_robot(session.sim, session.walker.omega if session.walker else None)
        run = EpisodeRun(config, session, rec)
        run.advance()
        rec.log_footsteps(session.steps_report())
    return run.wall_s / run.ticks_run, path.stat().st_size, run.ticks_run * session.sim.dt_s


def run_recording_bench(scenario: str = "paper-fig3a", repeats: int = 2) -> str:
    """The table (module docstring); `repeats` rounds over all variants."""
    per_tick: dict[str, list[float]] = {k: [] for k in VARIANTS}
    size_b: dict[str, int] = {}
    sim_s = 0.0
    with tempfile.TemporaryDirectory(prefix="pushlab-rec-bench-") as tmp:
        i = 0
        for _ in range(repeats):
            for name, (record, robot, flush) in VARIANTS.items():
                tick_s, size, sim_s = _one(scenario, record, robot, flush, Path(tmp), i)
                i += 1
                per_tick[name].append(tick_s)
                if size is not None:
                    size_b[name] = size
    base = statistics.median(per_tick["no recording"])
    lines = [
        f"recording cost: {scenario}, {sim_s:.1f} s of sim time, {repeats} interleaved rounds "
        "(median loop time per tick; the loop = physics + controller + recording)",
        f"{'variant':<36}{'tick [us]':>10}{'ratio':>8}{'+us/tick':>10}{'file [MB]':>11}"
        f"{'MB/min':>8}",
    ]
    for name in VARIANTS:
        t = statistics.median(per_tick[name])
        mb = size_b.get(name)
        size = f"{mb / 1e6:>11.2f}{mb / 1e6 / (sim_s / 60.0):>8.2f}" if mb else f"{'-':>11}{'-':>8}"
        lines.append(f"{name:<36}{t * 1e6:>10.1f}{t / base:>8.3f}{(t - base) * 1e6:>10.1f}{size}")
    return "\n".join(lines)
