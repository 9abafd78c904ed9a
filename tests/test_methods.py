"""Every compared method walks the paper's protocol and rides out a small push; the DSP scaler
changes only the double support after a step whose landing it wanted to move."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app.batch.trials import PushTrial, survives
from app.core.episode import EpisodeConfig, run_episode
from app.core.session import SessionConfig, scenario_pushes
from controller.methods import method_names, method_spec

BASELINES = ["krause", "instant-cp", "zmp-mpc", "fixed", "proposed-code"]


@pytest.mark.slow
@pytest.mark.parametrize("method", BASELINES)
def test_method_walks_14_steps_in_place(method):
    result = run_episode(EpisodeConfig(SessionConfig(scenario="walk-in-place", method=method)))
    assert result.survived, result.fall_reason
    assert len(result.steps) == 14
    errors = [np.linalg.norm(np.subtract(s["landed_xy"], s["planned_xy"])) for s in result.steps]
    # Measured: baselines land ~3 cm off plan (w_F = 1 lets the QP move the step), 0.5 cm others.
    assert max(errors) < 0.04, errors


@pytest.mark.slow
@pytest.mark.parametrize("method", ["proposed", *BASELINES])
def test_method_survives_a_small_push_from_behind(method):
    assert survives(PushTrial(SessionConfig(method=method), 90.0, 0.5, 60.0))


def test_method_names_are_validated_with_the_list():
    assert set(method_names()) >= {"proposed", "krause", "instant-cp", "zmp-mpc", "fixed"}
    with pytest.raises(ValueError, match="valid methods: proposed, proposed-code, krause"):
        method_spec("Proposed")


@pytest.fixture(scope="module")
def fig4a_on_off():
    out = {}
    for on in (False, True):
        base = SessionConfig(scenario="paper-fig4a", method="proposed", dsp_scaler=on)
        pushes = scenario_pushes("paper-fig4a", base)
        cfg = EpisodeConfig(dataclasses.replace(base, pushes=pushes), duration_s=9.0)
        out[on] = run_episode(cfg)
    return out


@pytest.mark.slow
def test_dsp_scaler_off_keeps_every_double_support_nominal(fig4a_on_off):
    off = fig4a_on_off[False]
    assert off.survived
    assert all(s["t_dsp_s"] == pytest.approx(0.3, abs=1e-12) for s in off.steps)


@pytest.mark.slow
def test_dsp_scaler_shortens_the_double_support_after_the_pushed_step(fig4a_on_off):
    on = fig4a_on_off[True]
    assert on.survived
    dsp = [s["t_dsp_s"] for s in on.steps]
    # The pushed step (index 4) gets the shortest double support of the walk.
    assert dsp[4] < 0.3 and dsp[4] == min(dsp)
    # Tuned to the paper's 0.14 s (controller/dsp_scaler.py): 0.140 s when measured.
    assert dsp[4] == pytest.approx(0.14, abs=0.02)
    assert all(0.0 < d <= 0.3 for d in dsp)
    # Steps 0 and the last are never adjusted (no stepping QP there).
    assert dsp[0] == pytest.approx(0.3, abs=1e-12)
