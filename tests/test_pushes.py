"""Push validation and the paper's direction convention."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.pushes import MAX_DURATION_S, MAX_FORCE_N, Push, PushError


def test_direction_convention_matches_the_paper():
    np.testing.assert_allclose(Push(100, 90, 1).force_vector(), [100, 0, 0], atol=1e-12)
    np.testing.assert_allclose(Push(100, 270, 1).force_vector(), [-100, 0, 0], atol=1e-12)
    np.testing.assert_allclose(Push(100, 0, 1).force_vector(), [0, -100, 0], atol=1e-12)
    np.testing.assert_allclose(Push(100, 180, 1).force_vector(), [0, 100, 0], atol=1e-12)


def test_impulse_and_activity_window():
    p = Push(225, 270, 5.93, 0.2)
    assert p.impulse_ns == pytest.approx(45.0)
    assert not p.active(5.92) and p.active(5.93) and p.active(6.129) and not p.active(6.13)


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"force_n": -1.0}, "force_n=-1.0 is outside the allowed range [0, 2000]"),
        ({"force_n": MAX_FORCE_N + 1}, "force_n=2001.0 is outside"),
        ({"force_n": math.nan}, "force_n=nan is not finite"),
        ({"force_n": math.inf}, "force_n=inf is not finite"),
        ({"force_n": "heavy"}, "force_n='heavy' is not a number"),
        ({"duration_s": 0.0}, "duration_s=0.0 is outside the allowed range (0, 2]"),
        ({"duration_s": -0.1}, "duration_s=-0.1 is outside"),
        ({"duration_s": MAX_DURATION_S + 0.5}, "duration_s=2.5 is outside"),
        ({"start_s": -1.0}, "start_s=-1.0 is outside"),
        ({"direction_deg": math.nan}, "direction_deg=nan is not finite"),
    ],
)
def test_bad_pushes_are_refused_with_the_value_and_range(kwargs, fragment):
    args = {"force_n": 100.0, "direction_deg": 90.0, "start_s": 1.0, "duration_s": 0.2} | kwargs
    with pytest.raises(PushError) as err:
        Push(**args)
    assert fragment in str(err.value)
