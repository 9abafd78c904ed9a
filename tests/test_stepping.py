"""Stepping QP of eq. 7: constraints, agreement with qpsolvers, push response, fallback.

The closed form (default backend) is checked against the piqp backend, against qpsolvers'
piqp run to tight tolerances, and against the KKT conditions of eq. 7, on random instances
drawn to hit every regime.
"""

from __future__ import annotations

import copy
import pickle
from collections import Counter

import numpy as np
import pytest
import qpsolvers

from controller import stepping
from controller.lipm import cp_end_of_step, natural_frequency
from controller.stepping import (
    STATUS_INFEASIBLE,
    SteppingConfig,
    SteppingQp,
    SteppingSolution,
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


@pytest.mark.parametrize("backend", ["closed_form", "piqp"])
def test_undisturbed_cp_keeps_the_nominal_step_and_time(backend) -> None:
    qp = SteppingQp(omega_per_s=OMEGA, backend=backend)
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


@pytest.mark.parametrize("backend", ["closed_form", "piqp"])
@pytest.mark.parametrize(
    "cfg",
    [SteppingConfig.proposed(), SteppingConfig.khadiv_baseline(), SteppingConfig.authors_code()],
    ids=["proposed", "khadiv", "authors_code"],
)
def test_solution_satisfies_eq7_and_matches_qpsolvers_on_50_instances(cfg, backend) -> None:
    rng = np.random.default_rng(7)
    qp = SteppingQp(cfg, OMEGA, backend=backend)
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


@pytest.mark.parametrize("backend", ["closed_form", "piqp"])
def test_infeasible_input_returns_the_nominal_fallback(backend) -> None:
    qp = SteppingQp(omega_per_s=OMEGA, backend=backend)
    # CP far outside: no step in the +-5 cm box with b within +-10 cm can capture it
    sol = _solve(qp, _undisturbed_cp(0.3) + np.array([-0.6, 0.0]), 0.3)
    assert not sol.found
    np.testing.assert_array_equal(sol.step_xy, STEP_NOM)
    assert sol.t_ssp_s == T_NOM and sol.tau == pytest.approx(np.exp(OMEGA * T_NOM))
    assert np.all(np.isfinite(sol.offset_xy))
    # and the workspace still solves the next, feasible instance
    assert _solve(qp, _undisturbed_cp(0.3), 0.3).found


@pytest.mark.parametrize("backend", ["closed_form", "piqp"])
def test_time_beyond_max_ssp_and_nan_input_fall_back_without_nan(backend) -> None:
    qp = SteppingQp(omega_per_s=OMEGA, backend=backend)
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


@pytest.mark.parametrize("backend", ["closed_form", "piqp"])
def test_benchmark_reports_percentiles(backend) -> None:
    stats = benchmark_stepping(50, backend=backend)
    assert stats["found_fraction"] > 0.8
    assert 0.0 < stats["p50_us"] <= stats["p99_us"] < 1e6


# --- closed form vs piqp vs qpsolvers on random instances that hit every regime -------------


def _random_case(rng) -> tuple[SteppingConfig, tuple]:
    """Weights, T bounds, CP, nominals and boxes drawn so that every regime of eq. 7 occurs.

    a = 0 and a ~ 0 (CP on or next to the support foot), zero-width and (half-)infinite boxes,
    T_nom outside the T bounds (tau on a bound), and boxes too small to be feasible.
    """

    def log_uniform(lo, hi, n=None):
        return np.exp(rng.uniform(np.log(lo), np.log(hi), n))

    cfg = SteppingConfig(
        w_step=float(log_uniform(1.0, 3000.0)),
        w_tau=float(log_uniform(0.2, 10.0)),
        w_offset=float(log_uniform(1.0, 3000.0)),
        t_ssp_min_s=float(rng.uniform(0.3, 0.5)),
        t_ssp_max_s=float(rng.uniform(0.6, 0.9)),
    )
    u0 = np.array([rng.normal(0.0, 0.05), rng.choice([-1.0, 1.0]) * 0.1225])
    t = float(rng.uniform(0.0, 0.95 * cfg.t_ssp_max_s))
    t_nom = float(rng.uniform(0.2, 1.0))
    d = rng.normal(0.0, rng.choice([0.01, 0.05, 0.2]), 2)
    for i in range(2):
        r = rng.uniform()
        if r < 0.1:
            d[i] = 0.0
        elif r < 0.15:
            d[i] = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-15, -9)
    c_nom = d * np.exp(OMEGA * (t_nom - t)) + u0  # the touch-down CP at T_nom
    b_nom = rng.normal(0.0, 0.05, 2)
    u_nom = c_nom - b_nom + rng.normal(0.0, rng.choice([0.01, 0.05, 0.2]), 2)

    def box(center):
        half = log_uniform(0.003, 0.3, 2)
        mid = center + rng.normal(0.0, 0.5, 2) * half
        lb, ub = mid - half, mid + half
        for i in range(2):
            r = rng.uniform()
            if r < 0.04:
                lb[i] = ub[i] = mid[i]
            elif r < 0.1:
                lb[i] = -np.inf
            elif r < 0.16:
                ub[i] = np.inf
            elif r < 0.19:
                lb[i], ub[i] = -np.inf, np.inf
        return lb, ub

    s_lb, s_ub = box(u_nom)
    o_lb, o_ub = box(b_nom)
    return cfg, (u0 + d, u0, t, u_nom, t_nom, b_nom, s_lb, s_ub, o_lb, o_ub)


