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
from app.core.pushes import (
    DEFAULT_PUSH_BODY,
    IMPULSE_DURATION_S,
    PAPER_PUSH_DURATION_S,
    PUSH_PROFILES,
    Push,
    PushError,
    PushForm,
)
from app.core.robot_bodies import BODY_ALIASES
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


def point_xyz(text: str) -> tuple[float, float, float]:
    """`x,y,z` [m]: a push point, offset from the body's CoM in the body's frame axes."""
    parts = [v.strip() for v in text.split(",")]
    try:
        xyz = tuple(float(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not x,y,z in metres") from None
    if len(xyz) != 3:
        raise argparse.ArgumentTypeError(f"{text!r} has {len(xyz)} values; allowed: x,y,z [m]")
    return (xyz[0], xyz[1], xyz[2])


def add_push_form_args(g: argparse._ArgumentGroup | argparse.ArgumentParser) -> None:
    """--push-body / --push-point / --push-profile (run, compare, sweep); checked by PushForm."""
    aliases = ", ".join(f"{a} = {b}" for a, b in BODY_ALIASES.items())
    g.add_argument(
        "--push-body",
        default=DEFAULT_PUSH_BODY,
        help=f"body the push lands on: any body of the model ({aliases}; default "
        f"{DEFAULT_PUSH_BODY}, the paper's)",
    )
    g.add_argument(
        "--push-point",
        type=point_xyz,
        default=(0.0, 0.0, 0.0),
        metavar="X,Y,Z",
        help="point of the push: offset from the body's CoM in the body's frame [m] "
        "(default 0,0,0: the CoM)",
    )
    g.add_argument(
        "--push-profile",
        choices=PUSH_PROFILES,
        default="constant",
        help="constant (the paper's), half-sine (force = the peak) or impulse (a Δv as "
        f"mass x Δv / {IMPULSE_DURATION_S:g} s for {IMPULSE_DURATION_S:g} s)",
    )


def push_form_from(args: argparse.Namespace) -> PushForm:
    return PushForm(args.push_body, args.push_point, args.push_profile)


def add_push_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("push (paper convention: 90 deg pushes toward +x)")
    g.add_argument("--push-force", type=float, help="force [N] (a half-sine's peak)")
    g.add_argument(
        "--push-dv",
        type=float,
        help="with --push-profile impulse: the velocity change Δv = impulse / mass [m/s]",
    )
    g.add_argument(
        "--push-direction", type=float, default=PUSH_DIRECTION_DEG, help="direction θ [deg]"
    )
    g.add_argument("--push-start", type=float, help="start time [s]")
    g.add_argument(
        "--push-duration", type=float, default=PAPER_PUSH_DURATION_S, help="duration [s]"
    )
    add_push_form_args(g)


def push_from(args: argparse.Namespace) -> Push | None:
    form = push_form_from(args)
    if form.profile == "impulse":
        if args.push_force is not None or args.push_dv is None:
            raise PushError("--push-profile impulse takes --push-dv [m/s], not --push-force")
    elif args.push_dv is not None:
        raise PushError(f"--push-dv needs --push-profile impulse, not {form.profile!r}")
    if args.push_force is None and args.push_dv is None:
        return None  # the scenario's pushes (`reform_pushes` gives them this form)
    if args.push_start is None:
        raise PushError("--push-start is required with --push-force / --push-dv")
    if args.push_dv is not None:
        return Push.from_delta_v(
            args.push_dv, args.push_direction, args.push_start, form.body, form.point_m
        )
    return form.push(args.push_force, args.push_direction, args.push_start, args.push_duration)


def reform_pushes(pushes: tuple[Push, ...], form: PushForm) -> tuple[Push, ...]:
    """A scenario's pushes (the paper's) moved to `form`'s body, point and profile: `pushlab
    run --scenario paper-fig3a --push-body torso` is Fig. 3(a)'s push at the torso."""
    if form.is_paper:
        return pushes
    if not pushes:
        raise PushError("--push-body/--push-point/--push-profile need a push: --push-force")
    if form.profile == "impulse":
        raise PushError("--push-profile impulse needs --push-dv [m/s] and --push-start")
    return tuple(form.push(p.force_n, p.direction_deg, p.start_s, p.duration_s) for p in pushes)
