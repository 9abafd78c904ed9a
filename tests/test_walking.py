"""The walking controller on the real MuJoCo model: in-place walk, the paper's Fig. 3(a) push,
a lateral push, and that stepping (not just ZMP control) is what saves the robot.

Episodes are run once per module; the assertions pin numbers measured on real runs.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app.batch.trials import PushTrial, survives
from app.core.episode import EpisodeConfig, EpisodeResult, run_episode
from app.core.pushes import Push
from app.core.session import SessionConfig, paper_push_start_s, scenario_pushes


@pytest.fixture(scope="module")
def in_place() -> EpisodeResult:
    return run_episode(EpisodeConfig(SessionConfig(scenario="walk-in-place", method="proposed")))


@pytest.fixture(scope="module")
def fig3a() -> EpisodeResult:
    base = SessionConfig(scenario="paper-fig3a", method="proposed")
    pushes = scenario_pushes("paper-fig3a", base)
    return run_episode(
        EpisodeConfig(dataclasses.replace(base, pushes=pushes), duration_s=pushes[0].end_s + 3.0)
    )


@pytest.mark.slow
def test_in_place_walk_takes_all_14_steps_on_plan(in_place):
    assert in_place.survived
    assert len(in_place.steps) == 14
    errors = [np.linalg.norm(np.subtract(s["landed_xy"], s["planned_xy"])) for s in in_place.steps]
    # Measured: at most ~5 mm (2 cm is the requirement).
    assert max(errors) < 0.02, errors
    # Without a push the stepping QP keeps the nominal timing.
    assert all(abs(s["t_ssp_s"] - 0.6) < 0.01 for s in in_place.steps)
    assert in_place.max_cp_error_m is not None and in_place.max_cp_error_m < 0.05
    # The bounds are consistent by construction: no MPC failure on an undisturbed walk.
    assert in_place.mpc_failures == 0 and in_place.stepping_failures == 0


@pytest.mark.slow
def test_paper_fig3a_push_is_survived_by_stepping_back(fig3a):
    assert fig3a.survived
    assert fig3a.push is not None
    assert fig3a.push["impulse_ns"] == pytest.approx(45.0)
    assert fig3a.push["start_s"] == pytest.approx(5.93)
    pushed = fig3a.steps[4]
    assert pushed["support"] == "L"
    back_m = pushed["landed_xy"][0] - pushed["planned_xy"][0]
    # Measured: the right foot lands ~15 cm behind its plan (the paper shows a few cm).
    assert back_m < -0.05
    # The stepping QP retimed the pushed step (measured 0.591 s).
    assert abs(pushed["t_ssp_s"] - 0.6) > 0.002


@pytest.mark.slow
def test_fig3a_logs_which_limits_bind_after_the_push(fig3a):
    """The per-trial limit log (controller/walking/limits.py) on the paper's push: the ankle
    strategy is used up (P₀ on its x box) and the landing sits on the stepping QP's ±5 cm box,
    while ΔF₁ never reaches its bounds. Measured on main 2026-12-17: zmp_x 0.280 s, step_x
    0.174 s, step_y 0.106 s, nothing else."""
    bound = fig3a.limits_bound_s
    assert set(bound) == {"zmp_x", "step_x", "step_y"}, bound
    assert bound["zmp_x"] == pytest.approx(0.280, abs=0.02)
    assert bound["step_x"] == pytest.approx(0.174, abs=0.02)
    assert bound["step_y"] == pytest.approx(0.106, abs=0.02)
    # Over the pushed step alone (the push to step 4's landing, 0.26 s): the ankle on its box
    # for nearly all of it and the landing on its x box; the y box binds only in step 5.
    # Measured 2026-12-17: zmp_x 0.264 s, step_x 0.174 s.
    step = fig3a.limits_bound_pushed_step_s
    assert set(step) == {"zmp_x", "step_x"}, step
    assert step["zmp_x"] == pytest.approx(0.264, abs=0.02)
    assert step["step_x"] == pytest.approx(bound["step_x"], abs=1e-9)
    pushed = next(s for s in fig3a.steps if s["start_s"] + s["t_ssp_s"] > fig3a.push["start_s"])
    window_s = pushed["start_s"] + pushed["t_ssp_s"] - fig3a.push["start_s"]
    # within one whole-body tick (2 ms at 500 Hz) of the step's own landing time
    assert max(step.values()) <= window_s + 0.002 + 1e-9


@pytest.mark.slow
def test_lateral_push_at_half_ssp_is_survived():
    base = SessionConfig(method="proposed")
    trial = PushTrial(base, direction_deg=0.0, remaining_fraction=0.5, force_n=100.0)
    assert survives(trial)


@pytest.mark.slow
def test_stepping_matters_the_fixed_controller_falls_where_the_proposed_one_recovers():
    """Bisection (2 N s, 70 % left, toward −x; `pushlab compare --direction 270 --remaining
    0.7 --resolution-ns 2`, main e2b636c) measured: without stepping the robot survives 281 N
    (56.2 N s) and falls at 287.5 N; the proposed controller survives 400 N (80.0 N s). 300 N
    lies between. (Before the in-air stance foot fix: 270 N survived, 280 N fell; 2 kHz alike.)"""
    fixed = PushTrial(SessionConfig(method="fixed"), 270.0, 0.7, 300.0)
    proposed = PushTrial(SessionConfig(method="proposed"), 270.0, 0.7, 300.0)
    assert not survives(fixed)
    assert survives(proposed)


@pytest.mark.slow
def test_walks_forward_on_a_velocity_command():
    cfg = SessionConfig(scenario="walk", method="proposed", vx_mps=0.2)
    result = run_episode(EpisodeConfig(cfg, duration_s=10.0))
    assert result.survived
    landed = [s["landed_xy"] for s in result.steps if s["landed_xy"] is not None]
    assert len(landed) >= 7
    # About 0.2 m/s x 0.9 s per step forward once walking.
    advance = landed[-1][0] - landed[1][0]
    assert 0.1 * (len(landed) - 2) < advance < 0.3 * (len(landed) - 2)


def test_push_timing_follows_the_paper():
    base = SessionConfig()
    assert paper_push_start_s(base, 0.7) == pytest.approx(5.93)
    assert paper_push_start_s(base, 0.3) == pytest.approx(6.17)
    with pytest.raises(ValueError, match=r"remaining_fraction=1.5 is outside the allowed range"):
        paper_push_start_s(base, 1.5)
    assert Push(225, 270, 5.93).impulse_ns == pytest.approx(45.0)


@pytest.mark.slow
def test_whole_body_rate_500_hz_reproduces_the_2_khz_controller(fig3a):
    """The default runs the whole-body layer at 500 Hz (joint servo at 2 kHz). The paper's
    2 kHz everywhere gives the same Fig. 3(a) steps: the same timing to 5 ms and the same
    touchdowns to 2 cm (measured: 1.5 cm at most, on the step after the pushed one, whose
    late touchdown is sampled 0.5 vs 2 ms apart)."""
    assert SessionConfig().wholebody_hz == 500.0  # what the fixture ran
    base = SessionConfig(scenario="paper-fig3a", method="proposed", wholebody_hz=2000.0)
    pushes = scenario_pushes("paper-fig3a", base)
    full = run_episode(
        EpisodeConfig(dataclasses.replace(base, pushes=pushes), duration_s=pushes[0].end_s + 3.0)
    )
    assert full.survived
    for fast, exact in zip(fig3a.steps, full.steps, strict=True):
        assert np.linalg.norm(np.subtract(fast["landed_xy"], exact["landed_xy"])) < 0.02
        assert fast["t_ssp_s"] == pytest.approx(exact["t_ssp_s"], abs=0.005)


def test_whole_body_rate_is_validated():
    from controller.walking import WalkingConfig

    with pytest.raises(ValueError, match=r"wholebody_hz=300.0 is not allowed; valid rates: 2000"):
        SessionConfig(wholebody_hz=300.0)
    with pytest.raises(ValueError, match=r"mpc_every_ticks=40 must be a multiple of"):
        WalkingConfig(wholebody_every_ticks=3)
    with pytest.raises(ValueError, match=r"wholebody_every_ticks=0 is outside the allowed range"):
        WalkingConfig(wholebody_every_ticks=0)


def test_the_controller_is_built_whole_from_the_initial_state():
    """One-phase initialisation: ω, the MPC and the stepping QP exist before the first tick,
    ω from the CoM height above the ankles in the state the session starts from."""
    from app.core.session import Session
    from controller.lipm import natural_frequency

    s = Session(SessionConfig(scenario="walk-in-place", method="proposed"))
    w = s.walker
    assert w is not None and w.ticks == 0
    assert w.mpc is not None and w.stepping is not None
    c_z = float(s.robot.com()[2])
    ankle_z = 0.5 * sum(s.robot.frame_pose(f"{f}_ankle").translation[2] for f in "lr")
    assert w.omega == natural_frequency(c_z - ankle_z)


def test_only_the_controller_updates_the_velocity_planner():
    """One writer of the schedule: the session hands the planner to the controller, which
    updates it every mpc_every_ticks ticks (and nobody else does); walk commands go through
    the controller. A fixed schedule takes none."""
    from app.core.session import Session

    s = Session(SessionConfig(scenario="walk", method="proposed"))
    w = s.walker
    assert w is not None and w.planner is not None and not hasattr(s, "planner")
    assert w.planner.schedule is s.schedule
    calls: list[float] = []
    update = w.planner.update
    w.planner.update = lambda t: calls.append(t) or update(t)  # type: ignore[method-assign]
    starts = []
    for _ in range(2 * w.config.mpc_every_ticks + 1):
        starts.append(s.time_s)
        s.tick()
    assert calls == starts[:: w.config.mpc_every_ticks]
    w.command_walk(0.1, 0.0, 0.0)
    assert w.planner.command == (0.1, 0.0, 0.0)
    w.stop_walking()
    with pytest.raises(RuntimeError, match="after stop"):
        w.command_walk(0.1, 0.0, 0.0)

    fixed = Session(SessionConfig(scenario="walk-in-place", method="proposed")).walker
    assert fixed is not None and fixed.planner is None and fixed.walking_stopped
    with pytest.raises(RuntimeError, match="needs a planner"):
        fixed.command_walk(0.1, 0.0, 0.0)
