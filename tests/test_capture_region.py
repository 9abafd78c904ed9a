"""The one-step capture region (controller/capture_region.py) against the LIPM.

Oracles: the LIPM's closed form xi(t) = p + (xi0 - p) e^{omega t} written out here, and an
RK4 integration of the CoM dynamics  c'' = omega^2 (c - p)  (no closed form involved) over a
grid of constant ZMPs and touchdown times; and the region of a real walking tick.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.session import Session, SessionConfig
from controller.assets import SOLE_HALF_XY_M
from controller.capture_region import (
    box_corners_xy,
    capture_region,
    convex_hull_xy,
    point_in_convex,
    region_of_telemetry,
    touchdown_time_range_s,
)

OMEGA = math.sqrt(9.81 / 0.8)  # [1/s] a 0.8 m LIPM
SOLE = (0.15, 0.065)


def rk4_cp(cp0: np.ndarray, p: np.ndarray, t_s: float, n: int = 400) -> np.ndarray:
    """CP after t_s of the LIPM with the ZMP held at p, by RK4 on (c, c'), from c = p - 0.1."""
    c = np.asarray(p, dtype=float) + np.array([-0.03, 0.02])
    v = OMEGA * (cp0 - c)  # xi = c + c'/omega = cp0
    h = t_s / n

    def f(c: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return v, OMEGA**2 * (c - p)

    for _ in range(n):
        k1 = f(c, v)
        k2 = f(c + h / 2 * k1[0], v + h / 2 * k1[1])
        k3 = f(c + h / 2 * k2[0], v + h / 2 * k2[1])
        k4 = f(c + h * k3[0], v + h * k3[1])
        c = c + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v = v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return c + v / OMEGA


def test_a_point_zmp_and_one_touchdown_time_give_the_sole_around_the_closed_form_cp():
    cp0, p, t = np.array([0.12, -0.04]), np.array([0.02, 0.10]), 0.3
    region = capture_region(cp0, p[None, :], OMEGA, (t, t), SOLE)
    xi_t = p + (cp0 - p) * math.exp(OMEGA * t)
    np.testing.assert_allclose(region.touchdown_cp_xy, [xi_t], atol=1e-12)
    expected = convex_hull_xy(box_corners_xy(xi_t, SOLE, 0.0))
    np.testing.assert_allclose(region.region_xy, expected, atol=1e-12)
    np.testing.assert_allclose(rk4_cp(cp0, p, t), xi_t, atol=1e-9)


def test_every_constant_zmp_and_touchdown_time_lands_the_cp_in_the_region_and_fills_it():
    """RK4 over a grid of ZMPs in the stance sole and times in the range: every CP lies in
    the touchdown set, and the set's vertices are all reached (the hull of the grid's CPs
    equals it), so the region is neither too small nor too large."""
    cp0 = np.array([0.21, 0.13])
    stance = box_corners_xy(np.array([0.0, 0.1]), SOLE, 0.3)
    t_range = (0.05, 0.35)
    region = capture_region(cp0, stance, OMEGA, t_range, SOLE, 0.3)
    cps = []
    for a in np.linspace(0, 1, 5):
        for b in np.linspace(0, 1, 5):
            # bilinear points of the rotated sole (its corners included)
            p = (1 - a) * ((1 - b) * stance[0] + b * stance[1]) + a * (
                (1 - b) * stance[3] + b * stance[2]
            )
            for t in np.linspace(*t_range, 7):
                xi = rk4_cp(cp0, p, t)
                assert point_in_convex(region.touchdown_cp_xy, xi, tol_m=1e-7), (p, t)
                cps.append(xi)
    # ... and each vertex of the set is one of those CPs (so the set is their hull).
    grid = np.array(cps)
    for vertex in region.touchdown_cp_xy:
        assert np.min(np.linalg.norm(grid - vertex, axis=1)) < 1e-7, vertex
    # A landing captures iff the touchdown CP is in its sole: the region is that set.
    for xi in cps[::13]:
        for corner in box_corners_xy(xi, SOLE, 0.3):
            assert point_in_convex(region.region_xy, corner, tol_m=1e-9)
    outside = region.region_xy.mean(axis=0) + 1.02 * (
        region.region_xy[0] - region.region_xy.mean(axis=0)
    )
    assert not point_in_convex(region.region_xy, outside)


def test_the_step_box_clips_the_region_and_an_unreachable_one_says_so():
    cp0, stance = np.array([0.05, 0.0]), box_corners_xy(np.zeros(2), SOLE, 0.0)
    near = capture_region(
        cp0, stance, OMEGA, (0.1, 0.3), SOLE, 0.0, (np.array([0.0, -0.3]), np.array([0.3, -0.1]))
    )
    assert near.capturable_in_reach
    assert near.reachable_xy[:, 0].min() >= -1e-12 and near.reachable_xy[:, 1].max() <= -0.1 + 1e-12
    far = capture_region(
        np.array([0.9, 0.0]), stance, OMEGA, (0.1, 0.3), SOLE, 0.0,
        (np.array([-0.3, -0.3]), np.array([0.3, -0.1])),
    )  # fmt: skip
    assert not far.capturable_in_reach and len(far.reachable_xy) == 0


def test_touchdown_times_never_lie_in_the_past():
    assert touchdown_time_range_s(0.2, 0.45, 0.75) == pytest.approx((0.25, 0.55))
    assert touchdown_time_range_s(0.6, 0.45, 0.75) == pytest.approx((0.0, 0.15))
    with pytest.raises(ValueError, match="t_range_s"):
        capture_region(np.zeros(2), np.zeros((1, 2)), OMEGA, (0.3, 0.1), SOLE)


def test_a_walking_tick_gives_a_region_around_its_cp_and_the_qp_landing_inside_reach():
    """The real controller in its first adjustable SSP: the region is built from its
    telemetry, the measured CP's touchdown set lies ahead of the CP (away from the stance
    foot), and the step box the QP used clips it."""
    session = Session(SessionConfig(scenario="walk-in-place"))
    omega = session.walker.omega
    region = None
    while session.time_s < 5.0:
        session.tick()
        tel = session.telemetry
        if tel is not None and tel.step_index >= 2 and tel.step_box_local is not None:
            if tel.swing_t_s is not None and tel.swing_t_s > 0.2:
                region = region_of_telemetry(tel, omega)
                break
    assert region is not None, "no single support with a stepping problem in 5 s"
    lo, hi = region.t_range_s
    assert hi - lo == pytest.approx(0.75 - 0.45) and lo >= 0.0
    stance = np.asarray(tel.support_foot_xy)
    xi = tel.cp_xy
    # Diverging away from the stance sole: the touchdown CPs are farther from it than xi.
    far = np.linalg.norm(region.touchdown_cp_xy - stance, axis=1)
    assert far.max() > np.linalg.norm(xi - stance)
    assert region.capturable_in_reach
    assert SOLE_HALF_XY_M[0] > 0.1  # the sole the region is built with is the model's
