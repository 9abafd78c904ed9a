"""The exact active-set solver of the MPCs' box QPs (controller/box_qp.py): optimality on its
own terms (KKT), against piqp, compiled against its Python reference, warm starts, factor
reuse, failures, and the CP-/ZMP-MPC on it against the same MPC on piqp."""

from __future__ import annotations

import numpy as np
import piqp
import pytest

from controller import box_qp
from controller.box_qp import (
    FREE,
    LOWER,
    MAX_ITER,
    NOT_POSITIVE_DEFINITE,
    SOLVED,
    UPPER,
    box_qp_solve,
    box_qp_solve_compiled,
    shifted_guess,
)
from controller.cp_mpc import CpMpc, CpMpcConfig, build_cp_mpc_qp, cp_mpc_model
from controller.zmp_mpc import ZmpMpc, ZmpMpcConfig
from tests.helpers import solve_walk, walking_instance


def _random_qp(rng: np.random.Generator, n: int, cond: float = 1e3):
    """A strictly convex box QP whose optimum has bounds active on both sides."""
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    h = q @ np.diag(np.geomspace(1.0, cond, n)) @ q.T
    h = 0.5 * (h + h.T)
    g = rng.normal(0.0, 3.0 * cond**0.5, n)
    lb = -rng.uniform(0.1, 1.0, n)
    ub = rng.uniform(0.1, 1.0, n)
    return h, g, lb, ub


def _solve(h, g, lb, ub, guess=None, kernel=box_qp_solve_compiled, max_iter=50, fac=None):
    n = h.shape[0]
    state = np.zeros(n, dtype=np.int8) if guess is None else guess.copy()
    z = np.empty(n)
    if fac is None:
        fac = (np.empty((n, n)), np.zeros(n + 1, dtype=np.int8))
    status, iters = kernel(
        np.ascontiguousarray(h), g, lb, ub, state, z, fac[0], fac[1], np.empty(n), max_iter
    )
    return status, iters, z, state


def _piqp(h, g, lb, ub):
    solver = piqp.DenseSolver()
    st = solver.settings
    st.verbose = False
    st.eps_abs, st.eps_rel = 1e-10, 0.0
    st.eps_duality_gap_abs, st.eps_duality_gap_rel = 1e-10, 0.0
    st.max_iter = 200
    solver.setup(h, g, None, None, None, None, None, lb, ub)
    assert solver.solve() == piqp.PIQP_SOLVED
    return solver.result.x.copy()


def _assert_kkt(h, g, lb, ub, z, state):
    """Feasible; free variables have zero gradient; an active one's multiplier has its sign."""
    lam = -(h @ z + g)
    scale = np.abs(g).max() + np.abs(h).max()
    assert np.all(z >= lb) and np.all(z <= ub)
    free = state == FREE
    assert np.abs(lam[free]).max(initial=0.0) <= 1e-10 * scale
    assert np.all(z[state == UPPER] == ub[state == UPPER])
    assert np.all(z[state == LOWER] == lb[state == LOWER])
    assert np.all(lam[state == UPPER] >= 0.0) and np.all(lam[state == LOWER] <= 0.0)


def test_the_solution_meets_the_kkt_conditions_and_is_piqps_optimum():
    # Well-conditioned random QPs: on ill-conditioned general ones the method can cycle
    # (cond 1e6, n = 77: 57 of 100 reach 200 iterations, measured), which is what the
    # MPCs' fallback to piqp is for; on the MPCs' own QPs it converges (tests below).
    rng = np.random.default_rng(0)
    active_counts = []
    for _ in range(40):
        n = int(rng.integers(3, 40))
        h, g, lb, ub = _random_qp(rng, n, cond=float(rng.choice([1e1, 1e2])))
        status, _, z, state = _solve(h, g, lb, ub)
        assert status == SOLVED
        _assert_kkt(h, g, lb, ub, z, state)
        active_counts.append(int((state != FREE).sum()))
        z_ref = np.clip(_piqp(h, g, lb, ub), lb, ub)

        cost, cost_ref = (0.5 * x @ h @ x + g @ x for x in (z, z_ref))
        # Exact: never above the (clipped, so feasible) interior point's cost, and equal to it.
        assert cost <= cost_ref + 1e-12 * abs(cost_ref)
        np.testing.assert_allclose(z, z_ref, atol=1e-6)
    # the instances exercise both: some bounds active, some variables free
    assert min(active_counts) >= 1 and max(active_counts) < 39


