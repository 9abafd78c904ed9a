"""`pushlab compare`: the largest endurable impulse of each method for one push direction and
timing, as a table (the paper's method comparison at a single point of its polygons)."""

from __future__ import annotations

import argparse
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

from app.batch.thresholds import Bisection, max_endurable_force
from app.core.overrides import add_set_argument, parse_overrides
from app.core.session import SessionConfig
from controller.methods import method_names, method_spec

PUSH_DURATION_S = 0.2
PAPER_ORDER = "proposed > krause > zmp-mpc; fixed (no stepping) lowest"


@dataclass(frozen=True)
class CompareJob:
    method: str
    dsp_scaler: bool
    t_dsp_s: float
    direction_deg: float
    remaining_fraction: float
    max_force_n: float
    resolution_n: float
    fork: bool = True  # trials forked from one pre-push history per job (same results)
    scenario: str = "walk-in-place"  # or 'walk' from the velocity command below
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    yaw_rate_radps: float = 0.0
    overrides: tuple[tuple[str, Any], ...] = ()  # --set (app/core/overrides.py)


def run_job(job: CompareJob) -> tuple[CompareJob, Bisection]:
    base = SessionConfig(
        scenario=job.scenario,
        method=job.method,
        dsp_scaler=job.dsp_scaler,
        t_dsp_s=job.t_dsp_s,
        vx_mps=job.vx_mps,
        vy_mps=job.vy_mps,
        yaw_rate_radps=job.yaw_rate_radps,
        overrides=job.overrides,
    )
    result = max_endurable_force(
        base,
        job.direction_deg,
        job.remaining_fraction,
        hi_n=job.max_force_n,
        resolution_n=job.resolution_n,
        duration_s=PUSH_DURATION_S,
        fork=job.fork,
    )
    return job, result


def format_table(rows: list[tuple[CompareJob, Bisection]]) -> str:
    lines = [
        f"{'method':<14}{'DSP scaler':>11}{'endured [N s]':>15}{'fell at [N s]':>15}{'trials':>8}",
    ]
    for job, b in sorted(rows, key=lambda r: -r[1].survived_n):
        failed = f"{b.failed_n * PUSH_DURATION_S:.1f}" if b.failed_n is not None else "-"
        lines.append(
            f"{job.method:<14}{'on' if job.dsp_scaler else 'off':>11}"
            f"{b.survived_n * PUSH_DURATION_S:>15.1f}{failed:>15}{len(b.trials):>8}"
        )
    lines.append(f"paper's ordering: {PAPER_ORDER}")
    lines.append(
        "note: bisection assumes every weaker push is survived; `pushlab sweep` re-checks that"
    )
    return "\n".join(lines)


def cmd_compare(args: argparse.Namespace) -> int:
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    for m in methods:
        method_spec(m)  # refuses unknown names with the valid list
    if not (0.0 < args.remaining <= 1.0):
        raise ValueError(f"--remaining={args.remaining} is outside the allowed range (0, 1]")
    if args.scenario not in ("walk-in-place", "walk"):
        raise ValueError(f"--scenario={args.scenario!r} is not allowed: walk-in-place or walk")
    if args.scenario == "walk":
        from controller.footsteps import StepLimits

        StepLimits().check(args.vx, args.vy, args.yaw_rate)
    if not (0.0 < args.resolution_ns <= 50.0):
        raise ValueError(f"--resolution-ns={args.resolution_ns} is outside (0, 50] N s")
    overrides = parse_overrides(args.overrides)
    jobs = [
        CompareJob(
            method=m,
            dsp_scaler=args.dsp_scaler and method_spec(m).stepping is not None,
            t_dsp_s=args.t_dsp,
            direction_deg=args.direction,
            remaining_fraction=args.remaining,
            max_force_n=args.max_force_n,
            resolution_n=args.resolution_ns / PUSH_DURATION_S,
            fork=not args.no_fork,
            scenario=args.scenario,
            vx_mps=args.vx,
            vy_mps=args.vy,
            yaw_rate_radps=args.yaw_rate,
            overrides=overrides,
        )
        for m in methods
    ]
    workers = max(1, min(args.workers or (os.cpu_count() or 1), len(jobs)))
    # spawn: each worker builds its own MuJoCo/pinocchio models from scratch.
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        rows = list(pool.map(run_job, jobs))
    print(
        f"largest endurable impulse, push toward θ = {args.direction:g} deg for "
        f"{PUSH_DURATION_S} s at {args.remaining:.0%} of step 4's SSP left"
        + (
            f", walking at vx {args.vx:g}, vy {args.vy:g} m/s, yaw rate {args.yaw_rate:g} rad/s"
            if args.scenario == "walk"
            else ", walking in place"
        )
    )
    print(format_table(rows))
    return 0


def add_compare_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from app.cli import _on_off

    p = sub.add_parser("compare", help="largest endurable impulse of each method, as a table")
    p.add_argument("--methods", default=",".join(method_names()), help="comma-separated")
    p.add_argument("--direction", type=float, default=270.0, help="push direction θ [deg]")
    p.add_argument("--remaining", type=float, default=0.7, help="fraction of the SSP left")
    p.add_argument("--resolution-ns", type=float, default=1.0, help="bisection resolution [N s]")
    p.add_argument("--max-force-n", type=float, default=800.0, help="upper end of the search [N]")
    p.add_argument("--dsp-scaler", type=_on_off, default=False, metavar="on|off")
    p.add_argument("--t-dsp", type=float, default=0.3, help="nominal double support [s]")
    p.add_argument(
        "--scenario",
        default="walk-in-place",
        help="walk-in-place (the paper's protocol, default) | walk (from --vx/--vy/--yaw-rate)",
    )
    p.add_argument("--vx", type=float, default=0.0, help="walk: forward speed [m/s]")
    p.add_argument("--vy", type=float, default=0.0, help="walk: lateral speed [m/s]")
    p.add_argument("--yaw-rate", type=float, default=0.0, help="walk: yaw rate [rad/s]")
    p.add_argument("--workers", type=int, default=0, help="processes (default: one per core)")
    p.add_argument(
        "--no-fork",
        action="store_true",
        help="simulate every trial from t = 0 instead of forking it from the shared pre-push "
        "history (same results, ~3x slower)",
    )
    add_set_argument(p)
    p.set_defaults(func=cmd_compare)
