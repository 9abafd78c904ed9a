"""Argument types and groups shared by the subcommands, and defaults read from the configs.

A flag's default is the field's default in the frozen config the subcommand builds
(`default_of(SessionConfig, "t_dsp_s")`), so a default exists once: in the config.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
from collections.abc import Callable
from typing import Any

from app.core.overrides import SECTIONS
from app.core.pushes import PAPER_PUSH_DURATION_S, Push, PushError
from app.core.session import WHOLEBODY_HZ, SessionConfig
from controller.methods import method_names

# A push from the CLI without a direction is the paper's from behind (toward +x).
PUSH_DIRECTION_DEG = 90.0


def default_of(config: type, name: str) -> Any:
    """The default of field `name` of the dataclass `config` (a value or a factory's)."""
    for f in dataclasses.fields(config):
        if f.name == name:
            if f.default is not dataclasses.MISSING:
                return f.default
            if f.default_factory is not dataclasses.MISSING:
                return f.default_factory()
            break
    raise KeyError(f"{config.__name__} has no field {name!r} with a default")


def default_arg(fn: Callable[..., Any], name: str) -> Any:
    """The default of parameter `name` of `fn` (for a flag that passes it on)."""
    default = inspect.signature(fn).parameters[name].default
    if default is inspect.Parameter.empty:
        raise KeyError(f"{fn.__name__} has no default for {name!r}")
    return default


def on_off(value: str) -> bool:
    if value not in ("on", "off"):
        raise argparse.ArgumentTypeError(f"{value!r} is not 'on' or 'off'")
    return value == "on"


def method_name(name: str) -> str:
    valid = method_names()
    if name not in valid:
        raise argparse.ArgumentTypeError(
            f"unknown method {name!r}; valid methods: {', '.join(valid)}"
        )
    return name


def comma_list(kind: Callable[[str], Any]) -> Callable[[str], tuple[Any, ...]]:
    """`a,b,c` parsed by `kind` each, as a tuple."""

    def parse(text: str) -> tuple[Any, ...]:
        return tuple(kind(v.strip()) for v in text.split(",") if v.strip())

    return parse


def add_set_argument(parser: argparse.ArgumentParser) -> None:
    """The repeatable `--set section.field=value` of run / compare / sweep / envelope
    (app/core/overrides.py parses and checks them)."""
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.FIELD=VALUE",
        help="override a controller setting (repeatable), e.g. cp_mpc.w_f=0.001; sections: "
        + ", ".join(SECTIONS),
    )


def add_episode_dsp_args(p: argparse.ArgumentParser) -> None:
    """One episode's --dsp-scaler and --t-dsp, defaults from SessionConfig (`run`, `compare`;
    `sweep` takes lists of both)."""
    p.add_argument(
        "--dsp-scaler",
        type=on_off,
        default=default_of(SessionConfig, "dsp_scaler"),
        metavar="on|off",
        help="DSP scaler (eq. 8)",
    )
    p.add_argument(
        "--t-dsp",
        type=float,
        default=default_of(SessionConfig, "t_dsp_s"),
        help="nominal double support [s]",
    )


def add_wholebody_arg(p: argparse.ArgumentParser) -> None:
    """--wholebody-hz, as `run`, `compare` and `sweep` take it (SessionConfig validates)."""
    hz = default_of(SessionConfig, "wholebody_hz")
    p.add_argument(
        "--wholebody-hz",
        type=float,
        default=hz,
        help=f"rate of the whole-body layer: {' | '.join(f'{h:g}' for h in WHOLEBODY_HZ)} "
        f"(default {hz:g}; joint servo at 2 kHz)",
    )


def add_walk_args(p: argparse.ArgumentParser, defaults: type) -> None:
    """--vx / --vy / --yaw-rate: the velocity command of the 'walk' scenario."""
    p.add_argument(
        "--vx", type=float, default=default_of(defaults, "vx_mps"), help="walk: forward speed [m/s]"
    )
    p.add_argument(
        "--vy", type=float, default=default_of(defaults, "vy_mps"), help="walk: lateral speed [m/s]"
    )
    p.add_argument(
        "--yaw-rate",
        type=float,
        default=default_of(defaults, "yaw_rate_radps"),
        help="walk: yaw rate [rad/s]",
    )


def add_push_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("push on the pelvis (paper convention: 90 deg pushes toward +x)")
    g.add_argument("--push-force", type=float, help="force [N]")
    g.add_argument(
        "--push-direction", type=float, default=PUSH_DIRECTION_DEG, help="direction θ [deg]"
    )
    g.add_argument("--push-start", type=float, help="start time [s]")
    g.add_argument(
        "--push-duration", type=float, default=PAPER_PUSH_DURATION_S, help="duration [s]"
    )


def push_from(args: argparse.Namespace) -> Push | None:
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
