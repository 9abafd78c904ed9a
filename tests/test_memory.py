"""A lab that runs for days: episodes leave nothing behind.

What each episode left on main (e930416), measured with app/bench/process_stats.py and tracemalloc
between resets: two rerun RecordingStreams that were never freed (the episode's own, kept in
rerun's registry after close, and the blueprint stream `send_blueprint` makes, kept alive by
its memory sink) — 4 threads and ~1.6 MB of RSS per episode in `pushlab serve`, none of it
visible to tracemalloc (Rust memory: 0.05 MB of Python heap over 15 episodes) or to
gc.get_objects() (no type grew). The heap freeze at reset kept nothing (recording off: flat).
Then a fresh blueprint per episode: its new view ids are entity paths rerun interns for good
(~20 kB per episode; app/core/recorder.py `default_blueprint`). What is left is measured in
docs/soak/README.md (docs/soak/episode_memory.py).
"""

from __future__ import annotations

import gc
import tracemalloc

import pytest

from app.bench.process_stats import process_sample
from app.bench.soak_stats import fit_slope
from app.lab.commands import PlayCommand, PushCommand, ResetCommand
from app.lab.config import LabConfig
from app.lab.loop import Lab
from tests.helpers import wait_for

WARMUP_EPISODES = 20
EPISODES = 60
# 40 episodes measured after 20 (was 20 after 10): on 2026-12-22 the 20-after-10 fit failed
# without any leak -- standalone +321, +528, +681 kB/episode on the code of two sessions, and
# once in CI (a +6 MB step at one episode) -- while 80 episodes in a row levelled off at
# ~420 MB, 20-episode windows fitting +33, +96, -31 kB/episode. Twice the episodes cut the
# fit's noise ~2.8x (its error falls as n^-1.5), and a leak's fitted growth doubles with the
# window, so the bound below tells the two apart better than before.
# Earlier, with 20 episodes after 10 and a bound of 5 MB over the window, measured with this test on
# the shared 2 cores (0.3 s of sim time and one push each), 3 runs: RSS +2.4, -0.4, +1.6 MB (fit +65
# ± 25, -124 ± 87, +73 ± 28 kB/episode), 0 threads, Python heap +0.29 MB each time (the current
# episode's Session and the loop's full timing deques, allocated after tracing began: an offset, not
# growth). Leaks injected on purpose at the top of Lab._reset, each failing: the old Session kept
# (RSS +177 MB, Python heap +6.1 MB), 300 kB malloc'd and touched but never freed (RSS +9.4 MB,
# Python heap +0.31: only the RSS bound sees it), 300 kB of Python bytes kept (RSS +7.0 MB, Python
# heap +6.1 MB). That margin was twice the largest growth seen without a leak (allocators grow in
# steps of ~2 MB when a heap or arena grows); the slope bound now sits between the fits without a
# leak and the 0.3 MB-per-episode one (~130 MB/h at the soak's 430 episodes per hour), measured in
# the test below.
RSS_MARGIN_KB_PER_EPISODE = 200.0  # the fitted slope's bound; below it: allocator noise
PYTHON_HEAP_MARGIN_MB = 1.5


def _set_playing(lab: Lab, playing: bool) -> None:
    ticket = lab.submit(PlayCommand(playing))
    assert ticket.wait(10.0) and ticket.error is None


def _tracemalloc_switch(lab: Lab, on: bool) -> None:
    """tracemalloc started or stopped with the lab paused: switching it swaps Python's raw
    allocator, which CPython 3.11 does not do safely against another thread's raw
    allocations (python/cpython#128679), and the tick's compiled kernels allocate that way
    (numba's runtime uses PyMem_RawMalloc). Measured: a thread calling the MPC gradient's
    kernel in a loop while the main thread starts and stops tracemalloc segfaults within
    40 s; numpy's allocations in its place do not; this test crashed at (or right after)
    `tracemalloc.stop()`, inside that kernel, in 3 of 17 runs here and once in CI on
    2026-12-22, since the MPC's gradient is compiled; with the loop paused: 0 in 7."""
    _set_playing(lab, False)
    try:
        if on:
            tracemalloc.start()
        else:
            tracemalloc.stop()
    finally:
        _set_playing(lab, True)