def _qp_matrices(cfg: SteppingConfig, args: tuple) -> dict:
    """Eq. 7 as qpsolvers' (P, q, A, b, lb, ub), written out independently of the module."""
    xi, u0, t, u_nom, t_nom, b_nom, s_lb, s_ub, o_lb, o_ub = args
    w = np.array([cfg.w_step, cfg.w_step, cfg.w_tau, cfg.w_offset, cfg.w_offset])
    a = (xi - u0) * np.exp(-OMEGA * t)
    return dict(
        P=np.diag(w),
        q=-w * np.r_[u_nom, np.exp(OMEGA * t_nom), b_nom],
        A=np.array([[1.0, 0.0, -a[0], 1.0, 0.0], [0.0, 1.0, -a[1], 0.0, 1.0]]),
        b=u0,
        lb=np.r_[s_lb, np.exp(OMEGA * max(cfg.t_ssp_min_s, t)), o_lb],
        ub=np.r_[s_ub, np.exp(OMEGA * cfg.t_ssp_max_s), o_ub],
    )


def _kkt_violation(sol: SteppingSolution, cfg: SteppingConfig, args: tuple) -> float:
    """Largest violation of eq. 7's KKT conditions at sol (residual in m, prices in w m).

    Stationarity w_j (x_j - x_nom_j) - (A^T lambda)_j = mu_lb_j - mu_ub_j with mu >= 0 only
    on active bounds. Per axis, U and b each bound the price lambda (equal to
    w (x - x_nom) if free, <= it on a lower bound, >= on an upper one); tau then needs
    w_tau (tau - tau_nom) + sum a lambda = 0 (free), >= 0 (on its lower), <= 0 (upper) for
    some lambda in those intervals. Strong convexity: a KKT point is the unique optimum.
    """
    m = _qp_matrices(cfg, args)
    x = np.r_[sol.step_xy, sol.tau, sol.offset_xy]
    w, x_nom = np.diag(m["P"]), -m["q"] / np.diag(m["P"])
    a = -m["A"][:, 2]
    violations = [np.max(np.abs(m["A"] @ x - m["b"]))]
    violations.append(max(0.0, np.max(m["lb"] - x), np.max(x - m["ub"])))
    tol = 1e-9  # active-bound detection [m] / [-]
    at_lb, at_ub = x - m["lb"] <= tol, m["ub"] - x <= tol
    grad = w * (x - x_nom)
    lam_lo, lam_hi = np.full(2, -np.inf), np.full(2, np.inf)
    for j_u, j_b, axis in ((0, 3, 0), (1, 4, 1)):
        for j in (j_u, j_b):
            if not at_ub[j]:
                lam_hi[axis] = min(lam_hi[axis], grad[j])
            if not at_lb[j]:
                lam_lo[axis] = max(lam_lo[axis], grad[j])
    violations.append(max(0.0, np.max(lam_lo - lam_hi)))
    lam_lo, lam_hi = np.minimum(lam_lo, lam_hi), np.maximum(lam_lo, lam_hi)
    with np.errstate(invalid="ignore"):  # a = 0 times an unbounded price: no contribution
        ends = np.nan_to_num(np.stack([a * lam_lo, a * lam_hi]), nan=0.0)
    h_lo = grad[2] + np.sum(ends.min(axis=0))
    h_hi = grad[2] + np.sum(ends.max(axis=0))
    if not at_lb[2]:
        violations.append(max(h_lo, 0.0))
    if not at_ub[2]:
        violations.append(max(-h_hi, 0.0))
    return float(max(violations))


