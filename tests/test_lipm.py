"""LIPM / capture-point model: eq. 3 (analytic) and eq. 4 (discrete) agree with the pendulum.

The oracle is the linear inverted pendulum itself, x'' = (g / z_c) (x - p), integrated with
RK4 by tests/oracles.py (no code of controller/): its capture point x + x'/omega, sampled at
the end of the integration, is what eq. 3 and eq. 4 must give.
"""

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
from tests.oracles import pendulum, pendulum_cp

OMEGA = natural_frequency(0.73)


def test_natural_frequency_of_tocabi_height_is_pinned_at_3_666_per_s() -> None:
    """Pinned: sqrt(9.81 / 0.73) = 3.66584 1/s (the number the paper's eq. 1 gives TOCABI)."""
    assert natural_frequency(0.73) == pytest.approx(3.6658, abs=1e-4)


@pytest.mark.parametrize(("z_c_m", "g_mps2"), [(0.73, 9.81), (0.5, 9.81), (0.9, 1.62)])
def test_natural_frequency_makes_a_cp_at_the_zmp_a_capture_point_of_the_pendulum(
    z_c_m: float, g_mps2: float
) -> None:
    """Started with x + x'/omega = p, the integrated pendulum comes to rest over p; with any
    other omega (1 % off) the divergent mode is excited and it falls away (checked)."""
    p = 0.02
    x0 = np.array([0.1, -0.05])
    omega = natural_frequency(z_c_m, g_mps2)
    t = np.array(4.0)
    for w, captured in ((omega, True), (1.01 * omega, False)):
        x, v = pendulum(x0, w * (p - x0), np.array(p), g_mps2, z_c_m, t, 4000)
        assert (np.max(np.abs(x - p)) < 1e-3 and np.max(np.abs(v)) < 3e-3) == captured, (w, x, v)


def test_natural_frequency_rejects_non_positive_height_with_the_value() -> None:
    with pytest.raises(ValueError, match=r"z_c_m=-0.1"):
        natural_frequency(-0.1)


@pytest.mark.parametrize("ts_s", [0.0005, 0.02, 0.05])
def test_discrete_coefficients_are_the_integrated_pendulums_cp_response(ts_s: float) -> None:
    """A = the CP after ts from xi = 1, p = 0; B = from xi = 0, p = 1 (pendulum by RK4)."""
    a, b = discrete_cp_coefficients(OMEGA, ts_s)
    assert a == pytest.approx(float(pendulum_cp(np.array(1.0), np.array(0.0), np.array(ts_s))))
    assert b == pytest.approx(float(pendulum_cp(np.array(0.0), np.array(1.0), np.array(ts_s))))
    assert a + b == pytest.approx(1.0, abs=1e-15)  # a constant CP at the ZMP stays there


def test_discrete_step_and_eq3_equal_the_integrated_pendulum_for_random_data() -> None:
    rng = np.random.default_rng(1)
    xi = rng.uniform(-0.5, 0.5, 1000)
    p = rng.uniform(-0.2, 0.2, 1000)
    t0 = rng.uniform(-1.0, 5.0, 1000)  # eq. 3 depends on T - t only
    ts = rng.uniform(0.001, 0.05, 1000)
    pendulum = pendulum_cp(xi, p, ts)
    a, b = discrete_cp_coefficients(OMEGA, 0.02)
    np.testing.assert_allclose(cp_end_of_step(xi, p, OMEGA, t0, t0 + ts), pendulum, atol=1e-12)
    one = slice(0, 200)  # eq. 4 at the MPC's 20 ms sample
    pendulum_20ms = pendulum_cp(xi[one], p[one], np.array(0.02))
    np.testing.assert_allclose(a * xi[one] + b * p[one], pendulum_20ms, atol=1e-12)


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


def test_every_model_parameter_is_refused_at_zero_and_accepted_just_above() -> None:
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="z_c_m="):
            natural_frequency(bad)
        with pytest.raises(ValueError, match="g_mps2="):
            natural_frequency(0.73, bad)
        with pytest.raises(ValueError, match="omega="):
            discrete_cp_coefficients(bad, 0.02)
        with pytest.raises(ValueError, match="ts_s="):
            discrete_cp_coefficients(OMEGA, bad)
    # Small but positive values are a model, not an error (e.g. the Moon, a slow pendulum).
    assert natural_frequency(0.73, 0.5) == pytest.approx(np.sqrt(0.5 / 0.73))
    a, _ = discrete_cp_coefficients(0.5, 1e-4)
    assert a == pytest.approx(float(pendulum_cp(np.array(1.0), np.array(0.0), 1e-4, 0.5**2, 1.0)))
    with pytest.raises(ValueError, match="n_samples=0"):
        cp_prediction_matrices(OMEGA, 0.02, 0)
    one = cp_prediction_matrices(OMEGA, 0.02, 1)  # a one-sample horizon is allowed
    assert one.phi.shape == (1,) and one.gamma[0, 0] == pytest.approx(1.0 - one.phi[0])