def test_the_compiled_kernel_equals_its_python_reference():
    rng = np.random.default_rng(1)
    for _ in range(10):
        n = int(rng.integers(3, 12))
        h, g, lb, ub = _random_qp(rng, n)
        guess = rng.integers(-1, 2, n).astype(np.int8)
        ref = _solve(h, g, lb, ub, guess, kernel=box_qp_solve)
        out = _solve(h, g, lb, ub, guess)
        assert ref[:2] == out[:2]
        assert out[2].tobytes() == ref[2].tobytes()  # the same IEEE operations in order
        np.testing.assert_array_equal(out[3], ref[3])


def test_a_right_guess_solves_in_one_iteration_and_a_kept_factor_gives_the_same_bits():
    rng = np.random.default_rng(2)
    h, g, lb, ub = _random_qp(rng, 30)
    cold = _solve(h, g, lb, ub)
    assert cold[0] == SOLVED and cold[1] > 1
    fac = (np.empty((30, 30)), np.zeros(31, dtype=np.int8))
    warm = _solve(h, g, lb, ub, guess=cold[3], fac=fac)  # factors this free set
    assert warm[:2] == (SOLVED, 1)
    assert fac[1][30] == 1  # the factor is kept
    again = _solve(h, g, lb, ub, guess=cold[3], fac=fac)  # reuses it
    assert again[:2] == (SOLVED, 1)
    assert warm[2].tobytes() == again[2].tobytes() == _solve(h, g, lb, ub, cold[3])[2].tobytes()


def test_a_changed_hessian_needs_an_invalidated_factor():
    rng = np.random.default_rng(3)
    h, g, lb, ub = _random_qp(rng, 10)
    fac = (np.empty((10, 10)), np.zeros(11, dtype=np.int8))
    wide = np.full(10, 1e9)
    _solve(h, g, -wide, wide, fac=fac)
    h2 = h + np.eye(10)
    # A caller that changes h must clear the flag (DenseBoxMpc instead keeps one factor slot
    # per S_f pattern, and H is a function of S_f; tested below).
    fac[1][10] = 0
    _, _, z, _ = _solve(h2, g, -wide, wide, fac=fac)
    np.testing.assert_allclose(h2 @ z, -g, atol=1e-9)


def test_zero_width_boxes_fix_their_variable_and_failures_are_reported():
    rng = np.random.default_rng(4)
    h, g, lb, ub = _random_qp(rng, 8)
    lb[2] = ub[2] = 0.3
    status, _, z, state = _solve(h, g, lb, ub)
    assert status == SOLVED and z[2] == 0.3 and state[2] == LOWER
    # one iteration cannot both find and confirm a non-trivial active set
    assert _solve(h, g, lb, ub, max_iter=1)[0] == MAX_ITER
    not_pd = -np.eye(8)
    assert _solve(not_pd, g, lb, ub)[0] == NOT_POSITIVE_DEFINITE
    nan_g = g.copy()
    nan_g[0] = np.nan
    assert _solve(h, nan_g, lb, ub)[0] == MAX_ITER


def test_infinite_bounds_are_no_bounds_even_where_the_guess_holds_a_variable_on_them():
    h = np.array([[2.0, 1.0], [1.0, 2.0]])
    g = np.array([1.0, -1.0])
    inf = np.full(2, np.inf)
    for guess in ([LOWER, FREE], [UPPER, LOWER], [LOWER, UPPER]):
        status, _, z, state = _solve(h, g, -inf, inf, np.array(guess, dtype=np.int8))
        assert status == SOLVED and np.all(state == FREE)
        np.testing.assert_allclose(h @ z, -g, atol=1e-14)
    lb = np.array([-np.inf, 0.0])  # one finite bound, active at the optimum
    status, _, z, state = _solve(h, g, lb, inf, np.array([LOWER, LOWER], dtype=np.int8))
    assert status == SOLVED
    _assert_kkt(h, g, lb, inf, z, state)


