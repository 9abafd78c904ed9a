"""`pushlab sweep`: disturbance polygons (app/batch/sweep.py) from the command line."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Any

from app.batch import sweep
from app.batch.bisection import RoundInfo
from app.batch.engines import ENGINES, EngineError, make_engine
from app.batch.report import format_table, write_outputs
from app.batch.sweep import SweepConfig, SweepError, max_trials, run_sweep
from app.batch.trials import TrialCache, TrialOutcome
from app.cli.args import (
    add_push_form_args,
    add_set_argument,
    add_wholebody_arg,
    comma_list,
    default_of,
    method_name,
    on_off,
    push_form_from,
)
from app.core.overrides import OverrideError, parse_overrides
from app.core.pushes import PushError
from app.core.session import ScenarioError
from controller.methods import method_names


def add_sweep_parser(subparsers: Any) -> None:
    """Register `pushlab sweep` (the CLI adds this one call)."""
    d = {name: default_of(SweepConfig, name) for name in SweepConfig.__dataclass_fields__}
    p = subparsers.add_parser(
        "sweep",
        help="disturbance polygons: max endurable impulse per direction, by bisection",
        description=sweep.__doc__.split("\n\n")[0] if sweep.__doc__ else None,
    )
    p.add_argument(
        "--methods",
        type=comma_list(method_name),
        default=d["methods"],
        help=f"comma list from: {', '.join(method_names())}",
    )
    p.add_argument(
        "--remaining",
        type=comma_list(float),
        default=d["remaining_fractions"],
        help="fractions of step 4's SSP left at the push (timing cases)",
    )
    p.add_argument(
        "--directions", type=int, default=d["n_directions"], help="evenly spaced directions"
    )
    p.add_argument(
        "--resolution-ns",
        type=float,
        default=d["resolution_ns"],
        help="impulse resolution [N s]",
    )
    p.add_argument(
        "--dsp-scaler",
        type=comma_list(on_off),
        default=d["dsp_scalers"],
        help="on, off or on,off",
    )
    p.add_argument(
        "--t-dsp", type=comma_list(float), default=d["t_dsp_s"], help="nominal DSP time(s) [s]"
    )
    p.add_argument(
        "--max-force-n", type=float, default=d["max_force_n"], help="bisection upper bound [N]"
    )
    p.add_argument(
        "--checks",
        type=comma_list(float),
        default=d["check_fractions"],
        help="fractions of the answer re-run to detect non-monotonic survival",
    )
    p.add_argument(
        "--survive-s",
        type=float,
        default=d["survive_after_s"],
        help="seconds upright after the push that count as survived",
    )
    p.add_argument("--out", type=Path, required=True, help="output directory (holds the cache)")
    p.add_argument("--engine", choices=ENGINES, help="local (default) or dask")
    p.add_argument("--address", help="Dask scheduler, e.g. tcp://host:8786 (implies dask)")
    p.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument(
        "--no-fork",
        action="store_true",
        help="simulate every trial from t = 0 instead of forking it from the shared pre-push "
        "history (same results, ~3x slower)",
    )
    add_wholebody_arg(p)
    add_push_form_args(p)
    add_set_argument(p)
    p.set_defaults(func=cmd_sweep)


def config_from_args(args: argparse.Namespace) -> SweepConfig:
    form = push_form_from(args)
    return SweepConfig(
        methods=tuple(args.methods),
        remaining_fractions=tuple(args.remaining),
        n_directions=args.directions,
        resolution_ns=args.resolution_ns,
        dsp_scalers=tuple(args.dsp_scaler),
        t_dsp_s=tuple(args.t_dsp),
        max_force_n=args.max_force_n,
        check_fractions=tuple(args.checks),
        survive_after_s=args.survive_s,
        overrides=parse_overrides(args.overrides),
        wholebody_hz=args.wholebody_hz,
        push_form=form,
        push_duration_s=form.duration_s(default_of(SweepConfig, "push_duration_s")),
    )


def cmd_sweep(args: argparse.Namespace) -> int:
    try:
        cfg = config_from_args(args)
        engine_name = args.engine or ("dask" if args.address else "local")
        # Dask narrates every worker start and client connect at INFO: keep the table readable.
        logging.getLogger("distributed").setLevel(logging.WARNING)
        engine = make_engine(engine_name, address=args.address, workers=args.workers)
    except (SweepError, EngineError, ScenarioError, PushError, OverrideError) as exc:
        print(f"pushlab sweep: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    cache = TrialCache(args.out / "cache.jsonl")
    print(
        f"pushlab sweep: {len(cfg.variants())} controllers x {len(cfg.remaining_fractions)} "
        f"cases x {cfg.n_directions} directions: at most {max_trials(cfg)} trials "
        f"({len(cache.known)} in the cache) on {engine.name} x{engine.workers}",
        file=sys.stderr,
    )
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=0, unit="trial", file=sys.stderr, dynamic_ncols=True)

    def on_round(info: RoundInfo) -> None:
        if bar is not None:
            bar.total = bar.n + info.remaining_upper_bound
            bar.set_description(f"round {info.round_index} ({info.new_trials} trials)")
            bar.refresh()

    def on_trial(outcome: TrialOutcome) -> None:
        if bar is not None:
            bar.update(1)

    try:
        result = run_sweep(
            cfg, engine, cache, on_round=on_round, on_trial=on_trial, fork=not args.no_fork
        )
    finally:
        engine.close()
        if bar is not None:
            bar.close()
    paths = write_outputs(result, args.out)
    print(format_table(result))
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0