def _regimes(sol: SteppingSolution, cfg: SteppingConfig, args: tuple) -> set[str]:
    """Which bounds are active at sol, for the coverage check."""
    m = _qp_matrices(cfg, args)
    x = np.r_[sol.step_xy, sol.tau, sol.offset_xy]
    active = (np.abs(x - m["lb"]) <= 1e-9) | (np.abs(m["ub"] - x) <= 1e-9)
    a = -m["A"][:, 2]
    names = set()
    names |= {"U on a bound"} if active[[0, 1]].any() else set()
    names |= {"b on a bound"} if active[[3, 4]].any() else set()
    names |= {"U and b on bounds (one axis)"} if (active[[0, 1]] & active[[3, 4]]).any() else set()
    names |= {"U and b free (one axis)"} if (~active[[0, 1]] & ~active[[3, 4]]).any() else set()
    names.add(
        "tau on its lower bound"
        if active[2] and x[2] < 0.5 * (m["lb"][2] + m["ub"][2])
        else "tau on its upper bound"
        if active[2]
        else "tau interior"
    )
    names |= {"a = 0"} if (a == 0.0).any() else set()
    names |= {"0 < |a| < 1e-8"} if ((a != 0.0) & (np.abs(a) < 1e-8)).any() else set()
    names |= {"infinite bound"} if np.isinf(np.r_[m["lb"], m["ub"]]).any() else set()
    return names


