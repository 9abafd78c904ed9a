"""The compiled parts of an MPC solve (controller/cp_mpc.py) against the numpy they replaced,
on random instances shaped as the balance stage builds them: the gradient and the solution's
read-out bit for bit (their matrix products are the same BLAS calls), the checks with the
same verdicts. A whole solve is then the old one bit for bit; the walks' trajectories are
pinned elsewhere (tests/test_walking.py, the fork and what-if tests)."""

from __future__ import annotations

import numpy as np
import pytest

from controller.cp_mpc import (
    INCONSISTENT_BOUNDS,
    N_STEPS,
    NON_FINITE_INPUT,
    PREPARED,
    CpMpc,
    CpMpcConfig,
    cp_mpc_gradient,
    cp_mpc_gradient_into_compiled,
    mpc_finish_compiled,
    mpc_prepare,
    mpc_prepare_compiled,
    selection_matrix,
)


def _instance(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    """A horizon of 0.9 s steps (0.6 s SSP) at a random phase, a CP anywhere near the feet."""
    k = np.arange(n)
    shift = int(rng.integers(0, 45))
    ssp = ((k + shift) % 45 >= 8) & ((k + shift) % 45 < 38)
    steps = (k + shift) // 45
    half = np.array([0.10, 0.07])
    ref = rng.normal(0.0, 0.1, (n, 2))
    return {
        "s_f": selection_matrix(steps, ssp, int(steps[0]), 0, 100),
        "xi0": rng.normal(0.0, 0.2, 2),
        "xi_ref": rng.normal(0.0, 0.1, (n + 1, 2)),
        "lb": ref - half,
        "ub": ref + half,
        "prev": rng.normal(0.0, 0.05, 2),
        "df_lb": -np.abs(rng.normal(0.1, 0.05, (N_STEPS, 2))),
        "df_ub": np.abs(rng.normal(0.1, 0.05, (N_STEPS, 2))),
    }


@pytest.mark.parametrize("use_df", [True, False])
def test_compiled_gradient_is_numpys_bit_for_bit(use_df):
    cfg = CpMpcConfig(use_footstep_variables=use_df)
    mpc = CpMpc(cfg)
    rng = np.random.default_rng(11)
    for _ in range(200):
        x = _instance(rng, cfg.n_samples)
        ref = cp_mpc_gradient(cfg, mpc.model, x["s_f"], x["xi0"], x["xi_ref"], x["prev"])
        got = np.full((cfg.n_vars, 2), np.nan, order="F")
        m = mpc.model
        cp_mpc_gradient_into_compiled(
            m.phi, m.gamma_t_wxi, 2.0 * m.w_p[0], x["s_f"], x["xi0"], x["xi_ref"], x["prev"],
            use_df, got,
        )  # fmt: skip
        assert np.array_equal(got, ref)
        assert np.array_equal(mpc._gradient(x["s_f"], x["xi0"], x["xi_ref"], x["prev"]), ref)


def test_solution_read_out_is_numpys_bit_for_bit():
    """P = r + S_f dF, dF, and the predicted CP phi xi0 + gamma P, as `_solve_qp` formed them
    with numpy before; not finite where they are not."""
    cfg = CpMpcConfig()
    mpc = CpMpc(cfg)
    rng = np.random.default_rng(12)
    n = cfg.n_samples
    for _ in range(200):
        x = _instance(rng, n)
        z = np.asfortranarray(rng.normal(0.0, 0.1, (cfg.n_vars, 2)))
        zmp_ref = z[:n] + x["s_f"] @ z[n:]
        cp_ref = np.empty((n + 1, 2))
        cp_ref[0] = x["xi0"]
        cp_ref[1:] = mpc.model.phi[:, None] * x["xi0"][None, :] + mpc.model.gamma @ zmp_ref
        zmp, df, cp = np.empty((n, 2)), np.empty((2, 2)), np.empty((n + 1, 2))
        finite = mpc_finish_compiled(
            z, x["s_f"], mpc.model.phi, mpc.model.gamma, x["xi0"], True, zmp, df, cp
        )
        assert finite
        assert np.array_equal(zmp, zmp_ref) and np.array_equal(cp, cp_ref)
        assert np.array_equal(df, z[n:])
    z[n + 1, 0] = np.inf
    assert not mpc_finish_compiled(
        z, x["s_f"], mpc.model.phi, mpc.model.gamma, x["xi0"], True, zmp, df, cp
    )


def _numpy_verdict(x: dict[str, np.ndarray]) -> tuple[int, np.ndarray, np.ndarray]:
    """What `DenseBoxMpc.solve` decided with numpy before `mpc_prepare` (footstep variables)."""
    df_lb, df_ub = x["df_lb"].copy(), x["df_ub"].copy()
    inactive = ~x["s_f"].any(axis=0)
    df_lb[inactive], df_ub[inactive] = -1.0, 1.0
    z_lb, z_ub = np.vstack([x["lb"], df_lb]), np.vstack([x["ub"], df_ub])
    data_ok = np.isfinite(x["xi0"].sum() + x["xi_ref"].sum() + x["s_f"].sum() + x["prev"].sum())
    if not data_ok or np.isnan(z_lb).any() or np.isnan(z_ub).any():
        return NON_FINITE_INPUT, z_lb, z_ub
    return (PREPARED if (z_lb <= z_ub).all() else INCONSISTENT_BOUNDS), z_lb, z_ub


@pytest.mark.parametrize("kernel", [mpc_prepare, mpc_prepare_compiled])
def test_prepare_gives_the_old_bounds_and_verdicts(kernel):
    """Clean instances, one with a step outside the horizon (its ΔF gets ±1 m), and each kind
    of bad input: NaN / inf in the data, NaN in a bound, ±inf bounds (allowed), crossed
    bounds."""
    cfg = CpMpcConfig()
    rng = np.random.default_rng(13)
    cases = []
    for i in range(40):
        x = _instance(rng, cfg.n_samples)
        if i % 8 == 1:
            x["s_f"][:, 1] = 0.0  # the step after next is beyond the horizon
        elif i % 8 == 2:
            x["xi_ref"][5, 1] = np.nan
        elif i % 8 == 3:
            x["xi0"][0] = np.inf
        elif i % 8 == 4:
            x["ub"][7, 0] = np.nan
        elif i % 8 == 5:
            x["lb"][3, 1], x["ub"][3, 1] = -np.inf, np.inf
        elif i % 8 == 6:
            x["df_lb"][0, 0] = x["df_ub"][0, 0] + 0.01
        elif i % 8 == 7:
            x["s_f"][4, 0] = np.nan
        cases.append(x)
    verdicts = set()
    for x in cases:
        want, want_lb, want_ub = _numpy_verdict(x)
        z_lb = np.full((cfg.n_vars, 2), np.nan, order="F")
        z_ub = np.full((cfg.n_vars, 2), np.nan, order="F")
        got = kernel(
            x["lb"], x["ub"], x["s_f"], x["df_lb"], x["df_ub"], x["xi0"], x["xi_ref"],
            x["prev"], True, z_lb, z_ub,
        )  # fmt: skip
        assert got == want
        verdicts.add(got)
        if got != NON_FINITE_INPUT:
            assert np.array_equal(z_lb, want_lb) and np.array_equal(z_ub, want_ub)
    assert verdicts == {PREPARED, NON_FINITE_INPUT, INCONSISTENT_BOUNDS}


def test_a_solve_reports_bad_input_by_name():
    """Through `solve`: the verdicts become the fallback's status, the plan stays finite."""
    mpc = CpMpc()
    n = mpc.cp_config.n_samples
    x = _instance(np.random.default_rng(14), n)
    args = [x[k] for k in ("xi0", "xi_ref", "lb", "ub", "s_f", "prev", "df_lb", "df_ub")]
    assert mpc.solve(*args).found
    args[1] = args[1].copy()
    args[1][3, 0] = np.nan
    bad = mpc.solve(*args)
    assert (bad.found, bad.status) == (False, "non-finite input")
    assert np.isfinite(bad.zmp_xy).all() and np.isfinite(bad.cp_pred_xy).all()
    args[1] = x["xi_ref"]
    args[2] = x["ub"] + 0.01  # lower above upper everywhere
    crossed = mpc.solve(*args)
    assert (crossed.found, crossed.status) == (False, "inconsistent bounds (lower > upper)")
