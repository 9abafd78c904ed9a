"""Footstep schedule: the paper's in-place protocol, online edits, the velocity planner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.footsteps import Step, StepLimits, StepSchedule, VelocityPlanner, plan_in_place


def test_in_place_schedule_matches_paper_protocol() -> None:
    s = plan_in_place()
    assert s.n_steps == 14
    assert s.t_stand_s == 2.0
    for k in range(14):
        assert s.t_start_s(k) == pytest.approx(2.0 + 0.9 * k, abs=1e-12)
        assert s.t_ssp_start_s(k) == pytest.approx(2.15 + 0.9 * k, abs=1e-12)
        assert s.t_ssp_end_s(k) == pytest.approx(2.75 + 0.9 * k, abs=1e-12)
        assert s.t_end_s(k) == pytest.approx(2.9 + 0.9 * k, abs=1e-12)
        assert s.step(k).support == ("L" if k % 2 == 0 else "R")
    assert s.t_walk_end_s == 14.6  # correctly rounded sum, not 14.600000000000003


def test_in_place_positions() -> None:
    s = plan_in_place()
    assert s.initial_feet.left_xy == (0.0, 0.1025)
    assert s.initial_feet.right_xy == (0.0, -0.1025)
    ys = [st.support_xy[1] for st in s.steps]
    assert ys[0] == 0.1025  # step 0 stands on the initial left foot
    assert ys[1] == -0.1125  # step 0's right swing lands here
    assert ys[2:] == [0.1225 if k % 2 == 0 else -0.1225 for k in range(2, 14)]
    assert s.final_xy == (0.0, 0.1225)  # step 13's left swing
    assert s.landing_xy(0) == (0.0, -0.1125)
    assert s.liftoff_xy(0) == (0.0, -0.1025)
    assert s.liftoff_xy(1) == (0.0, 0.1025)
    assert s.foot_positions_at_step_start(0).right_xy == (0.0, -0.1025)
    feet2 = s.foot_positions_at_step_start(2)
    assert feet2.left_xy == (0.0, 0.1225) and feet2.right_xy == (0.0, -0.1125)
    end = s.foot_positions_at_step_start(14)
    assert end.left_xy == (0.0, 0.1225) and end.right_xy == (0.0, -0.1225)


def test_locate_phases_and_boundaries() -> None:
    s = plan_in_place()
    assert s.locate(0.0) == (-1, "stand", 0.0, 2.0)
    assert s.locate(2.0)[:2] == (0, "dsp_in")
    # Boundaries belong to the later phase, also for times a 2 kHz tick counter produces.
    assert s.locate(4300 * 0.0005)[:3] == (0, "ssp", 0.0)
    assert s.locate(2.75)[:2] == (0, "dsp_out")
    k, name, t_in, dur = s.locate(5.93)  # Fig. 3(a) push: step 4, SSP, 70 % left
    assert (k, name) == (4, "ssp")
    assert 1.0 - t_in / dur == pytest.approx(0.7, abs=1e-9)
    k, name, t_in, dur = s.locate(6.17)  # Fig. 4(a): 30 % left
    assert (k, name) == (4, "ssp") and 1.0 - t_in / dur == pytest.approx(0.3, abs=1e-9)
    assert s.locate(14.6)[:2] == (14, "done")
    assert s.locate(20.0).duration_s == math.inf


def test_set_current_ssp_shifts_all_later_steps() -> None:
    s = plan_in_place()
    before = np.array(s.starts_s())
    s.set_current_ssp(4, 0.5)
    after = np.array(s.starts_s())
    np.testing.assert_allclose(after[:5], before[:5], atol=1e-12)
    np.testing.assert_allclose(after[5:], before[5:] - 0.1, atol=1e-12)
    assert s.t_ssp_end_s(4) == pytest.approx(5.75 + 0.5)
    assert s.locate(6.3)[:2] == (4, "dsp_out")  # was still SSP with 0.6 s


def test_direct_step_edit_refreshes_cached_times() -> None:
    s = plan_in_place()
    assert s.t_start_s(10) == pytest.approx(11.0)
    s.step(3).t_ssp_s = 0.7
    assert s.t_start_s(10) == pytest.approx(11.1)


def test_set_next_dsp_splits_evenly() -> None:
    s = plan_in_place()
    s.set_next_dsp(4, 0.14)
    assert s.step(4).t_dsp_out_s == pytest.approx(0.07)
    assert s.step(5).t_dsp_in_s == pytest.approx(0.07)
    assert s.t_ssp_start_s(5) - s.t_ssp_end_s(4) == pytest.approx(0.14)
    assert s.t_start_s(6) == pytest.approx(2.0 + 0.9 * 6 - 0.16)
    s.set_next_dsp(13, 0.2)  # after the last step only the DSP-out exists
    assert s.step(13).t_dsp_out_s == pytest.approx(0.1)


def test_set_landing_moves_next_support() -> None:
    s = plan_in_place()
    s.set_landing(4, (0.05, -0.15))
    assert s.step(5).support_xy == (0.05, -0.15)
    assert s.landing_xy(4) == (0.05, -0.15)
    assert s.liftoff_xy(6) == (0.05, -0.15)  # step 6's swing (right) lifts off there
    s.set_landing(13, (0.02, 0.13), yaw_rad=0.1)
    assert s.final_xy == (0.02, 0.13) and s.final_yaw_rad == 0.1


def test_copy_is_independent() -> None:
    s = plan_in_place()
    c = s.copy()
    c.set_current_ssp(2, 0.45)
    c.set_landing(2, (0.1, 0.2))
    assert s.step(2).t_ssp_s == 0.6 and s.step(3).support_xy == (0.0, -0.1225)
    assert c.t_start_s(3) == pytest.approx(s.t_start_s(3) - 0.15)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda s: s.set_current_ssp(3, 0.0), r"t_ssp_s=0\.0"),
        (lambda s: s.set_current_ssp(3, float("nan")), r"t_ssp_s=nan"),
        (lambda s: s.set_current_ssp(14, 0.6), r"k=14 .*\[0, 13\]"),
        (lambda s: s.set_next_dsp(2, -0.1), r"t_dsp_s=-0\.1"),
        (lambda s: s.set_landing(2, (0.0, float("inf"))), r"xy=\(0\.0, inf\)"),
        (lambda s: setattr(s.step(1), "t_dsp_in_s", math.inf), r"t_dsp_in_s=inf"),
        (lambda s: setattr(s.step(1), "support", "L"), r"support is fixed"),
        (lambda s: s.t_start_s(-1), r"k=-1"),
    ],
)
def test_bad_edits_are_refused_with_the_value(call, match) -> None:  # type: ignore[no-untyped-def]
    s = plan_in_place()
    with pytest.raises((ValueError, AttributeError), match=match):
        call(s)


def test_bad_schedules_are_refused() -> None:
    with pytest.raises(ValueError, match=r"n_steps=0"):
        plan_in_place(n_steps=0)
    with pytest.raises(ValueError, match=r"t_stand_s=-1"):
        plan_in_place(t_stand_s=-1)
    with pytest.raises(ValueError, match=r"t_ssp_s=0"):
        plan_in_place(t_ssp_s=0)
    a = Step(0, "L", (0.0, 0.1), 0.0, 0.15, 0.6, 0.15)
    b = Step(1, "L", (0.0, -0.1), 0.0, 0.15, 0.6, 0.15)
    with pytest.raises(ValueError, match=r"support='L' repeats"):
        StepSchedule(2.0, (0.0, 0.1), (0.0, -0.1), [a, b], (0.0, 0.1))
    c = Step(0, "L", (0.0, 0.2), 0.0, 0.15, 0.6, 0.15)
    with pytest.raises(ValueError, match=r"support_xy=\(0\.0, 0\.2\) must equal"):
        StepSchedule(2.0, (0.0, 0.1), (0.0, -0.1), [c], (0.0, 0.1))
    with pytest.raises(ValueError, match=r"support='X'"):
        Step(0, "X", (0.0, 0.1), 0.0, 0.15, 0.6, 0.15)  # type: ignore[arg-type]


# --- velocity planner ----------------------------------------------------------------------


def test_planner_in_place_by_default() -> None:
    p = VelocityPlanner()
    s = p.schedule
    assert s.n_steps >= 6
    assert [st.support for st in s.steps[:3]] == ["L", "R", "L"]
    for st in s.steps[1:]:
        assert st.support_xy[0] == pytest.approx(0.0, abs=1e-12)
        assert abs(st.support_xy[1]) == pytest.approx(0.1225, abs=1e-12)
    assert s.t_start_s(1) == pytest.approx(2.9)


def test_planner_keeps_n_preview_steps_ahead() -> None:
    p = VelocityPlanner(n_preview=6)
    for t in np.arange(0.0, 30.0, 0.02):
        s = p.update(float(t))
        k = max(s.locate(float(t)).k, -1)
        assert s.n_steps - 1 - k >= 6
    assert s.n_steps - 1 - k == 6  # and no more than needed
    assert s.n_steps > 25


def test_planner_forward_command_advances_vx_t_per_step() -> None:
    p = VelocityPlanner()
    p.set_command(0.2, 0.0, 0.0)
    s = p.update(0.0)
    xs = [st.support_xy[0] for st in s.steps] + [s.final_xy[0]]
    # While standing only step 0 is committed: from step 1 on each support is 0.18 m ahead.
    assert xs[0] == 0.0
    np.testing.assert_allclose(np.diff(xs), 0.2 * 0.9, atol=1e-12)
    ys = [st.support_xy[1] for st in s.steps[1:]]
    np.testing.assert_allclose(np.abs(ys), 0.1225, atol=1e-12)


def test_planner_command_does_not_touch_current_and_next_step() -> None:
    p = VelocityPlanner()
    p.update(4.0)  # step 2 (starts 3.8 s)
    s = p.schedule
    s.set_landing(2, (0.03, -0.14))  # the stepping controller moved the current landing
    committed = [s.step(k).support_xy for k in range(4)]
    p.set_command(0.1, 0.0, 0.0)
    p.update(4.0)
    assert [s.step(k).support_xy for k in range(4)] == committed
    # Later steps follow the moved landing: the next left support is 0.09 m ahead of it.
    assert s.step(4).support_xy[0] == pytest.approx(0.03 + 0.09, abs=1e-12)
    assert s.step(4).support_xy[1] == pytest.approx(-0.14 + 0.245, abs=1e-12)


def test_planner_clamps_step_length_and_lateral_motion() -> None:
    # within the advertised range a command is honoured: 0.2 m/s x 0.9 s = 0.18 m a step
    p0 = VelocityPlanner()
    p0.set_command(0.2, 0.0, 0.0)
    xs0 = [st.support_xy[0] for st in p0.update(0.0).steps[1:]]
    np.testing.assert_allclose(np.diff(xs0), 0.18, atol=1e-12)
    # a step clamp below the command saturates the stride
    p = VelocityPlanner(limits=StepLimits(max_dx_m=0.1))
    p.set_command(0.2, 0.0, 0.0)  # 0.18 m per step requested, clamped to 0.1 m
    s = p.update(0.0)
    xs = [st.support_xy[0] for st in s.steps[1:]]
    np.testing.assert_allclose(np.diff(xs), 0.1, atol=1e-12)
    p2 = VelocityPlanner()
    p2.set_command(0.0, 0.05, 0.0)  # 2 * 0.05 * 0.9 = 0.09 m on every left step
    s2 = p2.update(0.0)
    widths = np.abs(np.diff([st.support_xy[1] for st in s2.steps[1:]]))
    assert widths.min() == pytest.approx(0.245, abs=1e-12)  # never narrower than nominal
    assert widths.max() == pytest.approx(0.245 + 0.09, abs=1e-12)


def test_planner_turns_with_yaw_rate() -> None:
    p = VelocityPlanner()
    p.set_command(0.0, 0.0, 0.2)
    s = p.update(0.0)
    yaws = [st.support_yaw_rad for st in s.steps[1:]]
    np.testing.assert_allclose(np.diff(yaws), 0.18, atol=1e-12)
    # Each foot stands step_width/2 beside the walking frame along its own heading, so two
    # consecutive supports are step_width * cos(dyaw / 2) apart.
    a, b = s.step(3), s.step(4)
    assert math.dist(a.support_xy, b.support_xy) == pytest.approx(0.245 * math.cos(0.09), abs=1e-12)


def test_stop_brings_feet_together_and_ends() -> None:
    p = VelocityPlanner()
    p.set_command(0.2, 0.0, 0.0)
    p.update(0.0)
    p.stop()
    s = p.update(5.0)  # step 3 (starts 4.7 s): steps 3 and 4 are kept, step 4's swing closes
    assert p.stopped
    assert s.n_steps == 5
    feet = s.foot_positions_at_step_start(5)
    assert feet.left_xy[0] == pytest.approx(feet.right_xy[0], abs=1e-12)
    assert feet.left_xy[1] - feet.right_xy[1] == pytest.approx(0.245, abs=1e-12)
    assert s.locate(s.t_walk_end_s + 1.0).name == "done"
    assert p.update(20.0).n_steps == 5  # no new steps after the stop
    with pytest.raises(RuntimeError, match="after stop"):
        p.set_command(0.1, 0.0, 0.0)


@pytest.mark.parametrize(
    ("cmd", "match"),
    [
        ((0.3, 0.0, 0.0), r"vx_mps=0\.3 .*\[-0\.1, 0\.2\]"),
        ((-0.15, 0.0, 0.0), r"vx_mps=-0\.15 .*\[-0\.1, 0\.2\]"),  # backward is narrower
        ((0.0, -0.1, 0.0), r"vy_mps=-0\.1 .*\[-0\.06, 0\.06\]"),
        ((0.0, 0.0, float("nan")), r"yaw_rate_radps=nan"),
    ],
)
def test_planner_refuses_bad_commands(cmd: tuple[float, float, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        VelocityPlanner().set_command(*cmd)


def test_planner_refuses_bad_settings() -> None:
    with pytest.raises(ValueError, match=r"n_preview=0"):
        VelocityPlanner(n_preview=0)
    with pytest.raises(ValueError, match=r"step_width_m=-0\.2"):
        VelocityPlanner(step_width_m=-0.2)


def test_locate_keeps_its_last_phase_only_while_the_schedule_keeps_its_times():
    """`locate` answers from the phase it found last while the time stays inside it; every
    change of timing (SSP re-timed, DSP scaled, a step appended, steps truncated, a step's
    duration set directly) drops that phase: the answers equal a fresh search's (the kept
    phase forgotten first) at 20 000 times, forward as the tick asks and at random."""
    rng = np.random.default_rng(7)
    s = plan_in_place(n_steps=10)

    def fresh(t: float):  # noqa: ANN202
        s._phase_memo = None
        return s.locate(t)

    t = 1.9
    kept = 0
    for i in range(20_000):
        t = float(rng.uniform(0.0, s.t_walk_end_s + 1.0)) if i % 50 == 0 else t + 5e-4
        op = rng.integers(0, 400)
        k = int(rng.integers(1, s.n_steps - 1))
        if op == 0:
            s.set_current_ssp(k, float(rng.uniform(0.3, 0.9)))
        elif op == 1:
            s.set_next_dsp(k, float(rng.uniform(0.05, 0.4)))
        elif op == 2:
            s.append_step((0.0, 0.1 if s.step(s.n_steps - 1).support == "R" else -0.1), 0.0,
                          0.15, 0.6, 0.15)  # fmt: skip
        elif op == 3 and s.n_steps > 4:
            s.truncate(s.n_steps - 1, s.landing_xy(s.n_steps - 2), 0.0)
        elif op == 4:
            s.step(k).t_dsp_in_s = float(rng.uniform(0.05, 0.3))
        memo = s._phase_memo
        kept += memo is not None and memo[0] <= t < memo[1]
        got = s.locate(t)
        assert got == fresh(t), (i, t)
        assert s.locate(t) == got  # (now from the kept phase)
    assert kept > 12_000  # most answers came from the kept phase (measured: 14 271)
