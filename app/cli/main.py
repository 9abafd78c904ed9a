"""`pushlab` command line: serve | run | compare | sweep | envelope | bench (app/cli/, one
module per subcommand)."""

from __future__ import annotations

import argparse
import logging
import sys

from app.cli.bench import add_bench_parser
from app.cli.compare import add_compare_parser
from app.cli.envelope import add_envelope_parser
from app.cli.run import add_run_parser
from app.cli.serve import add_serve_parser
from app.cli.sweep import add_sweep_parser
from app.core.pushes import PushError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pushlab", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (
        add_serve_parser,
        add_sweep_parser,
        add_compare_parser,
        add_envelope_parser,
        add_run_parser,
        add_bench_parser,
    ):
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (PushError, ValueError) as exc:
        print(f"pushlab: error: {exc}", file=sys.stderr)
        return 2
