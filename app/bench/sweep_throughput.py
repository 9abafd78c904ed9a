"""Sweep throughput: trials (episodes) per second forked vs from scratch, and parallel efficiency.

One small real sweep (default: proposed, 70 % left, 4 directions, 40 N s resolution, one
re-check at half the answer, the paper's 3 s survive window: ~16 trials) is run on a fresh
cache on the local pool:

- 1 worker from scratch (`--no-fork`) and 1 worker forked: the speedup of forking;
- 2 workers forked (and from scratch with `full_parallel`): parallel efficiency
  = throughput with 2 workers / (2 x throughput with 1).

Efficiency below 1 has three causes this reports apart where it can: the rounds' tails (a round
of 4 trials on 2 workers is even, a round of 3 is not), every worker simulating each pre-push
history it forks from once, and the cores themselves (two busy processes on two cores share
caches and memory bandwidth, and on a shared machine other users' load). The 1-minute load
average is printed beside each run so a noisy number can be recognised as such.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from app.batch.engines import LocalPoolEngine
from app.batch.sweep import SweepConfig, run_sweep
from app.batch.trials import SURVIVE_AFTER_S, TrialCache

BENCH_CONFIG = SweepConfig(
    methods=("proposed",),
    remaining_fractions=(0.7,),
    n_directions=4,
    resolution_ns=40.0,
    check_fractions=(0.5,),
    survive_after_s=SURVIVE_AFTER_S,
)


@dataclass(frozen=True)
class BenchRun:
    workers: int
    forked: bool
    trials: int
    wall_s: float
    histories: int
    utilization: float
    trial_wall_s_total: float
    load_avg_1min: float

    @property
    def s_per_trial(self) -> float:
        """Mean wall time of one trial in its worker [s] (history simulations included)."""
        return self.trial_wall_s_total / self.trials if self.trials else 0.0

    @property
    def trials_per_s(self) -> float:
        return self.trials / self.wall_s if self.wall_s > 0 else 0.0

    def label(self) -> str:
        return f"{'forked' if self.forked else 'from t=0':<9} x{self.workers}"


def _warm_up(sleep_s: float) -> int:
    time.sleep(sleep_s)  # long enough that every worker takes one
    return os.getpid()


def bench_run(cfg: SweepConfig, workers: int, forked: bool) -> BenchRun:
    """One sweep of `cfg` on a fresh cache (nothing cached: every trial is simulated)."""
    with tempfile.TemporaryDirectory(prefix="pushlab-sweep-bench-") as tmp:
        engine = LocalPoolEngine(workers=workers)
        try:
            # Start the workers (and their imports) before the clock: not sweep throughput.
            engine.map(_warm_up, [0.5] * workers)
            t0 = time.perf_counter()
            result = run_sweep(cfg, engine, TrialCache(Path(tmp) / "cache.jsonl"), fork=forked)
            wall = time.perf_counter() - t0
        finally:
            engine.close()
    run = result.run
    return BenchRun(
        workers,
        forked,
        run["trials_run"],
        wall,
        run["histories_simulated"],
        run["worker_utilization"],
        run["trial_wall_s_total"],
        os.getloadavg()[0],
    )


def parallel_efficiency(one: BenchRun, many: BenchRun) -> float:
    """Throughput with n workers / (n x throughput with 1)."""
    return many.trials_per_s / (many.workers * one.trials_per_s)


def run_sweep_bench(
    cfg: SweepConfig = BENCH_CONFIG,
    workers: int = 2,
    full_parallel: bool = False,
    full: bool = True,
) -> str:
    """Run the benchmark sweeps and return the report (the text `pushlab bench` would print).

    full=False skips the runs from t = 0 (no speedup line, only the forked efficiency).
    """
    if not (2 <= workers <= (os.cpu_count() or 1)):
        raise ValueError(f"workers={workers} is outside the allowed range [2, {os.cpu_count()}]")
    fork1, forkn = bench_run(cfg, 1, True), bench_run(cfg, workers, True)
    runs = [fork1, forkn]
    if full:
        full1 = bench_run(cfg, 1, False)
        runs.insert(0, full1)
        if full_parallel:
            runs.append(bench_run(cfg, workers, False))
    lines = [
        f"sweep bench: {len(cfg.directions_deg())} directions of {', '.join(cfg.methods)}, "
        f"survive window {cfg.survive_after_s:g} s, on {os.cpu_count()} cores",
        f"{'run':<13}{'trials':>7}{'wall [s]':>10}{'trials/s':>10}{'s/trial':>9}"
        f"{'histories':>10}{'busy':>7}{'load':>6}",
    ]
    for r in runs:
        lines.append(
            f"{r.label():<13}{r.trials:>7}{r.wall_s:>10.1f}{r.trials_per_s:>10.3f}"
            f"{r.s_per_trial:>9.2f}{r.histories:>10}{100 * r.utilization:>6.0f}%"
            f"{r.load_avg_1min:>6.1f}"
        )
    if full:
        speedup = fork1.trials_per_s / full1.trials_per_s
        lines.append(f"forking speedup, 1 worker: x{speedup:.2f}")
    lines.append(
        f"parallel efficiency, forked, {workers} workers: {parallel_efficiency(fork1, forkn):.2f}"
        " (s/trial: the cores' sharing; busy: idle round tails)"
    )
    if full and full_parallel:
        eff = parallel_efficiency(full1, runs[-1])
        lines.append(f"parallel efficiency, from t=0, {workers} workers: {eff:.2f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m app.bench.sweep_throughput", description=__doc__)
    p.add_argument("--directions", type=int, default=BENCH_CONFIG.n_directions)
    p.add_argument("--survive-s", type=float, default=BENCH_CONFIG.survive_after_s)
    p.add_argument("--workers", type=int, default=2, help="workers of the parallel runs")
    p.add_argument("--full-parallel", action="store_true", help="also from t=0 on n workers")
    p.add_argument("--forked-only", action="store_true", help="skip the runs from t=0")
    args = p.parse_args(argv)
    cfg = SweepConfig(
        methods=BENCH_CONFIG.methods,
        remaining_fractions=BENCH_CONFIG.remaining_fractions,
        n_directions=args.directions,
        resolution_ns=BENCH_CONFIG.resolution_ns,
        check_fractions=BENCH_CONFIG.check_fractions,
        survive_after_s=args.survive_s,
    )
    print(run_sweep_bench(cfg, args.workers, args.full_parallel, full=not args.forked_only))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
