"""`pushlab run`: one headless episode, reported as JSON (and optionally recorded)."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import Any

from app.cli.args import (
    add_episode_dsp_args,
    add_push_args,
    add_set_argument,
    add_walk_args,
    add_wholebody_arg,
    default_of,
    push_form_from,
    push_from,
    reform_pushes,
)
from app.core.episode import EpisodeConfig, run_episode
from app.core.overrides import parse_overrides
from app.core.session import SCENARIOS, SessionConfig, scenario_pushes


def cmd_run(args: argparse.Namespace) -> int:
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
    push = push_from(args)
    pushes = (
        (push,)
        if push is not None
        else reform_pushes(scenario_pushes(args.scenario, session), push_form_from(args))
    )
    session = dataclasses.replace(session, pushes=pushes)
    config = EpisodeConfig(session=session, duration_s=args.duration, rrd_path=args.rrd)
    result = run_episode(config)
    out = result.to_dict()
    text = json.dumps(out, indent=2)
    if args.json:
        Path(args.json).write_text(text + "\n")
    print(text)
    return 0 if result.survived else 1


def add_run_parser(sub: Any) -> None:
    run = sub.add_parser("run", help="run one headless episode and report it")
    scenario = default_of(SessionConfig, "scenario")
    run.add_argument(
        "--scenario",
        default=scenario,
        help=f"{' | '.join(SCENARIOS)} (default {scenario})",
    )
    run.add_argument(
        "--method",
        default=default_of(SessionConfig, "method"),
        help="controller method (see README)",
    )
    add_episode_dsp_args(run)
    add_wholebody_arg(run)
    add_walk_args(run, SessionConfig)
    run.add_argument(
        "--duration",
        type=float,
        default=default_of(EpisodeConfig, "duration_s"),
        help="simulated time [s] (default: the walk + 2 s; 10 s standing; 20 s for 'walk')",
    )
    run.add_argument("--json", help="write the result to this JSON file")
    run.add_argument("--rrd", help="write a rerun recording (.rrd) of the episode")
    add_push_args(run)
    add_set_argument(run)
    run.set_defaults(func=cmd_run)