def test_closed_form_matches_piqp_qpsolvers_and_kkt_on_3000_random_instances(monkeypatch) -> None:
    """Both routes of the closed form (Newton confirmed, breakpoint walk) on every instance."""
    walk = stepping._tau_by_breakpoints
    n_walks = [0]

    def counted_walk(*args):
        n_walks[0] += 1
        return walk(*args)

    rng = np.random.default_rng(2026)
    n_cases = 3000
    coverage: Counter[str] = Counter()
    dev_piqp, dev_ref, dev_routes, worst_kkt = 0.0, 0.0, 0.0, 0.0
    piqp_unconverged = 0
    for _ in range(n_cases):
        cfg, args = _random_case(rng)
        qp = SteppingQp(cfg, OMEGA)
        # The Python closed form (the compiled one cannot be patched): its two routes.
        with monkeypatch.context() as patch:
            patch.setattr(qp, "_closed_form", stepping._closed_form)
            patch.setattr(stepping, "_newton_solution", lambda *args: stepping._NO_NEWTON)
            walked = qp.solve(*args)
        with monkeypatch.context() as patch:
            patch.setattr(qp, "_closed_form", stepping._closed_form)
            patch.setattr(stepping, "_tau_by_breakpoints", counted_walk)
            walks_before = n_walks[0]
            sol = qp.solve(*args)
        assert walked.found == sol.found
        if sol.found:
            coverage["walked" if n_walks[0] > walks_before else "Newton confirmed"] += 1
            for s in (walked, sol):
                assert _kkt_violation(s, cfg, args) <= 1e-9, (cfg, args)
            dev = np.r_[sol.step_xy - walked.step_xy, sol.offset_xy - walked.offset_xy]
            dev_routes = max(dev_routes, float(np.max(np.abs(dev))), abs(sol.tau / walked.tau - 1))
        ref_backend = SteppingQp(cfg, OMEGA, backend="piqp").solve(*args)
        ref = qpsolvers.solve_problem(
            qpsolvers.Problem(**_qp_matrices(cfg, args)),
            solver="piqp",
            eps_abs=1e-12,
            eps_rel=0.0,
            eps_duality_gap_abs=1e-12,
            eps_duality_gap_rel=0.0,
            max_iter=1000,
        )
        ref_status = ref.extras["info"].status.name
        for s in (sol, ref_backend):
            assert np.all(np.isfinite(np.r_[s.step_xy, s.offset_xy, s.t_ssp_s, s.tau]))
        if not sol.found:
            assert sol.status == STATUS_INFEASIBLE
            coverage["infeasible"] += 1
            # piqp agrees whenever it converges either way
            assert not ref_backend.found
            assert ref_status != "PIQP_SOLVED"
            piqp_unconverged += ref_backend.status != "PIQP_PRIMAL_INFEASIBLE"
            continue
        kkt = _kkt_violation(sol, cfg, args)
        worst_kkt = max(worst_kkt, kkt)
        assert kkt <= 1e-9, (kkt, cfg, args)
        assert sol.tau == pytest.approx(np.exp(OMEGA * sol.t_ssp_s), rel=1e-12)
        coverage.update(_regimes(sol, cfg, args))
        x = np.r_[sol.step_xy, sol.tau, sol.offset_xy]
        scale = np.r_[1.0, 1.0, sol.tau, 1.0, 1.0]  # tau ~ 5-20: compare it relatively
        if ref.found:
            dev_ref = max(dev_ref, float(np.max(np.abs(x - ref.x) / scale)))
        if ref_backend.found:
            x_piqp = np.r_[ref_backend.step_xy, ref_backend.tau, ref_backend.offset_xy]
            dev_piqp = max(dev_piqp, float(np.max(np.abs(x - x_piqp) / scale)))
        else:  # piqp gave up (max. iterations) on a feasible instance: the KKT check stands
            assert ref_backend.status != "PIQP_PRIMAL_INFEASIBLE"
            piqp_unconverged += 1
    print(f"closed form vs piqp {dev_piqp:.1e}, vs qpsolvers {dev_ref:.1e}, KKT {worst_kkt:.1e}")
    print(f"Newton vs breakpoint walk {dev_routes:.1e}")
    assert dev_routes <= 1e-9
    print(f"piqp unconverged {piqp_unconverged}/{n_cases}; coverage {dict(coverage)}")
    assert dev_ref <= 1e-7
    assert dev_piqp <= 1e-6  # the backend's own tolerances (eps 1e-10) on low-weight cases
    assert piqp_unconverged <= 0.01 * n_cases
    for regime in (
        "Newton confirmed",
        "walked",
        "infeasible",
        "U on a bound",
        "b on a bound",
        "U and b on bounds (one axis)",
        "U and b free (one axis)",
        "tau on its lower bound",
        "tau on its upper bound",
        "tau interior",
        "a = 0",
        "0 < |a| < 1e-8",
        "infinite bound",
    ):
        assert coverage[regime] >= 30, (regime, coverage)


def test_cp_on_the_support_foot_keeps_the_nominal_time_and_splits_by_weight() -> None:
    """a = 0 on both axes: tau does not enter eq. 3, so it stays at tau_nom; U and b share
    the fixed touch-down CP u0 in inverse proportion to their weights."""
    cfg = SteppingConfig(w_step=300.0, w_tau=1.0, w_offset=600.0)
    qp = SteppingQp(cfg, OMEGA)
    u_nom, b_nom = np.array([0.05, -0.10]), np.array([0.01, 0.03])
    inf2 = np.full(2, np.inf)
    sol = qp.solve(SUPPORT, SUPPORT, 0.2, u_nom, T_NOM, b_nom, -inf2, inf2, -inf2, inf2)
    assert sol.found, sol.status
    assert sol.t_ssp_s == pytest.approx(T_NOM, abs=1e-12)
    excess = SUPPORT - u_nom - b_nom  # U moves w_b/(w_F + w_b) of it, b the rest
    np.testing.assert_allclose(sol.step_xy, u_nom + excess * 600.0 / 900.0, atol=1e-15)
    np.testing.assert_allclose(sol.offset_xy, b_nom + excess * 300.0 / 900.0, atol=1e-15)


