"""`pushlab envelope`: the walking envelope (app/batch/envelope.py) from the command line."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import Any

from app.batch.envelope import format_table, run_envelope
from app.cli.args import add_set_argument
from app.core.overrides import parse_overrides
from controller.methods import METHODS, method_names


def _methods(text: str) -> list[str]:
    names = [m.strip() for m in text.split(",") if m.strip()]
    for m in names:
        if m not in METHODS:
            raise argparse.ArgumentTypeError(
                f"method {m!r} is unknown; valid methods: {', '.join(method_names())}"
            )
    return names


def _scaler(text: str) -> list[bool]:
    choices = {"on": [True], "off": [False], "both": [False, True]}
    if text not in choices:
        raise argparse.ArgumentTypeError(f"--dsp-scaler {text!r}: valid values on, off, both")
    return choices[text]


def cmd_envelope(args: argparse.Namespace) -> int:
    rows, wall = run_envelope(
        args.methods,
        args.dsp_scaler,
        args.grid,
        args.seconds,
        args.workers,
        parse_overrides(args.overrides),
    )
    table = format_table(rows)
    print(table)
    print(f"wall time {wall:.0f} s for {len(rows)} episodes of {args.seconds:g} s")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "envelope.txt").write_text(table + "\n")
        data: list[dict[str, Any]] = [dataclasses.asdict(r) | {"ok": r.ok()} for r in rows]
        (out / "envelope.json").write_text(json.dumps(data, indent=1) + "\n")
    return 0 if all(r.ok() for r in rows) else 1


def add_envelope_parser(sub: Any) -> None:
    p = sub.add_parser(
        "envelope",
        help="walk every method across the velocity commands the lab accepts (no push)",
    )
    p.add_argument(
        "--methods",
        type=_methods,
        default=method_names(),
        help="comma-separated methods (default: all)",
    )
    p.add_argument(
        "--dsp-scaler",
        type=_scaler,
        default=[False, True],
        metavar="on|off|both",
        help="DSP scaler setting(s) (default both)",
    )
    p.add_argument("--grid", default="full", help="full (default) | coarse")
    p.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per command")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--out", help="also write envelope.txt and envelope.json here")
    add_set_argument(p)
    p.set_defaults(func=cmd_envelope)