def _episode(lab: Lab, k: int) -> None:
    t0 = lab.state()["time_s"]
    push = lab.submit(PushCommand(60.0, (30.0 * k) % 360.0, 0.1), source="test")
    assert push.wait(10.0) and push.error is None
    wait_for(lambda: lab.state()["time_s"] > t0 + 0.3, timeout_s=60.0)
    ticket = lab.submit(ResetCommand("memory test"))
    assert ticket.wait(30.0) and ticket.error is None


@pytest.mark.slow
def test_thirty_episodes_leave_no_threads_and_no_memory_behind(tmp_path):
    # Resets as fast as the loop allows: the test is about what they leave, not their rate.
    lab = Lab(LabConfig(recordings_dir=str(tmp_path / "rec"), max_resets_per_s=100.0))
    lab.start()
    rss: list[float] = []
    try:
        for k in range(WARMUP_EPISODES):
            _episode(lab, k)
        gc.collect()
        warm = process_sample()
        _tracemalloc_switch(lab, True)  # Python allocations from here on alive at the end
        for k in range(WARMUP_EPISODES, EPISODES):
            _episode(lab, k)
            rss.append(process_sample().rss_mb)
        gc.collect()
        python_heap_mb = tracemalloc.get_traced_memory()[0] / 2**20
        _tracemalloc_switch(lab, False)
        last = process_sample()
        episode = lab.state()["episode"]
    finally:
        if tracemalloc.is_tracing():  # (a failure above): stop it with the loop paused
            _tracemalloc_switch(lab, False)
        lab.stop()
    growth = last.rss_mb - warm.rss_mb
    slope = fit_slope(range(len(rss)), rss)
    print(
        f"\n{EPISODES - WARMUP_EPISODES} episodes after {WARMUP_EPISODES}: RSS "
        f"{warm.rss_mb:.1f} -> {last.rss_mb:.1f} MB ({growth:+.1f}; fit "
        f"{1e3 * slope.slope:+.0f} ± {1e3 * slope.se:.0f} kB/episode), Python heap "
        f"{python_heap_mb:+.2f} MB, threads {warm.threads} -> {last.threads}, fds {warm.fds} "
        f"-> {last.fds}"
    )
    assert episode == EPISODES + 1
    assert len(list((tmp_path / "rec").glob("*.rrd"))) == EPISODES + 1
    assert last.threads == warm.threads, "an episode left threads behind (a rerun stream?)"
    assert last.fds <= warm.fds, "an episode left files open"
    assert python_heap_mb < PYTHON_HEAP_MARGIN_MB, "Python objects kept from episode to episode"
    # The trend over the 20 episodes, not two single samples: RSS alternates by ~3 MB from
    # one episode to the next once the suite's process is large (CI on 24ece5b+: 736.2 ->
    # 741.5 MB end to end, +5.3 MB, from a low sample to a high one, while the fit was
    # +58 ± 58 kB/episode). The leaks injected above grow it by 7-177 MB either way; the
    # 300 kB malloc leak measured again with this bound: fit +616 ± 95 kB/episode, fails.
    # With 40 episodes (2026-12-22): fits without a leak +111 ± 40 and -19 ± 28 kB/episode;
    # the 300 kB malloc leak injected again at the top of Lab._reset: +355 ± 32, fails.
    fitted_kb = 1e3 * slope.slope
    assert fitted_kb < RSS_MARGIN_KB_PER_EPISODE, f"RSS by episode after the warm-up: {rss}"


def test_a_long_episode_continues_in_new_files_each_complete(tmp_path):
    """What rerun holds for an open file grows with it, so an episode that walks for hours
    is recorded in parts of LabConfig.max_recording_s of sim time (1 s here), each closed
    and complete, with the part and its start time in its metadata."""
    import subprocess
    import sys
    from pathlib import Path

    lab = Lab(LabConfig(recordings_dir=str(tmp_path / "rec"), max_recording_s=1.0))
    lab.start()
    try:
        wait_for(lambda: lab.state()["time_s"] > 3.2, timeout_s=60.0)
        state = lab.state()
    finally:
        lab.stop()
    assert state["episode"] == 1
    files = sorted((tmp_path / "rec").glob("*.rrd"))
    names = [f.name for f in files]
    assert len(files) >= 4 and sum("-part" in n for n in names) == len(files) - 1, names
    assert {f"-part{k}.rrd" for k in (2, 3, 4)} <= {n[n.index("-part") :] for n in names[1:]}
    rerun = Path(sys.executable).with_name("rerun")
    for path in files:
        out = subprocess.run([str(rerun), "rrd", "verify", str(path)], capture_output=True)
        assert out.returncode == 0, path.name