@pytest.mark.parametrize("backend", ["closed_form", "piqp"])
def test_deepcopy_and_pickle_work_and_the_copy_solves_the_same(backend) -> None:
    xi, t = _undisturbed_cp(0.2) + np.array([0.03, -0.02]), 0.2
    qp = SteppingQp(omega_per_s=OMEGA, backend=backend)
    first = _solve(qp, xi, t)  # the piqp backend now holds a native solver
    for twin in (copy.deepcopy(qp), pickle.loads(pickle.dumps(qp))):
        again = _solve(twin, xi, t)
        assert first.found and again.found
        np.testing.assert_allclose(again.step_xy, first.step_xy, atol=1e-12)
        assert again.tau == pytest.approx(first.tau, rel=1e-12)
    assert _solve(qp, xi, t).tau == pytest.approx(first.tau, rel=1e-9)  # original still works


def test_unsolvable_numbers_fall_back_without_raising() -> None:
    qp = SteppingQp(omega_per_s=OMEGA)
    lb, ub = box_around(STEP_NOM, (0.05, 0.03))
    b_lb, b_ub = box_around(_b_nom(), (0.10, 0.10))
    xi = _undisturbed_cp(0.2)

    def solve(t=0.2, t_nom=T_NOM, s_lb=lb, s_ub=ub, o_lb=b_lb, o_ub=b_ub):
        return qp.solve(xi, SUPPORT, t, STEP_NOM, t_nom, _b_nom(), s_lb, s_ub, o_lb, o_ub)

    cases = {
        "empty bounds": [
            solve(s_lb=np.array([np.inf, lb[1]]), s_ub=np.array([np.inf, ub[1]])),
            solve(o_lb=np.array([b_lb[0], -np.inf]), o_ub=np.array([b_ub[0], -np.inf])),
            solve(s_lb=ub, s_ub=lb),
            solve(t=1e6),
        ],
        "non-finite input": [solve(o_ub=np.array([np.nan, b_ub[1]])), solve(t=np.inf)],
        "out of range": [solve(t=-1e6), solve(t_nom=1e6)],
    }
    for reason, sols in cases.items():
        for sol in sols:
            assert not sol.found and reason in sol.status
            assert np.all(np.isfinite(np.r_[sol.step_xy, sol.offset_xy, sol.t_ssp_s, sol.tau]))


def test_lists_and_numpy_scalars_are_accepted_and_bad_shapes_raise() -> None:
    qp = SteppingQp(omega_per_s=OMEGA)
    lb, ub = box_around(STEP_NOM, (0.05, 0.03))
    b_lb, b_ub = box_around(_b_nom(), (0.10, 0.10))
    xi = _undisturbed_cp(0.2) + np.array([0.02, 0.01])
    ref = qp.solve(xi, SUPPORT, 0.2, STEP_NOM, T_NOM, _b_nom(), lb, ub, b_lb, b_ub)
    as_lists = [list(v) for v in (xi, SUPPORT, STEP_NOM, _b_nom(), lb, ub, b_lb, b_ub)]
    xi_l, u0_l, un_l, bn_l, lb_l, ub_l, blb_l, bub_l = as_lists
    sol = qp.solve(xi_l, u0_l, np.float64(0.2), un_l, T_NOM, bn_l, lb_l, ub_l, blb_l, bub_l)
    assert sol.found and ref.found
    np.testing.assert_array_equal(sol.step_xy, ref.step_xy)
    assert sol.tau == ref.tau
    with pytest.raises(ValueError, match="must be \\(2,\\) each"):
        qp.solve(xi, SUPPORT, 0.2, STEP_NOM, T_NOM, _b_nom(), lb, ub, b_lb, b_ub[:, None])


def test_unknown_backend_raises() -> None:
    with pytest.raises(ValueError, match="backend"):
        SteppingQp(backend="osqp")