def test_shifted_guess_moves_the_horizon_one_sample_and_keeps_the_footstep_variables():
    state = np.array([1, 0, -1, 0, 1, -1], dtype=np.int8)  # 4 samples + 2 footstep variables
    np.testing.assert_array_equal(shifted_guess(state, 4), [0, -1, 0, 0, 1, -1])


def _walk_qp_cost(cfg, w, xi0, prev, sol, axis):
    qp = build_cp_mpc_qp(
        cfg, xi0, w.xi_ref, w.lb, w.ub, w.s_f, prev, w.df_lb, w.df_ub, cp_mpc_model(cfg)
    )
    n = cfg.n_samples
    z = np.concatenate([sol.zmp_xy[:n, axis] - w.s_f @ sol.df_xy[:, axis], sol.df_xy[:, axis]])
    return 0.5 * z @ qp.hessian @ z + qp.gradient[:, axis] @ z


@pytest.mark.parametrize("push_m", [0.0, 0.12, 0.3])
def test_the_cp_mpc_on_the_active_set_matches_it_on_piqp(push_m):
    """Both MPCs follow the same pushed walk; the active set's plan has a cost never above
    piqp's, and the same ZMP to the controller within piqp's tolerance."""
    exact = CpMpc(CpMpcConfig())
    ref = CpMpc(CpMpcConfig(solver="piqp"))
    rng = np.random.default_rng(7)
    statuses = set()
    for t0 in np.arange(3.75, 4.75, 0.02):
        w = walking_instance(float(t0))
        xi0 = w.xi_ref[0] + rng.normal(0.0, push_m, 2) * (t0 > 4.0)
        a, b = solve_walk(exact, w, xi0), solve_walk(ref, w, xi0)
        assert a.found and b.found
        statuses.add(a.status)
        for axis in range(2):
            ca = _walk_qp_cost(exact.cp_config, w, xi0, w.zmp_ref[0], a, axis)
            cb = _walk_qp_cost(ref.cp_config, w, xi0, w.zmp_ref[0], b, axis)
            assert ca <= cb + 1e-9 * max(1.0, abs(cb))
        # piqp stops at its tolerance: its p[0] is up to 1.5e-4 m (here, at 4.57 s: the
        # optimum is on the bound, piqp 0.15 mm inside at a cost 3e-7 higher) and its dF up to
        # 4.4 mm from the optimum (9 436 solves of pushed walks, measured); the cost decided.
        np.testing.assert_allclose(a.zmp_xy[0], b.zmp_xy[0], atol=5e-4)
        np.testing.assert_allclose(a.df_xy, b.df_xy, atol=1e-2)
    assert statuses == {box_qp.STATUS_NAMES[SOLVED]}


def test_the_zmp_mpc_on_the_active_set_matches_it_on_piqp():
    exact, ref = ZmpMpc(ZmpMpcConfig()), ZmpMpc(ZmpMpcConfig(solver="piqp"))
    rng = np.random.default_rng(8)
    for t0 in np.arange(3.75, 4.35, 0.04):
        w = walking_instance(float(t0))
        xi0 = w.xi_ref[0] + rng.normal(0.0, 0.1, 2)
        a, b = solve_walk(exact, w, xi0), solve_walk(ref, w, xi0)
        assert a.found and b.found and a.status == "ACTIVE_SET_SOLVED"
        np.testing.assert_allclose(a.zmp_xy[0], b.zmp_xy[0], atol=1e-4)


