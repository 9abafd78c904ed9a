"""Headings and the support-foot frame (controller/frames.py) and the reach interval."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.frames import SupportFrame, mean_yaw, wrap_angle, yaw_toward
from controller.walking import MIN_BOX_WIDTH_M, reach_interval


@pytest.mark.parametrize(
    ("angle", "wrapped"),
    [
        (0.0, 0.0),
        (math.pi, math.pi),
        (-math.pi, math.pi),
        (3 * math.pi, math.pi),
        (2 * math.pi + 0.1, 0.1),
        (-2 * math.pi - 0.1, -0.1),
        (7.0, 7.0 - 2 * math.pi),
    ],
)
def test_wrap_angle_lands_in_minus_pi_to_pi(angle: float, wrapped: float) -> None:
    assert wrap_angle(angle) == pytest.approx(wrapped, abs=1e-12)


def test_mean_yaw_takes_the_short_arc_across_pi() -> None:
    # (179° + (−179°)) / 2 = 0° points backward: the heading between them is 180°
    m = mean_yaw(math.radians(179.0), math.radians(-179.0))
    assert math.cos(m) == pytest.approx(-1.0, abs=1e-9)
    assert mean_yaw(0.2, 0.4) == pytest.approx(0.3)
    # a planned yaw that has accumulated two turns is the same heading
    assert math.sin(mean_yaw(0.1, 0.3 + 4 * math.pi)) == pytest.approx(math.sin(0.2))


def test_yaw_toward_moves_the_target_within_pi_of_the_start() -> None:
    assert yaw_toward(math.radians(170), math.radians(-170)) == pytest.approx(math.radians(190))
    assert yaw_toward(0.0, 4 * math.pi + 0.3) == pytest.approx(0.3)


def test_support_frame_at_a_quarter_turn_maps_sagittal_to_world_y() -> None:
    f = SupportFrame(math.pi / 2)
    # 10 cm ahead of a foot facing +y is +y in world
    assert f.to_world(0.10, 0.0) == pytest.approx((0.0, 0.10), abs=1e-12)
    assert f.to_local(0.0, 0.10) == pytest.approx((0.10, 0.0), abs=1e-12)
    # the ±0.10 × ±0.07 m ZMP box spans ±0.07 along world x there
    assert f.box_extent_world(0.10, 0.07) == pytest.approx((0.07, 0.10), abs=1e-12)


def test_support_frame_rows_round_trip_and_match_the_float_version() -> None:
    rng = np.random.default_rng(3)
    for yaw in rng.uniform(-10, 10, 20):
        f = SupportFrame(float(yaw))
        v = rng.normal(size=(5, 2))
        loc = f.rows_to_local(v)
        np.testing.assert_allclose(f.rows_to_world(loc), v, atol=1e-12)
        np.testing.assert_allclose(loc[0], f.to_local(*v[0]), atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(loc, axis=1), np.linalg.norm(v, axis=1))


def test_reach_interval_is_never_empty_and_stays_within_the_reach() -> None:
    """lower < upper on every input (piqp calls a zero-width box infeasible), the plain
    intersection whenever the two intervals overlap, the reach's edge when they do not."""
    rng = np.random.default_rng(7)
    for _ in range(20000):
        anchor, centre = rng.uniform(-1.0, 1.0, 2)
        half, reach = rng.uniform(0.01, 0.3, 2)
        lo, hi = reach_interval(anchor, half, centre, reach)
        assert hi - lo >= MIN_BOX_WIDTH_M * (1 - 1e-9)
        assert centre - reach - 1e-12 <= lo and hi <= centre + reach + 1e-12
        a_lo, a_hi = max(anchor - half, centre - reach), min(anchor + half, centre + reach)
        if a_hi - a_lo >= MIN_BOX_WIDTH_M:
            assert (lo, hi) == (a_lo, a_hi)
        elif anchor > centre + reach:
            assert hi == pytest.approx(centre + reach)  # pinned at the front edge
        elif anchor < centre - reach:
            assert lo == pytest.approx(centre - reach)
