"""LIPM / capture-point model: eq. 3 (analytic) and eq. 4 (discrete) agree."""

from __future__ import annotations

import numpy as np
import pytest

from controller.lipm import (
    cp_end_of_step,
    cp_prediction_matrices,
    cp_rollout,
    discrete_cp_coefficients,
    natural_frequency,
)

OMEGA = natural_frequency(0.73)


def test_natural_frequency_of_tocabi_height_is_3_666_per_s() -> None:
    assert natural_frequency(0.73) == pytest.approx(np.sqrt(9.81 / 0.73), rel=1e-15)
    assert natural_frequency(0.73) == pytest.approx(3.6658, abs=1e-4)


def test_natural_frequency_rejects_non_positive_height_with_the_value() -> None:
    with pytest.raises(ValueError, match=r"z_c_m=-0.1"):
        natural_frequency(-0.1)


def test_discrete_coefficients_are_exp_and_one_minus_exp() -> None:
    a, b = discrete_cp_coefficients(OMEGA, 0.02)
    assert a == pytest.approx(np.exp(OMEGA * 0.02), rel=1e-15)
    assert a + b == pytest.approx(1.0, abs=1e-15)  # a constant CP at the ZMP stays there


def test_discrete_step_equals_analytic_cp_for_random_data() -> None:
    rng = np.random.default_rng(1)
    xi = rng.uniform(-0.5, 0.5, 1000)
    p = rng.uniform(-0.2, 0.2, 1000)
    ts = rng.uniform(0.001, 0.05, 1000)
    a = np.exp(OMEGA * ts)
    discrete = a * xi + (1.0 - a) * p
    analytic = cp_end_of_step(xi, p, OMEGA, 0.0, ts)
    np.testing.assert_allclose(discrete, analytic, rtol=0, atol=1e-12)


def test_rollout_with_constant_zmp_equals_eq3_over_the_whole_horizon() -> None:
    rng = np.random.default_rng(2)
    ts_s, n = 0.02, 75
    for _ in range(20):
        xi0, p = rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.1)
        traj = cp_rollout(xi0, np.full(n, p), OMEGA, ts_s)
        t = ts_s * np.arange(n + 1)
        np.testing.assert_allclose(traj, cp_end_of_step(xi0, p, OMEGA, 0.0, t), atol=1e-12)


def test_rollout_with_piecewise_zmp_chains_eq3_sample_by_sample() -> None:
    rng = np.random.default_rng(3)
    p = rng.uniform(-0.1, 0.1, (30, 2))
    traj = cp_rollout(np.array([0.05, -0.02]), p, OMEGA, 0.02)
    for k in range(30):
        expected = cp_end_of_step(traj[k], p[k], OMEGA, 0.3, 0.32)  # only T - t matters
        np.testing.assert_allclose(traj[k + 1], expected, atol=1e-12)


def test_prediction_matrices_reproduce_the_rollout() -> None:
    rng = np.random.default_rng(4)
    n = 75
    pred = cp_prediction_matrices(OMEGA, 0.02, n)
    assert pred.phi.shape == (n,) and pred.gamma.shape == (n, n)
    assert np.all(np.triu(pred.gamma, k=1) == 0.0)  # causal: p[j] cannot move xi[<=j]
    for _ in range(10):
        xi0 = rng.uniform(-0.3, 0.3)
        p = rng.uniform(-0.1, 0.1, n)
        stacked = pred.phi * xi0 + pred.gamma @ p
        np.testing.assert_allclose(stacked, cp_rollout(xi0, p, OMEGA, 0.02)[1:], atol=1e-12)