def _assert_mpc_kkt(mpc, w, xi0, sol):
    """The MPC's answer is the optimum of its own QP (rebuilt from scratch for this S_f):
    free variables at zero gradient, active ones with the multiplier's sign."""
    h = mpc._hessian(w.s_f)
    g = mpc._gradient(w.s_f, xi0, w.xi_ref, w.zmp_ref[0])
    n = mpc.config.n_samples
    for axis in range(2):
        df = sol.df_xy[:, axis]
        z = np.concatenate([sol.zmp_xy[:, axis] - w.s_f @ df, df])
        lb = np.concatenate([w.lb[:, axis], w.df_lb[:, axis]])
        ub = np.concatenate([w.ub[:, axis], w.df_ub[:, axis]])
        lam = -(h @ z + g[:, axis])
        on_lb, on_ub = z <= lb + 1e-12, z >= ub - 1e-12
        free = ~(on_lb | on_ub)
        scale = np.abs(g[:, axis]).max() + 1.0
        assert np.abs(lam[free]).max(initial=0.0) <= 1e-7 * scale, (axis, n)
        assert np.all(lam[on_ub & ~on_lb] >= -1e-7 * scale)
        assert np.all(lam[on_lb & ~on_ub] <= 1e-7 * scale)


@pytest.mark.parametrize("mpc_class", [CpMpc, ZmpMpc])
def test_each_s_f_pattern_keeps_its_own_factor(mpc_class):
    """One MPC alternating between two horizons (two S_f patterns, both axes with a CP
    error) solves each as a fresh MPC does, and each answer is its own QP's optimum: a
    factor kept for the wrong pattern costs iterations (measured: with one shared slot 5-9
    instead of 1, its first z far out of the box) or, were that z inside, a wrong answer."""
    kept = mpc_class()
    rng = np.random.default_rng(9)
    # Boxes 1 m wider: every variable free at the optimum, so a wrong factor's z would be
    # inside its bounds and nothing but the gradient could tell (the solver does not check
    # a free gradient: it trusts its factor).
    walks = [
        w._replace(lb=w.lb - 1.0, ub=w.ub + 1.0, df_lb=w.df_lb - 1.0, df_ub=w.df_ub + 1.0)
        for w in (walking_instance(4.3), walking_instance(4.9))
    ]
    assert not np.array_equal(walks[0].s_f, walks[1].s_f)
    for i in range(8):
        w = walks[i % 2]
        xi0 = w.xi_ref[0] + rng.normal(0.0, 0.01, 2)
        a = solve_walk(kept, w, xi0)
        b = solve_walk(mpc_class(), w, xi0)
        assert a.found and a.status == "ACTIVE_SET_SOLVED"
        np.testing.assert_allclose(a.zmp_xy, b.zmp_xy, rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(a.df_xy, b.df_xy, rtol=0.0, atol=1e-12)
        _assert_mpc_kkt(kept, w, xi0, a)
        # all free and guessed so: one iteration on the pattern's kept factor (a stale one
        # gives a z out of its box and several more)
        assert kept.last_iterations == (1, 1)
    assert len(kept._factors) == 2


def test_an_active_set_that_does_not_converge_falls_back_to_piqp():
    mpc = CpMpc(CpMpcConfig(active_set_max_iter=1))
    w = walking_instance(4.3)
    sol = solve_walk(mpc, w, w.xi_ref[0] + np.array([-0.25, 0.1]))  # bounds become active
    assert sol.found and sol.status == "PIQP_SOLVED"
    ref = solve_walk(CpMpc(CpMpcConfig(solver="piqp")), w, w.xi_ref[0] + np.array([-0.25, 0.1]))
    np.testing.assert_array_equal(sol.zmp_xy, ref.zmp_xy)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("solver", "qpoases", "solver='qpoases' is unknown; valid solvers: active_set, piqp"),
        ("active_set_max_iter", 0, r"active_set_max_iter=0 must be in \[1, 1000\]"),
    ],
)
def test_bad_solver_settings_are_refused_with_the_allowed_values(field, value, match):
    with pytest.raises(ValueError, match=match):
        CpMpcConfig(**{field: value})
    with pytest.raises(ValueError, match=match):
        ZmpMpcConfig(**{field: value})
