"""Pushes with a body, a point and a profile through the REST API and the CLI: accepted and
reported (impulse and Δv side by side), or refused naming the value and the allowed set."""

from __future__ import annotations

import subprocess
import sys

import pytest

from app.batch.sweep import SweepConfig, SweepError
from app.batch.trials import PushTrial
from app.core.pushes import IMPULSE_DURATION_S, PushForm
from app.core.robot_bodies import robot_mass_kg
from app.core.session import SessionConfig
from tests.helpers import ROOT
from tests.test_api import call, server  # noqa: F401 — the live lab behind a real uvicorn


def test_a_torso_push_and_an_impulse_through_the_api(server):  # noqa: F811
    base, _ = server
    code, out = call(
        base,
        "POST",
        "/api/push",
        {"force_n": 100.0, "direction_deg": 0.0, "body": "chest", "point_m": [0.05, 0.1, 0.2]},
    )
    assert code == 202, out
    push = out["push"]
    assert push["body"] == "torso" and push["point_m"] == [0.05, 0.1, 0.2]
    assert push["profile"] == "constant" and push["source"] == "api"
    assert push["delta_v_mps"] == pytest.approx(20.0 / robot_mass_kg())
    code, out = call(
        base, "POST", "/api/push", {"profile": "impulse", "delta_v_mps": 0.3, "direction_deg": 90}
    )
    assert code == 202, out
    push = out["push"]
    assert push["duration_s"] == IMPULSE_DURATION_S and push["body"] == "pelvis"
    assert push["impulse_ns"] == pytest.approx(0.3 * robot_mass_kg())
    assert push["delta_v_mps"] == pytest.approx(0.3)
    code, state = call(base, "GET", "/api/state")
    assert state["last_push"]["profile"] == "impulse"
    assert state["robot_mass_kg"] == pytest.approx(robot_mass_kg())
    code, config = call(base, "GET", "/api/config")
    assert "torso" in config["push"]["bodies"] and config["push"]["body_aliases"] == {
        "chest": "torso"
    }
    assert config["push"]["profiles"] == ["constant", "half-sine", "impulse"]


@pytest.mark.parametrize(
    ("body", "fragment"),
    [
        (
            {"force_n": 100, "body": "nose"},
            "body='nose' is not a body of the robot; allowed: pelvis",
        ),
        ({"force_n": 100, "point_m": [0, 0, 0.9]}, "point_m z=0.9 is outside the allowed range"),
        ({"force_n": 100, "profile": "square"}, "profile='square' is unknown; allowed: constant"),
        ({"profile": "impulse"}, "profile='impulse' needs delta_v_mps"),
        (
            {"profile": "impulse", "delta_v_mps": 3.0},
            "delta_v_mps=3.0 is outside the allowed range",
        ),
        (
            {"profile": "impulse", "delta_v_mps": 0.2, "duration_s": 0.2},
            "an impulse push lasts 0.05 s",
        ),
        ({"force_n": 100, "delta_v_mps": 0.2}, "delta_v_mps=0.2 needs profile='impulse'"),
        ({"direction_deg": 90}, "force_n is required with profile='constant'"),
    ],
)
def test_bad_push_forms_are_a_422_naming_the_value(server, body, fragment):  # noqa: F811
    base, _ = server
    code, out = call(base, "POST", "/api/push", body)
    assert code == 422, out
    assert fragment in str(out), out


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "app.cli", *args], cwd=ROOT, capture_output=True, text=True
    )


def test_the_cli_refuses_a_bad_body_point_or_profile(tmp_path):
    out = _cli("sweep", "--push-body", "nose", "--out", str(tmp_path))
    assert out.returncode == 2
    assert "body='nose' is not a body of the robot; allowed: pelvis" in out.stderr
    out = _cli("run", "--push-point", "0,0", "--push-force", "10", "--push-start", "1")
    assert out.returncode == 2 and "has 2 values; allowed: x,y,z" in out.stderr
    out = _cli("compare", "--push-profile", "square")
    assert out.returncode == 2 and "invalid choice: 'square'" in out.stderr
    out = _cli("run", "--push-profile", "impulse", "--push-force", "10", "--push-start", "1")
    assert out.returncode != 0 and "takes --push-dv [m/s], not --push-force" in out.stderr


def test_sweep_config_carries_the_form_and_keeps_the_papers_cache_keys():
    with pytest.raises(SweepError, match="push_duration_s=0.2 with an impulse profile"):
        SweepConfig(push_form=PushForm(profile="impulse"))
    cfg = SweepConfig(push_form=PushForm("chest", profile="impulse"), push_duration_s=0.05)
    assert cfg.push_form.body == "torso" and cfg.ns_per_n == pytest.approx(0.05)
    assert SweepConfig(push_form=PushForm(profile="half-sine")).ns_per_n == pytest.approx(
        0.4 / 3.141592653589793
    )
    # A trial's cache key hashes its repr: the paper's push keeps the repr it always had.
    paper = PushTrial(SessionConfig(), 90.0, 0.5, 100.0)
    assert repr(paper).endswith("force_n=100.0, duration_s=0.2)") and "form=" not in repr(paper)
    torso = PushTrial(SessionConfig(), 90.0, 0.5, 100.0, form=PushForm("torso"))
    assert "form=PushForm(body='torso'" in repr(torso)
    assert torso.session().pushes[0].body == "torso"
