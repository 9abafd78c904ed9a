"""`pushlab serve`: the live lab (app/lab/serve.py) from the command line."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from app.cli.args import add_wholebody_arg, default_of
from app.core.session import ScenarioError, SessionConfig
from app.lab import serve as lab_serve
from app.lab.serve import ServeConfig


def add_serve_parser(subparsers: Any) -> None:
    """Register `serve` on the CLI's subparsers (`argparse._SubParsersAction`)."""
    p = subparsers.add_parser(
        "serve",
        help="live lab: TOCABI in the browser (viser), REST API (FastAPI), rerun recordings",
        description=lab_serve.__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    d = {name: default_of(ServeConfig, name) for name in ServeConfig.__dataclass_fields__}
    p.add_argument("--host", default=d["host"], help=f"bind address (default {d['host']})")
    p.add_argument(
        "--port", type=int, default=d["port"], help=f"FastAPI port (default {d['port']})"
    )
    p.add_argument(
        "--viser-port",
        type=int,
        default=d["viser_port"],
        help=f"viser port (default {d['viser_port']})",
    )
    p.add_argument(
        "--recordings",
        default=d["recordings_dir"],
        metavar="DIR",
        help=f"folder for the episodes' .rrd files (default ./{d['recordings_dir']})",
    )
    p.add_argument(
        "--keep-recordings",
        type=int,
        default=d["max_recordings"],
        metavar="N",
        help="retention: keep the newest N lab recordings, older ones are deleted "
        f"(default {d['max_recordings']})",
    )
    p.add_argument(
        "--recordings-max-mb",
        type=float,
        default=d["max_recordings_mb"],
        metavar="MB",
        help=f"retention: and at most this many MB of them (default {d['max_recordings_mb']:g})",
    )
    p.add_argument("--method", default=d["method"], help="controller method at start")
    p.add_argument(
        "--whatif-nice",
        type=int,
        default=d["whatif_nice"],
        metavar="N",
        help="nice level of the what-if worker (its ghost runs +5): higher keeps more of the "
        f"CPU for the live loop, lower lets ghosts keep up on a busy machine "
        f"(default {d['whatif_nice']})",
    )
    add_wholebody_arg(p)
    p.set_defaults(func=cmd_serve)


def cmd_serve(args: argparse.Namespace) -> int:
    try:  # refused before anything starts: the rate names the allowed ones
        SessionConfig(wholebody_hz=args.wholebody_hz)
    except ScenarioError as exc:
        print(f"pushlab serve: {exc}", file=sys.stderr)
        return 2
    config = ServeConfig(
        host=args.host,
        port=args.port,
        viser_port=args.viser_port,
        recordings_dir=args.recordings,
        method=args.method,
        max_recordings=args.keep_recordings,
        max_recordings_mb=args.recordings_max_mb,
        whatif_nice=args.whatif_nice,
        wholebody_hz=args.wholebody_hz,
    )
    return lab_serve.serve(config, announce=lambda text: print(text, flush=True))
