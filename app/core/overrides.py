"""`--set section.field=value`: change any number of the controller's frozen configs.

The researcher's "what if": `--set cp_mpc.w_f=0.001 --set walking.max_step_x_m=0.3`. Each
override names a section (one frozen config) and one of its fields; the value is parsed to
the field's type and the config is rebuilt, so its own validation (ranges, with the value
named) applies. Fields that other settings own are refused with the setting to use instead
(the method, the DSP scaler switch, the rates, the MPC's horizon and ω). The overrides travel
in `SessionConfig.overrides` as (key, value) pairs, so every report, results file and
recording that carries the session config says what produced it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from typing import Any

from controller.cp_mpc import CpMpcConfig
from controller.dsp_scaler import DspScalerConfig
from controller.instant_cp import InstantCpConfig
from controller.methods import method_spec
from controller.stepping import SteppingConfig
from controller.walking import WalkingConfig
from controller.zmp_mpc import ZmpMpcConfig

Override = tuple[str, Any]  # ("section.field", typed value)

_MPC_SHAPE = ("n_samples", "ts_s", "omega_per_s")
# Fields a section does not let you set, and what sets them instead.
_MANAGED: dict[str, dict[str, str]] = {
    "walking": {
        "method": "--method",
        "dsp_scaler": "--dsp-scaler",
        "dsp": "the dsp.* section",
        "cp_mpc": "the cp_mpc.* section",
        "zmp_mpc": "the zmp_mpc.* section",
        "instant_cp": "the instant_cp.* section",
        "stepping": "the stepping.* section",
        "wholebody_every_ticks": "--wholebody-hz",
    },
    "dsp": {"enabled": "--dsp-scaler"},
    "cp_mpc": {
        **dict.fromkeys(_MPC_SHAPE, "walking.mpc_horizon / walking.mpc_ts_s (ω: the model)"),
        "use_footstep_variables": "--method (proposed has ΔF, krause not)",
    },
    "zmp_mpc": dict.fromkeys(_MPC_SHAPE, "walking.mpc_horizon / walking.mpc_ts_s (ω: the model)"),
    "instant_cp": dict.fromkeys(
        _MPC_SHAPE, "walking.mpc_horizon / walking.mpc_ts_s (ω: the model)"
    ),
}
SECTIONS: dict[str, type] = {
    "walking": WalkingConfig,
    "dsp": DspScalerConfig,
    "cp_mpc": CpMpcConfig,
    "zmp_mpc": ZmpMpcConfig,
    "instant_cp": InstantCpConfig,
    "stepping": SteppingConfig,
}


class OverrideError(ValueError):
    """A bad `--set`: the message names the key or value and what is allowed."""


def settable_fields(section: str) -> list[str]:
    managed = _MANAGED.get(section, {})
    return [f.name for f in dataclasses.fields(SECTIONS[section]) if f.name not in managed]


def _split_key(key: str) -> tuple[str, str]:
    section, dot, name = key.partition(".")
    if section not in SECTIONS:
        raise OverrideError(
            f"override {key!r}: unknown section {section!r}; valid sections: {', '.join(SECTIONS)}"
        )
    if not dot or not name:
        raise OverrideError(f"override {key!r}: need section.field, e.g. cp_mpc.w_f")
    managed = _MANAGED.get(section, {})
    if name in managed:
        raise OverrideError(f"override {key!r}: {section}.{name} is set by {managed[name]}")
    valid = settable_fields(section)
    if name not in valid:
        raise OverrideError(
            f"override {key!r}: {section} has no field {name!r}; valid fields: {', '.join(valid)}"
        )
    return section, name


def _parse_value(key: str, text: str, current: Any) -> Any:
    """`text` as the type of the field's current value."""
    t = text.strip()
    try:
        if isinstance(current, bool):
            low = t.lower()
            if low in ("true", "on", "1", "yes"):
                return True
            if low in ("false", "off", "0", "no"):
                return False
            raise ValueError
        if isinstance(current, int):
            return int(t)
        if isinstance(current, float):
            v = float(t)
            if not math.isfinite(v):
                raise ValueError
            return v
        if isinstance(current, tuple):
            parts = [float(p) for p in t.split(",")]
            if len(parts) != len(current) or not all(map(math.isfinite, parts)):
                raise ValueError
            return tuple(parts)
        if isinstance(current, str):
            return t
    except ValueError:
        pass
    kind = type(current).__name__
    if isinstance(current, tuple):
        kind = f"{len(current)} finite numbers separated by commas"
    elif isinstance(current, bool):
        kind = "true or false"
    raise OverrideError(f"override {key}={text!r}: not a valid value; need {kind}") from None


def parse_override(text: str) -> Override:
    """'section.field=value' -> (key, typed value); the value is not range-checked here
    (the config does that when it is built, `walking_config`)."""
    key, eq, value = text.partition("=")
    key = key.strip()
    if not eq:
        raise OverrideError(f"override {text!r}: need section.field=value")
    section, name = _split_key(key)
    current = getattr(SECTIONS[section](), name)
    return key, _parse_value(key, value, current)


def parse_overrides(texts: Iterable[str]) -> tuple[Override, ...]:
    return tuple(parse_override(t) for t in texts)


def _replace(section: str, config: Any, fields: dict[str, Any]) -> Any:
    try:
        return dataclasses.replace(config, **fields)
    except (ValueError, TypeError) as exc:
        names = ", ".join(f"{section}.{k}={v!r}" for k, v in fields.items())
        raise OverrideError(f"override {names}: {exc}") from None


def walking_config(
    method: str,
    dsp_scaler: bool,
    dsp: DspScalerConfig,
    wholebody_every_ticks: int,
    overrides: Iterable[Override] = (),
) -> WalkingConfig:
    """The walking controller's config for a session, with its overrides applied."""
    by_section: dict[str, dict[str, Any]] = {}
    for key, value in overrides:
        section, name = _split_key(key)
        by_section.setdefault(section, {})[name] = value
    spec = method_spec(method)
    stepping = None
    # stepping.* applies to the methods that have a stepping QP ('fixed' has none), so one
    # --set can run over a sweep of several methods
    if "stepping" in by_section and spec.stepping is not None:
        stepping = _replace("stepping", spec.stepping, by_section["stepping"])
    nested: dict[str, Any] = {
        "dsp": _replace("dsp", dsp, by_section.get("dsp", {})),
        "cp_mpc": _replace("cp_mpc", CpMpcConfig(), by_section.get("cp_mpc", {})),
        "zmp_mpc": _replace("zmp_mpc", ZmpMpcConfig(), by_section.get("zmp_mpc", {})),
        "instant_cp": _replace("instant_cp", InstantCpConfig(), by_section.get("instant_cp", {})),
    }
    base = WalkingConfig(
        method=method,
        dsp_scaler=dsp_scaler,
        wholebody_every_ticks=wholebody_every_ticks,
        stepping=stepping,
        **nested,
    )
    return _replace("walking", base, by_section.get("walking", {}))
