"""`pushlab` command line: run | bench (serve and sweep join as they land)."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from app.pushes import Push, PushError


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


def cmd_run(args: argparse.Namespace) -> int:
    from app.episode import EpisodeConfig, run_episode

    config = EpisodeConfig(scenario=args.scenario, duration_s=args.duration, push=_push_from(args))
    result = run_episode(config)
    out = result.to_dict()
    text = json.dumps(out, indent=2)
    if args.json:
        Path(args.json).write_text(text + "\n")
    print(text)
    return 0 if result.survived else 1


def cmd_bench(args: argparse.Namespace) -> int:
    from app.bench import run_bench

    print(run_bench(seconds=args.seconds))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pushlab", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run one headless episode and report it")
    run.add_argument("--scenario", default="stand", help="stand")
    run.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    run.add_argument("--json", help="write the result to this JSON file")
    _add_push_args(run)
    run.set_defaults(func=cmd_run)

    bench = sub.add_parser("bench", help="measure per-tick costs, as ratios from one run")
    bench.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per item")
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


if __name__ == "__main__":
    sys.exit(main())
