"""A push that tells the methods apart: without stepping the robot falls, every stepping method
steps out of it.

The push is the paper's Fig. 3(a) case made harder: 340 N for 0.2 s (68 N s) toward −x
(θ = 270°) at 70 % of step 4's SSP left, walking in place. The force comes from a measurement,
`pushlab compare --direction 270 --remaining 0.7 --resolution-ns 2` (2026-12-17, main e2b636c):
`fixed` endures 56.2 N s and falls at 57.5; the stepping methods endure 80.0 (proposed),
85.0 (zmp-mpc), 86.2 (proposed-code), 90.0 (instant-cp) and 91.2 N s (krause). 68 N s sits
18 % above the first and 15 % below the lowest of the others, so neither side rests on a
bisection step. (Before the in-air stance foot was placed from the measured pelvis: 55.0,
and 76.2 / 80.0 / 80.0 / 85.0 / 85.0 N s.)
(tests/test_methods.py's 60 N push from behind is survived by `fixed` too.)
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
import pytest

from app.batch.trials import PushTrial
from app.core.episode import run_episode
from app.core.session import SessionConfig
from controller.methods import method_names, method_spec

FORCE_N, DIRECTION_DEG, REMAINING = 340.0, 270.0, 0.7
# The paper's stepping methods by name (not derived from the specs, so that a method that
# lost its stepping is still expected to step).
STEPPING = ["proposed", "proposed-code", "krause", "instant-cp", "zmp-mpc"]


def _trial(method: str) -> dict[str, Any]:
    """One pushed episode from t = 0 (no fork), in a fresh process; its JSON report."""
    trial = PushTrial(SessionConfig(method=method), DIRECTION_DEG, REMAINING, FORCE_N)
    return run_episode(trial.episode()).to_dict()


@pytest.fixture(scope="module")
def outcomes() -> dict[str, dict[str, Any]]:
    methods = method_names()
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        return dict(zip(methods, pool.map(_trial, methods), strict=True))


@pytest.mark.slow
def test_without_stepping_the_robot_falls_from_the_push(outcomes) -> None:
    fixed = outcomes["fixed"]
    assert not fixed["survived"]
    push = fixed["push"]
    assert push["impulse_ns"] == pytest.approx(68.0)
    # It falls after the push began and within the 3 s the trial allows after it.
    assert push["start_s"] < fixed["fell_at_s"] < push["start_s"] + push["duration_s"] + 3.0


@pytest.mark.slow
@pytest.mark.parametrize("method", STEPPING)
def test_every_stepping_method_survives_the_push_by_moving_a_step(outcomes, method) -> None:
    out = outcomes[method]
    assert out["survived"], (method, out["fall_reason"])
    # ... by stepping: a landing after the push is moved back (−x) from its plan by more than
    # any step lands off plan unpushed (test_methods: < 4 cm; measured here: step 4 by 22 cm).
    t_push = out["push"]["start_s"]
    shifts = [
        np.subtract(s["landed_xy"], s["planned_xy"])
        for s in out["steps"]
        if s["landed_xy"] is not None and s["start_s"] + s["t_ssp_s"] > t_push
    ]
    assert min(d[0] for d in shifts) < -0.05, (method, shifts)


def test_the_stepping_methods_are_every_method_but_fixed() -> None:
    assert sorted(STEPPING + ["fixed"]) == sorted(method_names())
    assert method_spec("fixed").stepping is None
