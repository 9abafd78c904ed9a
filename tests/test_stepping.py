"""Stepping QP of eq. 7: constraints, agreement with qpsolvers, push response, fallback."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

from controller.lipm import cp_end_of_step, natural_frequency
from controller.stepping import (
    SteppingConfig,
    SteppingQp,
    benchmark_stepping,
    box_around,
    khadiv_nominal_offset,
)

OMEGA = natural_frequency(0.73)
SUPPORT = np.array([0.0, 0.1225])  # left foot, step 4 of the in-place walk
STEP_NOM = np.array([0.0, -0.1225])  # the right foot lands here
T_NOM = 0.6


def _b_nom() -> np.ndarray:
    return khadiv_nominal_offset(0.0, 0.245, T_NOM, OMEGA, support_is_left=True)


def _undisturbed_cp(t: float) -> np.ndarray:
    """The CP that reaches STEP_NOM + b_nom at T_NOM with the ZMP on the support foot."""
    return SUPPORT + (STEP_NOM + _b_nom() - SUPPORT) * np.exp(-OMEGA * (T_NOM - t))


def _solve(qp: SteppingQp, xi, t, step_nom=STEP_NOM, b_nom=None, cfg=None):
    cfg = cfg or qp.config
    b_nom = _b_nom() if b_nom is None else b_nom
    lb, ub = box_around(step_nom, cfg.step_half_width_xy_m)
    b_lb, b_ub = box_around(b_nom, cfg.offset_half_width_xy_m)
    return qp.solve(xi, SUPPORT, t, step_nom, T_NOM, b_nom, lb, ub, b_lb, b_ub)


def test_khadiv_offset_is_zero_forward_and_inside_the_next_foot_laterally() -> None:
    b = khadiv_nominal_offset(0.0, 0.245, 0.6, OMEGA, support_is_left=True)
    e = np.exp(OMEGA * 0.6)
    assert b[0] == 0.0
    assert b[1] == pytest.approx(0.245 / (1.0 + e))
    assert b[1] > 0.0  # next foot (right) is at -y: the CP stays inside, towards +y
    b_right = khadiv_nominal_offset(0.0, 0.245, 0.6, OMEGA, support_is_left=False)
    assert b_right[1] == pytest.approx(-b[1])
    assert khadiv_nominal_offset(0.3, 0.245, 0.6, OMEGA, True)[0] == pytest.approx(0.3 / (e - 1))


def test_khadiv_lateral_offset_is_a_periodic_solution_of_eq3() -> None:
    """Walk two steps in place with the nominal offsets: the CP returns to where it started."""
    l_p, e = 0.245, np.exp(OMEGA * T_NOM)
    left, right = 0.1225, -0.1225
    b_l = khadiv_nominal_offset(0.0, l_p, T_NOM, OMEGA, True)[1]
    b_r = khadiv_nominal_offset(0.0, l_p, T_NOM, OMEGA, False)[1]
    xi_start = left + b_r  # end of a right-support step: offset from the next (left) foot
    xi_mid = cp_end_of_step(xi_start, left, OMEGA, 0.0, T_NOM)  # left support step
    assert xi_mid == pytest.approx(right + b_l, abs=1e-12)
    xi_end = cp_end_of_step(xi_mid, right, OMEGA, 0.0, T_NOM)  # right support step
    assert xi_end == pytest.approx(xi_start, abs=1e-12)
    assert abs(b_l) == pytest.approx(l_p / (1.0 + e))


def test_undisturbed_cp_keeps_the_nominal_step_and_time() -> None:
    qp = SteppingQp(omega_per_s=OMEGA)
    sol = _solve(qp, _undisturbed_cp(0.2), 0.2)
    assert sol.found, sol.status
    np.testing.assert_allclose(sol.step_xy, STEP_NOM, atol=1e-7)
    assert sol.t_ssp_s == pytest.approx(T_NOM, abs=1e-7)
    np.testing.assert_allclose(sol.offset_xy, _b_nom(), atol=1e-7)


def _check_constraints(sol, xi, t, step_nom, b_nom, cfg) -> None:
    lb, ub = box_around(step_nom, cfg.step_half_width_xy_m)
    b_lb, b_ub = box_around(b_nom, cfg.offset_half_width_xy_m)
    eq = sol.step_xy + sol.offset_xy - (xi - SUPPORT) * np.exp(-OMEGA * t) * sol.tau - SUPPORT
    np.testing.assert_allclose(eq, 0.0, atol=1e-8)
    assert np.all(sol.step_xy >= lb - 1e-9) and np.all(sol.step_xy <= ub + 1e-9)
    assert np.all(sol.offset_xy >= b_lb - 1e-9) and np.all(sol.offset_xy <= b_ub + 1e-9)
    assert cfg.t_ssp_min_s - 1e-9 <= sol.t_ssp_s <= cfg.t_ssp_max_s + 1e-9
    assert sol.tau == pytest.approx(np.exp(OMEGA * sol.t_ssp_s), rel=1e-12)


def _random_instance(rng):
    t = rng.uniform(0.0, 0.4)
    xi = _undisturbed_cp(t) + rng.normal(0.0, 0.03, 2)
    step_nom = STEP_NOM + rng.normal(0.0, 0.02, 2)
    b_nom = _b_nom() + rng.normal(0.0, 0.01, 2)
    return xi, t, step_nom, b_nom


@pytest.mark.parametrize(
    "cfg",
    [SteppingConfig.proposed(), SteppingConfig.khadiv_baseline(), SteppingConfig.authors_code()],
    ids=["proposed", "khadiv", "authors_code"],
)
def test_solution_satisfies_eq7_and_matches_qpsolvers_on_50_instances(cfg) -> None:
    rng = np.random.default_rng(7)
    qp = SteppingQp(cfg, OMEGA)
    n_found = 0
    w = np.array([cfg.w_step, cfg.w_step, cfg.w_tau, cfg.w_offset, cfg.w_offset])
    while n_found < 50:
        xi, t, step_nom, b_nom = _random_instance(rng)
        sol = _solve(qp, xi, t, step_nom, b_nom, cfg)
        alpha = (xi - SUPPORT) * np.exp(-OMEGA * t)
        lb, ub = box_around(step_nom, cfg.step_half_width_xy_m)
        b_lb, b_ub = box_around(b_nom, cfg.offset_half_width_xy_m)
        x_ref = qpsolvers.solve_qp(
            np.diag(w),
            -w * np.r_[step_nom, np.exp(OMEGA * T_NOM), b_nom],
            A=np.array([[1.0, 0, -alpha[0], 1, 0], [0, 1.0, -alpha[1], 0, 1]]),
            b=SUPPORT,
            lb=np.r_[lb, np.exp(OMEGA * max(cfg.t_ssp_min_s, t)), b_lb],
            ub=np.r_[ub, np.exp(OMEGA * cfg.t_ssp_max_s), b_ub],
            solver="piqp",
            eps_abs=1e-11,
            eps_rel=0.0,
        )
        if x_ref is None:  # infeasible for both: the fallback is tested separately
            assert not sol.found
            continue
        assert sol.found, sol.status
        _check_constraints(sol, xi, t, step_nom, b_nom, cfg)
        np.testing.assert_allclose(sol.step_xy, x_ref[0:2], atol=1e-6)
        np.testing.assert_allclose(sol.tau, x_ref[2], atol=1e-6)
        np.testing.assert_allclose(sol.offset_xy, x_ref[3:5], atol=1e-6)
        n_found += 1


def test_backward_push_moves_the_step_backward_and_changes_the_timing() -> None:
    t = 0.18  # 70 % of the SSP left
    xi = _undisturbed_cp(t) + np.array([-0.08, 0.0])
    qp = SteppingQp(omega_per_s=OMEGA)
    # Proposed weights: the CP-MPC already moved the nominal step back (F_nom = F_ref + dF1),
    # the QP follows it and mainly adapts the timing.
    step_nom = STEP_NOM + np.array([-0.10, 0.0])
    sol = _solve(qp, xi, t, step_nom=step_nom)
    assert sol.found, sol.status
    assert sol.step_xy[0] < -0.06
    assert abs(sol.t_ssp_s - T_NOM) > 0.01
    # Khadiv's weights with the planned step as nominal: the step itself moves back.
    cfg = SteppingConfig.khadiv_baseline()
    sol_k = _solve(SteppingQp(cfg, OMEGA), xi, t, cfg=cfg)
    assert sol_k.found, sol_k.status
    assert sol_k.step_xy[0] < -0.05


def test_landing_time_is_never_in_the_past() -> None:
    t = 0.6  # already beyond t_ssp_min_s
    qp = SteppingQp(omega_per_s=OMEGA)
    sol = _solve(qp, _undisturbed_cp(0.5) + np.array([0.05, 0.0]), t)
    assert sol.found and sol.t_ssp_s >= t - 1e-9


def test_infeasible_input_returns_the_nominal_fallback() -> None:
    qp = SteppingQp(omega_per_s=OMEGA)
    # CP far outside: no step in the +-5 cm box with b within +-10 cm can capture it
    sol = _solve(qp, _undisturbed_cp(0.3) + np.array([-0.6, 0.0]), 0.3)
    assert not sol.found
    np.testing.assert_array_equal(sol.step_xy, STEP_NOM)
    assert sol.t_ssp_s == T_NOM and sol.tau == pytest.approx(np.exp(OMEGA * T_NOM))
    assert np.all(np.isfinite(sol.offset_xy))
    # and the workspace still solves the next, feasible instance
    assert _solve(qp, _undisturbed_cp(0.3), 0.3).found


def test_time_beyond_max_ssp_and_nan_input_fall_back_without_nan() -> None:
    qp = SteppingQp(omega_per_s=OMEGA)
    late = _solve(qp, _undisturbed_cp(0.5), 0.8)
    assert not late.found and "empty bounds" in late.status
    nan = _solve(qp, np.array([np.nan, 0.0]), 0.2)
    assert not nan.found and nan.status == "non-finite input"
    for sol in (late, nan):
        assert np.all(np.isfinite(sol.step_xy)) and np.all(np.isfinite(sol.offset_xy))
        assert np.isfinite(sol.t_ssp_s) and np.isfinite(sol.tau)


def test_wrong_shape_raises() -> None:
    qp = SteppingQp(omega_per_s=OMEGA)
    lb, ub = box_around(STEP_NOM, (0.05, 0.03))
    with pytest.raises(ValueError, match="must be \\(2,\\) each"):
        qp.solve(np.zeros(3), SUPPORT, 0.1, STEP_NOM, T_NOM, _b_nom(), lb, ub, lb, ub)


def test_config_presets_and_validation() -> None:
    assert (SteppingConfig().w_step, SteppingConfig().w_tau) == (500.0, 1.0)
    k = SteppingConfig.khadiv_baseline()
    assert (k.w_step, k.w_tau, k.w_offset) == (1.0, 5.0, 1000.0)
    a = SteppingConfig.authors_code()
    assert (a.w_step, a.w_offset) == (200.0, 2000.0)
    with pytest.raises(ValueError, match=r"\[0.8, 0.5\]"):
        SteppingConfig(t_ssp_min_s=0.8, t_ssp_max_s=0.5)


def test_benchmark_reports_percentiles() -> None:
    stats = benchmark_stepping(50)
    assert stats["found_fraction"] > 0.8
    assert 0.0 < stats["p50_us"] <= stats["p99_us"] < 1e6
