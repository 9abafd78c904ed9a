"""`--set section.field=value` (app/core/overrides.py): parsing, refusals, and that it runs."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from app.batch.sweep import SweepConfig
from app.core.episode import EpisodeConfig, run_episode
from app.core.overrides import OverrideError, parse_override, parse_overrides
from app.core.session import Session, SessionConfig


def test_valid_overrides_parse_to_the_field_types() -> None:
    assert parse_override("cp_mpc.w_f=0.001") == ("cp_mpc.w_f", 0.001)
    assert parse_override(" walking.mpc_every_ticks = 20 ") == ("walking.mpc_every_ticks", 20)
    assert parse_override("dsp.outward_only=on") == ("dsp.outward_only", True)
    assert parse_override("dsp.law=coded") == ("dsp.law", "coded")
    # a nested (tuple) field
    assert parse_override("stepping.step_half_width_xy_m=0.08,0.04") == (
        "stepping.step_half_width_xy_m",
        (0.08, 0.04),
    )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("cp_mpc.w_q=1", "cp_mpc has no field 'w_q'; valid fields: w_xi_first"),
        ("mpc.w_f=1", "unknown section 'mpc'; valid sections: walking, dsp, cp_mpc"),
        ("cp_mpc.w_f", "need section.field=value"),
        ("cp_mpc=1", "need section.field"),
        ("cp_mpc.w_f=abc", "not a valid value; need float"),
        ("cp_mpc.w_f=nan", "not a valid value; need float"),
        ("dsp.k_s=1,2,3", "need 2 finite numbers separated by commas"),
        ("dsp.outward_only=maybe", "need true or false"),
        ("walking.method=krause", "walking.method is set by --method"),
        ("cp_mpc.n_samples=50", "set by walking.mpc_horizon"),
        ("dsp.enabled=true", "set by --dsp-scaler"),
    ],
)
def test_bad_overrides_are_refused_with_what_is_allowed(text: str, message: str) -> None:
    with pytest.raises(OverrideError, match=message.replace("(", r"\(").replace(")", r"\)")):
        parse_override(text)


def test_out_of_range_value_is_refused_by_the_config_with_the_field_and_value() -> None:
    with pytest.raises(OverrideError, match=r"cp_mpc.w_f=-1.0.*w_f=-1.0 must be finite and > 0"):
        SessionConfig(overrides=parse_overrides(["cp_mpc.w_f=-1"]))
    with pytest.raises(OverrideError, match="law='fast' is unknown; valid laws: paper, coded"):
        SessionConfig(overrides=parse_overrides(["dsp.law=fast"]))
    with pytest.raises(ValueError, match="wholebody_every_ticks"):
        # the MPC cadence must stay a multiple of the whole-body period (4 ticks at 500 Hz)
        SessionConfig(overrides=parse_overrides(["walking.mpc_every_ticks=42"]))


def test_overrides_reach_the_controller_pieces() -> None:
    cfg = SessionConfig(
        method="proposed",
        overrides=parse_overrides(
            ["cp_mpc.w_f=0.001", "stepping.w_step=300", "walking.zmp_half_x_m=0.05"]
        ),
    )
    s = Session(cfg)
    for _ in range(4):
        s.tick()
    w = s.walker
    assert w is not None and w.mpc is not None and w.stepping is not None
    assert w.mpc.config.w_f == 0.001  # type: ignore[attr-defined]
    assert w.stepping.config.w_step == 300.0
    # the preset's other weights are kept: 300 : 1 : 1000
    assert (w.stepping.config.w_tau, w.stepping.config.w_offset) == (1.0, 1000.0)
    tel = s.telemetry
    assert tel is not None
    assert tel.zmp_ub_xy[0] - tel.zmp_lb_xy[0] == pytest.approx(0.10)  # ±0.05 m now


@pytest.mark.slow
def test_an_override_changes_what_runs_and_is_reported() -> None:
    """The same short push with a halved sagittal ZMP box: a different walk, said in the
    report."""
    base = SessionConfig(scenario="paper-fig3a")
    from app.core.session import scenario_pushes

    pushes = scenario_pushes("paper-fig3a", base)
    import dataclasses

    a = run_episode(EpisodeConfig(dataclasses.replace(base, pushes=pushes), duration_s=6.5))
    narrow = dataclasses.replace(
        base, pushes=pushes, overrides=parse_overrides(["walking.zmp_half_x_m=0.03"])
    )
    b = run_episode(EpisodeConfig(narrow, duration_s=6.5))
    assert a.overrides == {} and b.overrides == {"walking.zmp_half_x_m": 0.03}
    assert a.max_cp_error_m != b.max_cp_error_m
    assert a.steps[4]["landed_xy"] != b.steps[4]["landed_xy"]


def test_sweep_config_carries_and_validates_overrides() -> None:
    ov = parse_overrides(["cp_mpc.w_f=0.001"])
    cfg = SweepConfig(methods=("proposed", "fixed"), overrides=ov)
    assert all(v.base().overrides == ov for v in cfg.variants())
    with pytest.raises(OverrideError):
        SweepConfig(overrides=parse_overrides(["cp_mpc.w_f=0"]))


def test_cli_run_with_set_writes_the_values_into_the_report(tmp_path) -> None:  # noqa: ANN001
    out = tmp_path / "r.json"
    cmd = [sys.executable, "-m", "app.cli", "run", "--scenario", "stand", "--duration", "0.5"]
    cmd += ["--set", "dsp.law=coded", "--json", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert json.loads(out.read_text())["overrides"] == {"dsp.law": "coded"}
    bad = subprocess.run(
        [*cmd[:-2], "--set", "cp_mpc.nope=1"], capture_output=True, text=True, timeout=120
    )
    assert bad.returncode == 2 and "valid fields" in bad.stderr
