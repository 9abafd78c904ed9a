"""CP-MPC of eq. 4-6: tracking, footstep adjustment, equivalence of the box-only QP."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

from controller.cp_mpc import (
    HESSIAN_CACHE_SIZE,
    CpMpc,
    CpMpcConfig,
    benchmark_cp_mpc,
    build_cp_mpc_qp,
    cp_mpc_hessian,
    cp_mpc_model,
    selection_columns,
    selection_matrix,
    zmp_from_z,
)
from controller.lipm import cp_rollout
from tests.helpers import Walk, solve_walk, walking_instance

CFG = CpMpcConfig()
N = CFG.n_samples
TS = CFG.ts_s


def test_undisturbed_walk_keeps_footsteps_during_ssp_and_tracks_the_cp_reference() -> None:
    mpc = CpMpc(CFG)
    for t0 in np.arange(3.75, 4.35, 0.04):  # the SSP of step 4 (3.75 ... 4.35 s)
        w = walking_instance(t0)
        sol = solve_walk(mpc, w, w.xi_ref[0])
        assert sol.found, sol.status
        assert np.max(np.abs(sol.df_xy)) < 1e-3  # < 1 mm
        # The ZMP-rate weight (10) smooths the 0.15 s ZMP ramps of the reference: the paper's
        # weights trade ~2 cm of transient CP tracking for it, but the horizon end is exact.
        assert np.max(np.abs(sol.cp_pred_xy - w.xi_ref)) < 0.03
        assert np.max(np.abs(sol.cp_pred_xy[-1] - w.xi_ref[-1])) < 1e-3
        assert np.max(np.abs(sol.zmp_xy[:, 0] - w.zmp_ref[:, 0])) < 1e-4  # nothing to do in x


def test_large_backward_cp_error_saturates_zmp_and_moves_next_step_backward() -> None:
    w = walking_instance(4.3)  # step 4 SSP, left support, 0.45 s of SSP left
    assert w.s_f[0].sum() == 0 and w.s_f[:, 0].sum() > 0  # current SSP, next step ahead
    xi0 = w.xi_ref[0] + np.array([-0.25, 0.0])
    sol = solve_walk(CpMpc(CFG), w, xi0)
    assert sol.found, sol.status
    assert sol.zmp_xy[0, 0] == pytest.approx(w.lb[0, 0], abs=1e-4)  # at its lower bound
    assert sol.df_xy[0, 0] < -0.05  # the next step lands at least 5 cm further back
    assert sol.df_xy[0, 0] >= w.df_lb[0, 0] - 1e-6
    # The relaxed ZMP bounds of the next step's SSP are used: ZMP below the planned box.
    ssp_next = w.s_f[:, 0] == 1
    assert np.min(sol.zmp_xy[ssp_next, 0] - w.lb[ssp_next, 0]) < -0.02


def test_forward_cp_error_moves_next_step_forward() -> None:
    w = walking_instance(4.3)
    sol = solve_walk(CpMpc(CFG), w, w.xi_ref[0] + np.array([0.20, 0.0]))
    assert sol.found and sol.df_xy[0, 0] > 0.03
    assert sol.zmp_xy[0, 0] == pytest.approx(w.ub[0, 0], abs=1e-4)


def test_predicted_cp_is_the_rollout_of_the_returned_zmp() -> None:
    w = walking_instance(4.3)
    xi0 = w.xi_ref[0] + np.array([-0.1, 0.03])
    sol = solve_walk(CpMpc(CFG), w, xi0)
    np.testing.assert_allclose(sol.cp_pred_xy[0], xi0)
    expected = cp_rollout(xi0, sol.zmp_xy, CFG.omega_per_s, TS)
    np.testing.assert_allclose(sol.cp_pred_xy, expected, atol=1e-10)


def _direct_cost(cfg: CpMpcConfig, w_xi, w_p, p, df, xi0, xi_ref, p_prev) -> float:
    xi = cp_rollout(xi0, p, cfg.omega_per_s, cfg.ts_s)
    rate = np.diff(np.concatenate([[p_prev], p]))
    return float(np.sum(w_xi * (xi[1:] - xi_ref[1:]) ** 2) + np.sum(w_p * rate**2))


def test_built_qp_cost_equals_eq6_cost_up_to_a_constant() -> None:
    rng = np.random.default_rng(5)
    w = walking_instance(4.3)
    w_xi, w_p = CFG.stage_weights()
    xi0, prev = np.array([0.03, 0.05]), np.array([0.01, 0.1])
    qp = build_cp_mpc_qp(CFG, xi0, w.xi_ref, w.lb, w.ub, w.s_f, prev, w.df_lb, w.df_ub)
    assert qp.hessian.shape == (N + 2, N + 2) and qp.gradient.shape == (N + 2, 2)
    np.testing.assert_allclose(qp.hessian, qp.hessian.T, atol=0)
    for axis in range(2):
        costs_qp, costs_direct = [], []
        for _ in range(4):
            z = rng.uniform(-0.2, 0.2, N + 2)
            p = zmp_from_z(CFG, w.s_f, np.stack([z, z], axis=1))[:, 0]
            direct = _direct_cost(
                CFG, w_xi, w_p, p, z[N:], xi0[axis], w.xi_ref[:, axis], prev[axis]
            )
            costs_direct.append(direct + CFG.w_f * np.sum(z[N:] ** 2))
            costs_qp.append(0.5 * z @ qp.hessian @ z + qp.gradient[:, axis] @ z)
        # constant offsets cancel in differences
        np.testing.assert_allclose(np.diff(costs_qp), np.diff(costs_direct), rtol=1e-9)


def _reference_general_rows(cfg, w: Walk, xi0, prev, axis) -> tuple[np.ndarray, np.ndarray]:
    """The original formulation of eq. 6: x = [P; dF], rows lb <= P - S_f dF <= ub."""
    model = cp_mpc_model(cfg)
    # the P-block of the box-only QP with S_f = 0 is the cost of eq. 5 in P
    zero = np.zeros_like(w.s_f)
    qp = build_cp_mpc_qp(cfg, xi0, w.xi_ref, w.lb, w.ub, zero, prev, w.df_lb, w.df_ub, model)
    rows = np.hstack([np.eye(N), -w.s_f])
    x = qpsolvers.solve_qp(
        qp.hessian,
        qp.gradient[:, axis],
        G=np.vstack([rows, -rows]),
        h=np.concatenate([w.ub[:, axis], -w.lb[:, axis]]),
        lb=np.concatenate([np.full(N, -np.inf), w.df_lb[:, axis]]),
        ub=np.concatenate([np.full(N, np.inf), w.df_ub[:, axis]]),
        solver="piqp",
        eps_abs=1e-10,
        eps_rel=1e-12,
    )
    assert x is not None
    return x[:N], x[N:]


def test_change_of_variable_gives_the_optimum_of_the_general_row_formulation() -> None:
    rng = np.random.default_rng(6)
    mpc = CpMpc(CFG)
    for _ in range(6):
        w = walking_instance(rng.uniform(3.0, 8.0))
        xi0 = w.xi_ref[0] + rng.normal(0.0, [0.12, 0.05])
        prev = w.zmp_ref[0] + rng.normal(0.0, 0.01, 2)
        sol = solve_walk(mpc, w, xi0, prev)
        assert sol.found, sol.status
        for axis in range(2):
            p_ref, df_ref = _reference_general_rows(CFG, w, xi0, prev, axis)
            np.testing.assert_allclose(sol.zmp_xy[:, axis], p_ref, atol=5e-5)
            # The cost is nearly flat along dF (w_f = 0.01 against curvatures ~1e8, cond(H)
            # ~5e9): exact solvers agree on the cost to 1e-11 relative yet differ by ~1 mm in
            # dF. Compare the cost tightly and dF only to what it is determined to.
            np.testing.assert_allclose(sol.df_xy[:, axis], df_ref, atol=2e-3)
            w_xi, w_p = CFG.stage_weights()
            cost_mpc, cost_ref = (
                _direct_cost(CFG, w_xi, w_p, p, df, xi0[axis], w.xi_ref[:, axis], prev[axis])
                + CFG.w_f * np.sum(df**2)
                for p, df in ((sol.zmp_xy[:, axis], sol.df_xy[:, axis]), (p_ref, df_ref))
            )
            assert cost_mpc == pytest.approx(cost_ref, rel=1e-9, abs=1e-6)


def test_cached_hessian_gives_the_same_result_as_a_fresh_solver() -> None:
    reused = CpMpc(CFG)
    for t0 in (4.30, 4.32, 4.32, 4.30, 4.9):  # S_f changes, repeats, changes back
        w = walking_instance(t0)
        xi0 = w.xi_ref[0] + np.array([-0.15, 0.02])
        a = solve_walk(reused, w, xi0)
        b = solve_walk(CpMpc(CFG), w, xi0)
        np.testing.assert_allclose(a.zmp_xy, b.zmp_xy, rtol=0, atol=1e-6)  # solver tolerance
        np.testing.assert_allclose(a.df_xy, b.df_xy, rtol=0, atol=1e-6)


def test_hessians_kept_by_s_f_pattern_solve_bit_for_bit_as_rebuilt_ones() -> None:
    kept, rebuilt = CpMpc(CFG), CpMpc(CFG)
    for t0 in (4.30, 4.32, 4.9, 4.30, 4.32, 4.32, 4.9):  # patterns recur, in another order
        w = walking_instance(t0)
        xi0 = w.xi_ref[0] + np.array([-0.15, 0.02])
        rebuilt._hess_by_s_f.clear()  # built again on every change of S_f
        a, b = solve_walk(kept, w, xi0), solve_walk(rebuilt, w, xi0)
        for field in ("zmp_xy", "df_xy", "cp_pred_xy"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), field
    # piqp only read the kept ones: each equals a fresh build bit for bit
    assert len(kept._hess_by_s_f) == 3
    for key, hess in kept._hess_by_s_f.items():
        s_f = np.frombuffer(key).reshape(N, 2)
        assert np.array_equal(hess, cp_mpc_hessian(CFG, kept.model, s_f))


def test_the_hessian_cache_is_bounded_dropping_the_oldest() -> None:
    mpc = CpMpc(CFG)
    patterns = [np.zeros((N, 2)) for _ in range(HESSIAN_CACHE_SIZE + 1)]
    for i, s_f in enumerate(patterns):
        s_f[i % N, i // N] = 1.0  # distinct patterns
        mpc._hessian(s_f)
    assert len(mpc._hess_by_s_f) == HESSIAN_CACHE_SIZE
    assert patterns[0].tobytes() not in mpc._hess_by_s_f
    assert patterns[-1].tobytes() in mpc._hess_by_s_f


def test_without_footstep_variables_df_is_exactly_zero_and_zmp_stays_in_bounds() -> None:
    cfg = CpMpcConfig(use_footstep_variables=False)
    assert cfg.n_vars == N
    w = walking_instance(4.3)
    sol = solve_walk(CpMpc(cfg), w, w.xi_ref[0] + np.array([-0.25, 0.0]))
    assert sol.found, sol.status
    assert np.all(sol.df_xy == 0.0)
    assert np.all(sol.zmp_xy >= w.lb - 1e-7) and np.all(sol.zmp_xy <= w.ub + 1e-7)


def test_infeasible_bounds_return_not_found_with_a_finite_fallback() -> None:
    mpc = CpMpc(CFG)
    w = walking_instance(4.3)
    good = solve_walk(mpc, w, w.xi_ref[0])
    lb = w.lb.copy()
    lb[10, 0] = w.ub[10, 0] + 0.05  # empty box on one sample
    sol = mpc.solve(w.xi_ref[0], w.xi_ref, lb, w.ub, w.s_f, w.zmp_ref[0], w.df_lb, w.df_ub)
    assert not sol.found
    # caught before the solver: an empty box is the caller's error, named as such
    assert sol.status == "inconsistent bounds (lower > upper)"
    for arr in (sol.zmp_xy, sol.df_xy, sol.cp_pred_xy):
        assert np.all(np.isfinite(arr))
    # the fallback is the previous plan shifted by one sample, clipped to the bounds (the
    # empty box of sample 10 clips to its upper bound)
    np.testing.assert_allclose(sol.zmp_xy[:10], good.zmp_xy[1:11], atol=1e-12)
    assert sol.zmp_xy[10, 0] == w.ub[10, 0]
    # and the solver recovers on the next good instance
    assert solve_walk(mpc, w, w.xi_ref[0]).found


def test_zero_width_box_on_an_inactive_footstep_variable_still_solves() -> None:
    """A ΔF whose S_f column is zero moves no ZMP sample; a zero-width box on it (lower ==
    upper, e.g. a step beyond the schedule) once made piqp report PIQP_PRIMAL_INFEASIBLE."""
    mpc = CpMpc(CFG)
    w = walking_instance(4.3)
    s_f = w.s_f.copy()
    s_f[:, 1] = 0.0
    df_lb, df_ub = w.df_lb.copy(), w.df_ub.copy()
    df_lb[1] = df_ub[1] = 0.03  # pinned, and irrelevant
    sol = mpc.solve(w.xi_ref[0], w.xi_ref, w.lb, w.ub, s_f, w.zmp_ref[0], df_lb, df_ub)
    assert sol.found, sol.status
    assert sol.df_xy[1] == pytest.approx((0.0, 0.0), abs=1e-6)  # w_f alone: optimum 0


def test_nan_measurement_returns_not_found_without_nan() -> None:
    mpc = CpMpc(CFG)
    w = walking_instance(4.3)
    sol = solve_walk(mpc, w, np.array([np.nan, 0.0]))
    assert not sol.found and sol.status == "non-finite input"
    assert np.all(np.isfinite(sol.cp_pred_xy)) and np.all(np.isfinite(sol.zmp_xy))
    assert np.all(sol.zmp_xy >= w.lb - 1e-12) and np.all(sol.zmp_xy <= w.ub + 1e-12)
    np.testing.assert_array_equal(sol.df_xy, 0.0)


def test_wrong_shapes_raise_naming_the_argument() -> None:
    mpc = CpMpc(CFG)
    w = walking_instance(4.3)
    with pytest.raises(ValueError, match=r"xi_ref_xy has shape \(75, 2\), expected \(76, 2\)"):
        mpc.solve(w.xi_ref[0], w.xi_ref[:N], w.lb, w.ub, w.s_f, w.zmp_ref[0], w.df_lb, w.df_ub)
    with pytest.raises(ValueError, match=r"s_f"):
        mpc.solve(w.xi_ref[0], w.xi_ref, w.lb, w.ub, w.s_f[:, :1], w.zmp_ref[0], w.df_lb, w.df_ub)


def test_config_rejects_bad_values_with_the_allowed_range() -> None:
    with pytest.raises(ValueError, match=r"last_start=80 must be in \[1, 75\]"):
        CpMpcConfig(last_start=80)
    with pytest.raises(ValueError, match=r"w_f=0.0"):
        CpMpcConfig(w_f=0.0)


def test_stage_weights_follow_the_authors_schedule() -> None:
    w_xi, w_p = CFG.stage_weights()
    assert (w_xi[0], w_p[0]) == (1.0, 0.2)
    assert np.all(w_xi[1:50] == 1.0) and np.all(w_p[1:50] == 10.0)
    assert np.all(w_xi[50:] == 100.0) and np.all(w_p[50:] == 0.1)


def test_selection_matrix_marks_ssp_samples_of_the_next_two_steps() -> None:
    steps = np.array([4, 4, 5, 5, 5, 5, 6, 6, 6, 7])
    ssp = np.array([1, 0, 0, 1, 1, 0, 0, 1, 1, 1], dtype=bool)
    s_f = selection_matrix(steps, ssp, current_step=4, first_adjustable_step=1,
                           last_adjustable_step=12)  # fmt: skip
    np.testing.assert_array_equal(s_f[:, 0], [0, 0, 0, 1, 1, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(s_f[:, 1], [0, 0, 0, 0, 0, 0, 0, 1, 1, 0])


def test_selection_matrix_is_zero_on_the_first_and_last_steps() -> None:
    steps = np.repeat([0, 1, 2], 4)
    ssp = np.tile([False, True, True, False], 3)
    assert not selection_matrix(steps, ssp, 0, 1, 12).any()
    assert not selection_matrix(steps + 13, ssp, 13, 1, 12).any()


def test_selection_matrix_drops_steps_beyond_the_last_adjustable_one() -> None:
    steps = np.repeat([12, 13, 14], 4)
    ssp = np.tile([False, True, True, False], 3)
    s_f = selection_matrix(steps, ssp, 12, 1, 12)
    assert s_f[:, 0].sum() == 2  # step 13 = last_adjustable_step + 1 is allowed
    assert s_f[:, 1].sum() == 0  # step 14 is not


def test_benchmark_reports_percentiles_in_microseconds() -> None:
    stats = benchmark_cp_mpc(5)
    assert stats["n_solves"] == 5
    assert 0.0 < stats["p50_us"] <= stats["p99_us"] <= stats["max_us"] < 1e6


def test_selection_matrix_compiled_equals_the_python_columns_and_the_array_rule() -> None:
    """The compiled columns (int64 step indices, as the pattern gives) against the Python
    reference and against the rule in numpy, (steps == k) & in_ssp per column."""
    rng = np.random.default_rng(5)
    for _ in range(300):
        n = int(rng.integers(1, 90))
        steps = np.sort(rng.integers(-1, 8, n))
        ssp = rng.random(n) < 0.7
        current, last, min_samples = (
            int(rng.integers(-1, 8)),
            int(rng.integers(0, 8)),
            int(rng.integers(1, 4)),
        )
        fast = selection_matrix(steps, ssp, current, 1, last, min_samples)
        ref = selection_matrix(steps.astype(np.int32), ssp, current, 1, last, min_samples)
        assert np.array_equal(fast, ref)
        by_rule = np.zeros((n, 2))
        if 1 <= current <= last:
            for j in range(2):
                col = (steps == current + 1 + j) & ssp
                if current + 1 + j <= last + 1 and np.count_nonzero(col) >= min_samples:
                    by_rule[:, j] = col
        assert np.array_equal(fast, by_rule)
        py = np.zeros((n, 2))
        if 1 <= current <= last:
            selection_columns(steps, ssp, current, last, min_samples, py)
        assert np.array_equal(py, fast)
