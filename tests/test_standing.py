"""Standing balance in the real MuJoCo model: stands, rides out a small push, falls on a big one."""

from __future__ import annotations

import numpy as np
import pytest

from app.core.episode import EpisodeConfig, ScenarioError, run_episode
from app.core.pushes import Push
from app.core.session import SessionConfig
from app.core.sim import Sim
from controller.robot import Robot
from controller.standing import StandingController


def test_stands_ten_seconds():
    result = run_episode(EpisodeConfig(SessionConfig(scenario="stand"), duration_s=10.0))
    assert result.survived and result.fell_at_s is None
    assert result.duration_s == pytest.approx(10.0)


def test_small_push_from_behind_moves_pelvis_forward_and_back():
    push = Push(force_n=60, direction_deg=90, start_s=3.0, duration_s=0.2)
    result = run_episode(
        EpisodeConfig(SessionConfig(scenario="stand", pushes=(push,)), duration_s=6.0)
    )
    assert result.survived
    # Measured: ~7 mm forward at the peak, back to within ~0.1 mm.
    assert result.push_peak_displacement_m is not None
    assert 0.003 < result.push_peak_displacement_m < 0.03
    assert result.push_final_displacement_m is not None
    assert abs(result.push_final_displacement_m) < 0.2 * result.push_peak_displacement_m


def test_large_push_is_detected_as_a_fall():
    push = Push(force_n=600, direction_deg=90, start_s=1.0, duration_s=0.3)
    result = run_episode(
        EpisodeConfig(SessionConfig(scenario="stand", pushes=(push,)), duration_s=4.0)
    )
    assert not result.survived
    assert result.fell_at_s is not None and 1.0 < result.fell_at_s < 4.0
    assert result.fall_reason


@pytest.mark.parametrize(("direction", "axis", "sign"), [(90, 0, 1), (270, 0, -1), (0, 1, -1)])
def test_push_direction_moves_the_pelvis_that_way(direction, axis, sign):
    sim = Sim()
    ctrl = StandingController(Robot(), sim.data.qpos[7:].copy())
    start = sim.pelvis_position()
    sim.add_push(Push(force_n=80, direction_deg=direction, start_s=0.1, duration_s=0.2))
    for _ in range(int(0.35 / sim.dt_s)):
        sim.step(ctrl.tick(sim.measure()).torque)
    moved = sim.pelvis_position() - start
    assert sign * moved[axis] > 0.002
    assert abs(moved[1 - axis]) < 0.5 * abs(moved[axis])


def test_feet_carry_the_weight_while_standing():
    sim = Sim()
    ctrl = StandingController(Robot(), sim.data.qpos[7:].copy())
    for _ in range(400):
        sim.step(ctrl.tick(sim.measure()).torque)
    meas = sim.measure()
    assert meas.contact_left and meas.contact_right
    # Each ankle sensor carries half the weight above it: (95.62 - 2 x 2.326 kg) g / 2.
    expected = (float(sim.model.body_mass.sum()) - 2 * 2.326) * 9.81 / 2
    assert meas.wrench_left[2] == pytest.approx(expected, rel=0.02)
    assert meas.wrench_right[2] == pytest.approx(expected, rel=0.02)
    assert np.isfinite(meas.qpos).all()


def test_unknown_scenario_is_refused_with_the_list():
    with pytest.raises(ScenarioError, match="valid scenarios: stand, walk-in-place"):
        SessionConfig(scenario="dance")


def test_unknown_method_is_refused_with_the_list():
    with pytest.raises(ValueError, match="valid methods: proposed"):
        SessionConfig(method="magic")
