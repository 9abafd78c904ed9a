"""`pushlab compare`: the largest endurable impulse of each method at one point
(app/batch/compare.py) from the command line."""

from __future__ import annotations

import argparse
import os
from typing import Any

from app.batch.bisection import CAP_N
from app.batch.compare import PUSH_DURATION_S, CompareJob, format_table, run_compare
from app.batch.sweep import SweepConfig
from app.cli.args import (
    add_episode_dsp_args,
    add_push_form_args,
    add_set_argument,
    add_walk_args,
    add_wholebody_arg,
    default_of,
    push_form_from,
)
from app.core.overrides import parse_overrides
from controller.footsteps import StepLimits
from controller.methods import method_names, method_spec

# The paper's Fig. 3(a) push by default: toward −x at 70 % of step 4's SSP left.
DIRECTION_DEG = 270.0
REMAINING_FRACTION = 0.7


def cmd_compare(args: argparse.Namespace) -> int:
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    for m in methods:
        method_spec(m)  # refuses unknown names with the valid list
    if not (0.0 < args.remaining <= 1.0):
        raise ValueError(f"--remaining={args.remaining} is outside the allowed range (0, 1]")
    if args.scenario not in ("walk-in-place", "walk"):
        raise ValueError(f"--scenario={args.scenario!r} is not allowed: walk-in-place or walk")
    if args.scenario == "walk":
        StepLimits().check(args.vx, args.vy, args.yaw_rate)
    if not (0.0 < args.resolution_ns <= 50.0):
        raise ValueError(f"--resolution-ns={args.resolution_ns} is outside (0, 50] N s")
    overrides = parse_overrides(args.overrides)
    form = push_form_from(args)
    ns_per_n = form.duration_s(PUSH_DURATION_S) * form.impulse_per_ns
    jobs = [
        CompareJob(
            method=m,
            dsp_scaler=args.dsp_scaler and method_spec(m).stepping is not None,
            t_dsp_s=args.t_dsp,
            direction_deg=args.direction,
            remaining_fraction=args.remaining,
            max_force_n=args.max_force_n,
            resolution_n=args.resolution_ns / ns_per_n,
            scenario=args.scenario,
            vx_mps=args.vx,
            vy_mps=args.vy,
            yaw_rate_radps=args.yaw_rate,
            overrides=overrides,
            wholebody_hz=args.wholebody_hz,
            form=form,
        )
        for m in methods
    ]
    workers = max(1, min(args.workers or (os.cpu_count() or 1), len(jobs)))
    rows = run_compare(jobs, workers, fork=not args.no_fork)
    print(
        f"largest endurable impulse, {form.label()} toward θ = {args.direction:g} deg for "
        f"{form.duration_s(PUSH_DURATION_S)} s at {args.remaining:.0%} of step 4's SSP left"
        + (
            f", walking at vx {args.vx:g}, vy {args.vy:g} m/s, yaw rate {args.yaw_rate:g} rad/s"
            if args.scenario == "walk"
            else ", walking in place"
        )
    )
    print(format_table(rows))
    return 0


def add_compare_parser(sub: Any) -> None:
    p = sub.add_parser("compare", help="largest endurable impulse of each method, as a table")
    p.add_argument("--methods", default=",".join(method_names()), help="comma-separated")
    p.add_argument("--direction", type=float, default=DIRECTION_DEG, help="push direction θ [deg]")
    p.add_argument(
        "--remaining", type=float, default=REMAINING_FRACTION, help="fraction of the SSP left"
    )
    p.add_argument(
        "--resolution-ns",
        type=float,
        default=default_of(SweepConfig, "resolution_ns"),
        help="bisection resolution [N s] (default: the sweep's)",
    )
    p.add_argument(
        "--max-force-n",
        type=float,
        default=CAP_N,
        help="upper end of the search [N]",
    )
    add_episode_dsp_args(p)
    p.add_argument(
        "--scenario",
        default="walk-in-place",
        help="walk-in-place (the paper's protocol, default) | walk (from --vx/--vy/--yaw-rate)",
    )
    add_walk_args(p, CompareJob)
    p.add_argument("--workers", type=int, default=0, help="processes (default: one per core)")
    p.add_argument(
        "--no-fork",
        action="store_true",
        help="simulate every trial from t = 0 instead of forking it from the shared pre-push "
        "history (same results, ~3x slower)",
    )
    add_wholebody_arg(p)
    add_push_form_args(p)
    add_set_argument(p)
    p.set_defaults(func=cmd_compare)
