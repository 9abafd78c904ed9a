"""`pushlab` command line: serve | run | compare | sweep | bench."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from app.core.overrides import add_set_argument, parse_overrides
from app.core.pushes import Push, PushError


def _add_push_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("push on the pelvis (paper convention: 90 deg pushes toward +x)")
    g.add_argument("--push-force", type=float, help="force [N]")
    g.add_argument("--push-direction", type=float, default=90.0, help="direction θ [deg]")
    g.add_argument("--push-start", type=float, help="start time [s]")
    g.add_argument("--push-duration", type=float, default=0.2, help="duration [s]")


def _push_from(args: argparse.Namespace) -> Push | None:
    if args.push_force is None:
        return None
    if args.push_start is None:
        raise PushError("--push-start is required with --push-force")
    return Push(
        force_n=args.push_force,
        direction_deg=args.push_direction,
        start_s=args.push_start,
        duration_s=args.push_duration,
    )


def _on_off(value: str) -> bool:
    if value not in ("on", "off"):
        raise argparse.ArgumentTypeError(f"{value!r} is not 'on' or 'off'")
    return value == "on"


def cmd_run(args: argparse.Namespace) -> int:
    import dataclasses

    from app.core.episode import EpisodeConfig, run_episode
    from app.core.session import SessionConfig, scenario_pushes

    session = SessionConfig(
        scenario=args.scenario,
        method=args.method,
        dsp_scaler=args.dsp_scaler,
        t_dsp_s=args.t_dsp,
        vx_mps=args.vx,
        vy_mps=args.vy,
        yaw_rate_radps=args.yaw_rate,
        wholebody_hz=args.wholebody_hz,
        overrides=parse_overrides(args.overrides),
    )
    push = _push_from(args)
    pushes = (push,) if push is not None else scenario_pushes(args.scenario, session)
    session = dataclasses.replace(session, pushes=pushes)
    config = EpisodeConfig(session=session, duration_s=args.duration, rrd_path=args.rrd)
    result = run_episode(config)
    out = result.to_dict()
    text = json.dumps(out, indent=2)
    if args.json:
        Path(args.json).write_text(text + "\n")
    print(text)
    return 0 if result.survived else 1


def cmd_bench(args: argparse.Namespace) -> int:
    if args.soak:
        from app.bench.soak import run_soak_bench, soak_config_from

        print(run_soak_bench(soak_config_from(args)))
        return 0
    if args.lab:
        from app.bench.live_lab import run_lab_bench

        print(run_lab_bench(seconds=args.lab_seconds))
        return 0
    if args.sweep:
        from app.bench.sweep_throughput import run_sweep_bench

        print(run_sweep_bench())
        return 0
    from app.bench.ticks import run_bench

    print(run_bench(seconds=args.seconds))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pushlab", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    from app.lab.serve import add_serve_parser

    add_serve_parser(sub)

    from app.batch.sweep import add_sweep_parser

    add_sweep_parser(sub)

    from app.batch.compare import add_compare_parser

    add_compare_parser(sub)

    from app.batch.envelope import add_envelope_parser

    add_envelope_parser(sub)

    run = sub.add_parser("run", help="run one headless episode and report it")
    run.add_argument(
        "--scenario",
        default="walk-in-place",
        help="stand | walk-in-place | paper-fig3a | paper-fig4a | walk (default walk-in-place)",
    )
    run.add_argument("--method", default="proposed", help="controller method (see README)")
    run.add_argument(
        "--dsp-scaler", type=_on_off, default=False, metavar="on|off", help="DSP scaler (eq. 8)"
    )
    run.add_argument("--t-dsp", type=float, default=0.3, help="nominal double support [s]")
    run.add_argument(
        "--wholebody-hz",
        type=float,
        default=500.0,
        help="rate of the whole-body layer: 2000 | 1000 | 500 (default; joint servo at 2 kHz)",
    )
    run.add_argument("--vx", type=float, default=0.0, help="walk: forward speed [m/s]")
    run.add_argument("--vy", type=float, default=0.0, help="walk: lateral speed [m/s]")
    run.add_argument("--yaw-rate", type=float, default=0.0, help="walk: yaw rate [rad/s]")
    run.add_argument(
        "--duration",
        type=float,
        default=None,
        help="simulated time [s] (default: the walk + 2 s; 10 s standing; 20 s for 'walk')",
    )
    run.add_argument("--json", help="write the result to this JSON file")
    run.add_argument("--rrd", help="write a rerun recording (.rrd) of the episode")
    _add_push_args(run)
    add_set_argument(run)
    run.set_defaults(func=cmd_run)

    bench = sub.add_parser("bench", help="measure per-tick costs, as ratios from one run")
    bench.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per item")
    bench.add_argument(
        "--lab",
        action="store_true",
        help="instead: the live lab end to end (pushlab serve + one headless Chromium): "
        "real-time factor, lag of sim behind wall time, push latency (GUI and API)",
    )
    bench.add_argument(
        "--lab-seconds", type=float, default=60.0, help="--lab: wall seconds measured (default 60)"
    )
    bench.add_argument(
        "--sweep",
        action="store_true",
        help="instead: batch trials per second from t = 0 vs forked from the pre-push "
        "history, on 1 and 2 workers (speedup and parallel efficiency)",
    )
    from app.bench.soak import add_soak_args

    add_soak_args(bench)
    bench.set_defaults(func=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (PushError, ValueError) as exc:
        print(f"pushlab: error: {exc}", file=sys.stderr)
        return 2
