"""The limit names of controller/walking/limits.py: on a bound within 0.1 mm / 0.1 ms, the
reach told apart from the box, T_ssp's lower bound "now" once the swing outlasts t_min."""

from __future__ import annotations

from controller.walking.limits import AT_BOUND_M, on_box, on_timing


def test_on_box_names_the_axes_on_a_bound():
    lb, ub = (-0.05, -0.03), (0.05, 0.03)
    assert on_box("step", (0.0, 0.0), lb, ub) == ()
    assert on_box("step", (0.05, 0.0), lb, ub) == ("step_x",)
    assert on_box("step", (0.0, -0.03), lb, ub) == ("step_y",)
    assert on_box("step", (-0.05, 0.03), lb, ub) == ("step_x", "step_y")
    # Just inside the tolerance is on the bound, just outside it is not.
    assert on_box("step", (0.05 - 0.9 * AT_BOUND_M, 0.0), lb, ub) == ("step_x",)
    assert on_box("step", (0.05 - 1.1 * AT_BOUND_M, 0.0), lb, ub) == ()


def test_on_box_tells_the_leg_reach_from_the_box():
    # x bounds: the lower one is the reach's edge (support - 0.25), the upper one the box's.
    lb, ub = (-0.25, -0.03), (0.10, 0.03)
    reach = (-0.25, 0.25)
    assert on_box("df", (-0.25, 0.0), lb, ub, reach) == ("df_x", "df_x_reach")
    assert on_box("df", (0.10, 0.0), lb, ub, reach) == ("df_x",)
    # y never carries a reach tag.
    assert on_box("df", (0.0, 0.03), lb, ub, reach) == ("df_y",)


def test_on_timing_names_the_bound_t_ssp_sits_on():
    assert on_timing(0.6, 0.2, 0.45, 0.75) == ()
    assert on_timing(0.45, 0.2, 0.45, 0.75) == ("t_ssp_min",)
    assert on_timing(0.75, 0.2, 0.45, 0.75) == ("t_ssp_max",)
    # Past t_min the lower bound is "not before now".
    assert on_timing(0.5, 0.5, 0.45, 0.75) == ("t_ssp_now",)
    assert on_timing(0.6, 0.5, 0.45, 0.75) == ()
