"""ZMP-tracking MPC with step adjustment (method 4): same interface as the CP-MPC."""

from __future__ import annotations

import numpy as np
import pytest

from controller.cp_mpc import CpMpc, CpMpcConfig
from controller.lipm import cp_rollout
from controller.zmp_mpc import (
    ZmpMpc,
    ZmpMpcConfig,
    zmp_mpc_gradient,
    zmp_mpc_hessian,
    zmp_mpc_terms,
    zmp_reference_from_cp,
)
from tests.helpers import solve_walk, walking_instance

CFG = ZmpMpcConfig()
N = CpMpcConfig().n_samples  # the horizon of tests.helpers.walking_instance


def test_zmp_reference_from_cp_inverts_the_rollout() -> None:
    rng = np.random.default_rng(10)
    p = rng.uniform(-0.1, 0.1, (N, 2))
    xi = cp_rollout(np.array([0.02, -0.03]), p, CFG.omega_per_s, CFG.ts_s)
    np.testing.assert_allclose(zmp_reference_from_cp(xi, CFG.omega_per_s, CFG.ts_s), p, atol=1e-12)


def test_undisturbed_walk_tracks_the_zmp_reference_without_moving_steps() -> None:
    mpc = ZmpMpc(CFG)
    for t0 in np.arange(3.75, 4.35, 0.06):
        w = walking_instance(t0)
        sol = solve_walk(mpc, w, w.xi_ref[0])
        assert sol.found, sol.status
        assert np.max(np.abs(sol.df_xy)) < 1e-3
        assert np.max(np.abs(sol.zmp_xy - w.zmp_ref)) < 5e-3
        assert np.max(np.abs(sol.cp_pred_xy - w.xi_ref)) < 5e-3


def test_large_backward_cp_error_saturates_zmp_and_moves_the_next_step_back() -> None:
    w = walking_instance(4.3)
    sol = solve_walk(ZmpMpc(CFG), w, w.xi_ref[0] + np.array([-0.25, 0.0]))
    assert sol.found, sol.status
    assert sol.zmp_xy[0, 0] == pytest.approx(w.lb[0, 0], abs=1e-4)
    assert sol.df_xy[0, 0] < -0.05


def test_moderate_error_moves_the_step_in_proportion() -> None:
    w = walking_instance(4.3)
    mpc = ZmpMpc(CFG)
    df = [solve_walk(mpc, w, w.xi_ref[0] + np.array([e, 0.0])).df_xy[0, 0] for e in (-0.04, -0.08)]
    assert df[1] < df[0] < 0.0


def test_swaps_with_the_cp_mpc_on_identical_arguments() -> None:
    w = walking_instance(4.3)
    xi0 = w.xi_ref[0] + np.array([-0.1, 0.02])
    a = solve_walk(CpMpc(), w, xi0)
    b = solve_walk(ZmpMpc(CFG), w, xi0)
    assert type(a) is type(b) and a._fields == b._fields
    for field in ("zmp_xy", "df_xy", "cp_pred_xy"):
        assert getattr(a, field).shape == getattr(b, field).shape
    # both push the ZMP back against the error; only the weights of the goals differ
    assert a.zmp_xy[0, 0] < w.zmp_ref[0, 0] and b.zmp_xy[0, 0] < w.zmp_ref[0, 0]


def test_built_cost_equals_the_documented_objective_up_to_a_constant() -> None:
    rng = np.random.default_rng(11)
    w = walking_instance(4.3)
    mpc = ZmpMpc(CFG)
    gamma_last, phi_last = mpc._gamma[-1], mpc._phi[-1]
    terms = zmp_mpc_terms(CFG, gamma_last, w.s_f)
    hess = zmp_mpc_hessian(CFG, terms)
    xi0, prev = np.array([-0.05, 0.04]), np.array([0.0, 0.11])
    grad = zmp_mpc_gradient(CFG, terms, phi_last, xi0, w.xi_ref, prev)
    p_ref = zmp_reference_from_cp(w.xi_ref, CFG.omega_per_s, CFG.ts_s)
    for axis in range(2):
        vals_qp, vals_direct = [], []
        for _ in range(4):
            z = rng.uniform(-0.2, 0.2, N + 2)
            p, df = z[:N] + w.s_f @ z[N:], z[N:]
            xi = cp_rollout(xi0[axis], p, CFG.omega_per_s, CFG.ts_s)
            rate = np.diff(np.concatenate([[prev[axis]], p]))
            direct = (
                CFG.w_zmp * np.sum((p - p_ref[:, axis] - w.s_f @ df) ** 2)
                + CFG.w_rate * np.sum(rate**2)
                + CFG.w_terminal * (xi[-1] - w.xi_ref[-1, axis] - w.s_f[-1] @ df) ** 2
                + CFG.w_f * np.sum(df**2)
            )
            vals_direct.append(direct)
            vals_qp.append(0.5 * z @ hess @ z + grad[:, axis] @ z)
        np.testing.assert_allclose(np.diff(vals_qp), np.diff(vals_direct), rtol=1e-9)


def test_without_footstep_variables_df_is_zero() -> None:
    w = walking_instance(4.3)
    sol = solve_walk(ZmpMpc(ZmpMpcConfig(use_footstep_variables=False)), w, w.xi_ref[0] - [0.2, 0])
    assert sol.found and np.all(sol.df_xy == 0.0)
    assert np.all(sol.zmp_xy >= w.lb - 1e-7)


def test_infeasible_instance_falls_back_finite() -> None:
    w = walking_instance(4.3)
    mpc = ZmpMpc(CFG)
    lb = w.lb.copy()
    lb[5, 1] = w.ub[5, 1] + 0.1
    sol = mpc.solve(w.xi_ref[0], w.xi_ref, lb, w.ub, w.s_f, w.zmp_ref[0], w.df_lb, w.df_ub)
    assert not sol.found
    assert all(np.all(np.isfinite(a)) for a in (sol.zmp_xy, sol.df_xy, sol.cp_pred_xy))
