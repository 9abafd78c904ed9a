"""Instantaneous CP control: reaches the reference after the preview, gain form, clipping."""

from __future__ import annotations

import numpy as np
import pytest

from controller.instant_cp import InstantCp, InstantCpConfig, instant_cp_gain, instant_cp_zmp
from controller.lipm import cp_end_of_step, natural_frequency
from tests.oracles import pendulum_cp

OMEGA = natural_frequency(0.73)
WIDE = (np.full(2, -np.inf), np.full(2, np.inf))  # no clipping


def test_zmp_brings_the_cp_onto_the_reference_after_the_preview() -> None:
    rng = np.random.default_rng(8)
    for _ in range(50):
        xi, ref_next = rng.uniform(-0.2, 0.2, 2), rng.uniform(-0.2, 0.2, 2)
        dt = rng.uniform(0.02, 0.3)
        p = instant_cp_zmp(xi, ref_next, OMEGA, dt, *WIDE)
        np.testing.assert_allclose(cp_end_of_step(xi, p, OMEGA, 0.0, dt), ref_next, atol=1e-12)


def test_equals_the_gain_form_when_the_reference_follows_eq3() -> None:
    rng = np.random.default_rng(9)
    dt = 0.1
    k = instant_cp_gain(OMEGA, dt)
    assert k == pytest.approx(1.0 / (1.0 - np.exp(-OMEGA * 0.1)))
    assert k == pytest.approx(3.26, abs=0.01)
    for _ in range(20):
        xi_ref, p_ref = rng.uniform(-0.2, 0.2, 2), rng.uniform(-0.1, 0.1, 2)
        xi = xi_ref + rng.normal(0.0, 0.05, 2)
        ref_next = cp_end_of_step(xi_ref, p_ref, OMEGA, 0.0, dt)
        p = instant_cp_zmp(xi, ref_next, OMEGA, dt, *WIDE)
        np.testing.assert_allclose(p, p_ref + k * (xi - xi_ref), atol=1e-12)


def test_backward_cp_error_moves_the_zmp_further_back_and_clips_at_the_bound() -> None:
    xi_ref, p_ref = np.array([0.0, 0.05]), np.array([0.0, 0.1225])
    ref_next = cp_end_of_step(xi_ref, p_ref, OMEGA, 0.0, 0.1)
    small = instant_cp_zmp(xi_ref + [-0.01, 0.0], ref_next, OMEGA, 0.1, *WIDE)
    assert small[0] == pytest.approx(-0.0326, abs=1e-3)  # k * error, behind the CP
    lb, ub = np.array([-0.10, 0.0525]), np.array([0.10, 0.1925])
    big = instant_cp_zmp(xi_ref + [-0.25, 0.0], ref_next, OMEGA, 0.1, lb, ub)
    assert big[0] == lb[0]
    assert lb[1] <= big[1] <= ub[1]


def test_mpc_interface_zmp_brings_the_pendulum_onto_the_reference_after_the_preview() -> None:
    """Every row k of the plan, held for the 0.1 s preview by the integrated pendulum
    (tests/oracles.py) from the predicted CP k, lands on the reference 5 samples later; the
    predicted CP is the pendulum's under the planned ZMP; dF is zero."""
    cfg = InstantCpConfig()
    n, ts = cfg.n_samples, cfg.ts_s
    t = ts * np.arange(n + 1)
    # A moving reference (a drift in x, a sway in y) within reach of an unclipped law.
    ref = np.stack([0.01 + 0.05 * t, 0.03 * np.sin(2.0 * t)], axis=1)
    lb, ub = np.full((n, 2), -1.0), np.full((n, 2), 1.0)
    xi0 = np.array([-0.02, 0.01])
    sol = InstantCp(cfg).solve(xi0, ref, lb, ub)
    assert sol.found and sol.zmp_xy.shape == (n, 2) and sol.cp_pred_xy.shape == (n + 1, 2)
    np.testing.assert_array_equal(sol.cp_pred_xy[0], xi0)
    lead = 5  # 0.1 s / 20 ms
    xi, p = sol.cp_pred_xy[:-1], sol.zmp_xy  # row k: the CP the law saw, the ZMP it chose
    targets = ref[np.minimum(np.arange(n) + lead, n)]
    np.testing.assert_allclose(pendulum_cp(xi, p, cfg.preview_s), targets, atol=1e-9)
    np.testing.assert_allclose(pendulum_cp(xi, p, ts), sol.cp_pred_xy[1:], atol=1e-9)
    np.testing.assert_array_equal(sol.df_xy, 0.0)


def test_mpc_interface_with_nan_cp_is_not_found_and_finite() -> None:
    cfg = InstantCpConfig()
    n = cfg.n_samples
    sol = InstantCp(cfg).solve(
        np.array([np.nan, 0.0]), np.zeros((n + 1, 2)), np.full((n, 2), -0.1), np.full((n, 2), 0.1)
    )
    assert not sol.found
    assert np.all(np.isfinite(sol.zmp_xy)) and np.all(np.isfinite(sol.cp_pred_xy))


def test_preview_must_be_a_multiple_of_the_sample_time() -> None:
    with pytest.raises(ValueError, match=r"preview_s=0.03 must be a multiple of ts_s=0.02"):
        InstantCpConfig(preview_s=0.03)


def test_a_longer_preview_is_honoured_and_nan_bounds_leave_that_side_free() -> None:
    """preview_s = 0.2 s (10 samples): the pendulum lands on the reference 10 samples later;
    a NaN lower bound is no bound (the law may go below any number), a NaN upper one too."""
    cfg = InstantCpConfig(preview_s=0.2)
    n, ts = cfg.n_samples, cfg.ts_s
    t = ts * np.arange(n + 1)
    ref = np.stack([0.02 + 0.04 * t, -0.01 + 0.0 * t], axis=1)
    lb, ub = np.full((n, 2), np.nan), np.full((n, 2), np.nan)
    xi0 = np.array([0.5, -0.4])  # far off: the law asks for a ZMP far beyond +-0.1 m
    sol = InstantCp(cfg).solve(xi0, ref, lb, ub)
    assert sol.found and abs(sol.zmp_xy[0, 0]) > 0.5 and abs(sol.zmp_xy[0, 1]) > 0.3
    targets = ref[np.minimum(np.arange(n) + 10, n)]
    np.testing.assert_allclose(
        pendulum_cp(sol.cp_pred_xy[:-1], sol.zmp_xy, 0.2), targets, atol=1e-9
    )
