"""CP-MPC with footstep displacement variables (paper Sec. IV, eq. 4-6).

Per axis the decision variables are the ZMP samples P = p[0..N-1] and the footstep
displacements dF = [dF1, dF2] (next step, the step after). Cost (eq. 5-6)::

    sum_k  w_xi[k] (xi[k+1] - xi_ref[k+1])^2 + w_p[k] (p[k] - p[k-1])^2  +  w_f ||dF||^2

Index convention: xi[0] is the measured CP and cannot be changed by any p, so the tracking term
of stage k penalises the *predicted* xi[k+1] (the sample that p[k] drives); p[-1] is the first
ZMP of the previous solution. The ZMP rows lb <= p - S_f dF <= ub are turned into plain bounds
by the change of variable r = P - S_f dF (decision vector z = [r; dF]): a box-only QP is 2-2.5x
faster in piqp than the same QP with general rows.

Without footstep variables (``use_footstep_variables=False``) this is Krause et al. 2012's
CP-MPC: z = P, dF is identically zero.

Sign convention: p = r + S_f dF, so a positive dF1 shifts the ZMP bounds of the next step's
SSP samples (and the step itself) toward +x / +y.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
import piqp

from controller import box_qp
from controller.jit import compiled, on_warm_up
from controller.lipm import FloatArray, cp_prediction_matrices, natural_frequency

_LOG = logging.getLogger(__name__)

N_STEPS = 2  # footstep variables per axis: next step, the step after
# Hessians kept by S_f pattern (`CpMpc._hessian`): walking in place the 20 ms horizon meets
# 68 patterns in 542 solves, each (N+2)² floats (47 kB at N = 75); the oldest goes first.
HESSIAN_CACHE_SIZE = 96


MPC_SOLVERS = ("active_set", "piqp")


def check_solver_settings(solver: str, active_set_max_iter: int) -> None:
    """ValueError naming the value and what is allowed."""
    if solver not in MPC_SOLVERS:
        raise ValueError(f"solver={solver!r} is unknown; valid solvers: {', '.join(MPC_SOLVERS)}")
    if isinstance(active_set_max_iter, bool) or not isinstance(active_set_max_iter, int):
        raise ValueError(f"active_set_max_iter={active_set_max_iter!r} must be an int in [1, 1000]")
    if not 1 <= active_set_max_iter <= 1000:
        raise ValueError(f"active_set_max_iter={active_set_max_iter} must be in [1, 1000]")


@dataclass(frozen=True)
class CpMpcConfig:
    """CP-MPC parameters; weights by stage k follow the authors' TOCABI controller.

    Stage k in [0, 1): (w_xi_first, w_p_first); [1, last_start): (w_xi_mid, w_p_mid);
    [last_start, N): (w_xi_last, w_p_last) -- the heavy terminal block drives the CP home.
    """

    n_samples: int = 75
    ts_s: float = 0.02
    omega_per_s: float = natural_frequency(0.73)
    w_xi_first: float = 1.0
    w_xi_mid: float = 1.0
    w_xi_last: float = 100.0
    w_p_first: float = 0.2
    w_p_mid: float = 10.0
    w_p_last: float = 0.1
    last_start: int = 50
    w_f: float = 0.01  # 0.001 on the real robot
    use_footstep_variables: bool = True
    # piqp tolerances on the unscaled QP. eps_rel = 0 on purpose: under a large push the
    # gradient is ~1e5, and any relative tolerance then stops the solver cm away from the
    # optimum (measured: eps_rel 1e-7 -> 1.4 cm ZMP error, eps_rel 0 -> 1e-5 m).
    eps_abs: float = 1e-6
    eps_rel: float = 0.0
    max_iter: int = 60
    # "active_set": the exact warm-started active-set solver (controller/box_qp.py), as the
    # authors' qpOASES; piqp when it does not converge. "piqp": piqp's interior point only.
    solver: str = "active_set"
    active_set_max_iter: int = 30

    def __post_init__(self) -> None:
        if self.n_samples < 2:
            raise ValueError(f"n_samples={self.n_samples} must be >= 2")
        check_solver_settings(self.solver, self.active_set_max_iter)
        if not 1 <= self.last_start <= self.n_samples:
            raise ValueError(f"last_start={self.last_start} must be in [1, {self.n_samples}]")
        for name in ("ts_s", "omega_per_s", "eps_abs"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f"{name}={value!r} must be finite and > 0")
        if not 0.0 <= self.eps_rel < 1.0:
            raise ValueError(f"eps_rel={self.eps_rel!r} must be in [0, 1)")
        for name in ("w_xi_first", "w_xi_mid", "w_xi_last", "w_p_first", "w_p_mid", "w_p_last"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f"{name}={value!r} must be finite and > 0")
        if not np.isfinite(self.w_f) or self.w_f <= 0.0:
            raise ValueError(f"w_f={self.w_f!r} must be finite and > 0 (keeps the QP convex)")

    @property
    def n_vars(self) -> int:
        """Decision variables per axis: N (+ 2 footstep displacements)."""
        return self.n_samples + (N_STEPS if self.use_footstep_variables else 0)

    def stage_weights(self) -> tuple[FloatArray, FloatArray]:
        """(w_xi, w_p), each (N,): weights of stage k (w_xi applies to xi[k+1])."""
        n = self.n_samples
        w_xi = np.full(n, self.w_xi_mid)
        w_p = np.full(n, self.w_p_mid)
        w_xi[0], w_p[0] = self.w_xi_first, self.w_p_first
        w_xi[self.last_start :] = self.w_xi_last
        w_p[self.last_start :] = self.w_p_last
        return w_xi, w_p


class CpMpcModel(NamedTuple):
    """Quantities of the QP that only depend on the config (computed once).

    phi (N,), gamma (N, N): CP prediction xi[1..N] = phi xi0 + gamma P.
    w_xi, w_p (N,): stage weights. hess_p (N, N): Hessian of the cost in P (without dF).
    gamma_t_wxi (N, N): gamma^T diag(w_xi), used by the gradient.
    """

    phi: FloatArray
    gamma: FloatArray
    w_xi: FloatArray
    w_p: FloatArray
    hess_p: FloatArray
    gamma_t_wxi: FloatArray


def cp_mpc_model(config: CpMpcConfig) -> CpMpcModel:
    """Precompute the config-only parts of the CP-MPC QP."""
    n = config.n_samples
    pred = cp_prediction_matrices(config.omega_per_s, config.ts_s, n)
    w_xi, w_p = config.stage_weights()
    diff = np.eye(n) - np.eye(n, k=-1)  # (D P)[k] = p[k] - p[k-1]; p[-1] enters the gradient
    gamma_t_wxi = pred.gamma.T * w_xi[None, :]
    hess_p = 2.0 * (gamma_t_wxi @ pred.gamma + diff.T @ (w_p[:, None] * diff))
    hess_p = 0.5 * (hess_p + hess_p.T)
    return CpMpcModel(pred.phi, pred.gamma, w_xi, w_p, hess_p, gamma_t_wxi)


class CpMpcQp(NamedTuple):
    """Box-constrained QP  min 1/2 z^T H z + g_a^T z,  z_lb_a <= z <= z_ub_a, per axis a.

    hessian: (n, n), shared by x and y. gradient, z_lb, z_ub: (n, 2), column a = axis x/y.
    z = [r; dF] (n = N + 2) with r = P - S_f dF, or z = P (n = N) without footstep variables.
    """

    hessian: FloatArray
    gradient: FloatArray
    z_lb: FloatArray
    z_ub: FloatArray


def cp_mpc_hessian(config: CpMpcConfig, model: CpMpcModel, s_f: FloatArray) -> FloatArray:
    """Hessian in z = [r; dF]: T^T H_P T + 2 w_f on dF, with P = T z, T = [I, S_f]."""
    if not config.use_footstep_variables:
        return model.hess_p.copy()
    n = config.n_samples
    hp_s = model.hess_p @ s_f
    hess = np.empty((n + N_STEPS, n + N_STEPS))
    hess[:n, :n] = model.hess_p
    hess[:n, n:] = hp_s
    hess[n:, :n] = hp_s.T
    hess[n:, n:] = s_f.T @ hp_s + 2.0 * config.w_f * np.eye(N_STEPS)
    return hess


def cp_mpc_gradient(
    config: CpMpcConfig,
    model: CpMpcModel,
    s_f: FloatArray,
    xi0_xy: FloatArray,
    xi_ref_xy: FloatArray,
    zmp_prev_xy: FloatArray,
) -> FloatArray:
    """Linear term (n, 2) in z; the constant part of the cost is dropped."""
    free = model.phi[:, None] * xi0_xy[None, :] - xi_ref_xy[1:]  # (N, 2) error with P = 0
    grad_p = 2.0 * (model.gamma_t_wxi @ free)
    grad_p[0] -= 2.0 * model.w_p[0] * zmp_prev_xy
    if not config.use_footstep_variables:
        return grad_p
    return np.vstack([grad_p, s_f.T @ grad_p])


def build_cp_mpc_qp(
    config: CpMpcConfig,
    xi0_xy: FloatArray,
    xi_ref_xy: FloatArray,
    zmp_lb_xy: FloatArray,
    zmp_ub_xy: FloatArray,
    s_f: FloatArray,
    zmp_prev_xy: FloatArray,
    df_lb_xy: FloatArray,
    df_ub_xy: FloatArray,
    model: CpMpcModel | None = None,
) -> CpMpcQp:
    """Build the box-only QP of eq. 6 for both axes (argument shapes as in ``CpMpc.solve``)."""
    model = cp_mpc_model(config) if model is None else model
    hess = cp_mpc_hessian(config, model, s_f)
    grad = cp_mpc_gradient(config, model, s_f, xi0_xy, xi_ref_xy, zmp_prev_xy)
    if config.use_footstep_variables:
        z_lb = np.vstack([zmp_lb_xy, df_lb_xy])
        z_ub = np.vstack([zmp_ub_xy, df_ub_xy])
    else:
        z_lb, z_ub = np.array(zmp_lb_xy, dtype=float), np.array(zmp_ub_xy, dtype=float)
    return CpMpcQp(hess, grad, z_lb, z_ub)


def zmp_from_z(config: CpMpcConfig, s_f: FloatArray, z_xy: FloatArray) -> FloatArray:
    """ZMP samples P (N, 2) from z (n, 2): P = r + S_f dF."""
    n = config.n_samples
    if not config.use_footstep_variables:
        return np.asarray(z_xy[:n], dtype=float)
    return np.asarray(z_xy[:n] + s_f @ z_xy[n:], dtype=float)


def selection_matrix(
    sample_step_index: np.ndarray,
    sample_in_ssp: np.ndarray,
    current_step: int,
    first_adjustable_step: int,
    last_adjustable_step: int,
    min_samples: int = 1,
) -> FloatArray:
    """S_f (N, 2) of eq. 6 from each horizon sample's step index and phase.

    Column j (0: next step, 1: the step after) is 1 on the samples of step current_step+1+j
    that are in that step's SSP (its DSP samples stay on the planned feet). All zero when
    ``current_step`` is outside [first_adjustable_step, last_adjustable_step] (the first and
    last steps are not adjusted); column j is zero when its step is beyond
    last_adjustable_step + 1, or when fewer than ``min_samples`` of its samples are in the
    horizon (a step barely inside the horizon is poorly determined).
    """
    steps = np.asarray(sample_step_index)
    in_ssp = np.asarray(sample_in_ssp, dtype=bool)
    if steps.ndim != 1 or in_ssp.shape != steps.shape:
        raise ValueError(
            f"sample_step_index {steps.shape} and sample_in_ssp {in_ssp.shape} must both be (N,)"
        )
    s_f = np.zeros((steps.shape[0], N_STEPS))
    if not first_adjustable_step <= current_step <= last_adjustable_step:
        return s_f
    if steps.dtype == np.int64:  # the pattern's step indices (`sample_references`)
        # ~8 numpy calls on short arrays, run once per solve and so cold: ~16-22 µs a
        # solve in the 2 kHz loop
        selection_columns_compiled(
            steps, in_ssp, current_step, last_adjustable_step, min_samples, s_f
        )
    else:
        selection_columns(steps, in_ssp, current_step, last_adjustable_step, min_samples, s_f)
    return s_f


def selection_columns(
    steps: np.ndarray,
    in_ssp: np.ndarray,
    current_step: int,
    last_adjustable_step: int,
    min_samples: int,
    s_f: np.ndarray,
) -> None:
    """`selection_matrix`'s columns written into ``s_f`` (zeros, (N, 2)) for an adjustable
    ``current_step``; the reference of :data:`selection_columns_compiled`."""
    n = steps.shape[0]
    for j in range(N_STEPS):
        step = current_step + 1 + j
        if step > last_adjustable_step + 1:
            continue
        count = 0
        for i in range(n):
            if steps[i] == step and in_ssp[i]:
                count += 1
        if count >= min_samples:
            for i in range(n):
                if steps[i] == step and in_ssp[i]:
                    s_f[i, j] = 1.0


selection_columns_compiled = compiled(selection_columns)


@on_warm_up
def _warm_up() -> None:
    selection_matrix(np.arange(4), np.ones(4, dtype=bool), 1, 1, 3)


class MpcSolution(NamedTuple):
    """Result of one MPC solve (both axes). Never contains NaN.

    found: True when the solver reported an optimum; False means the fields hold a fallback.
    status: solver status name (e.g. "PIQP_SOLVED") or the reason of the fallback.
    zmp_xy: (N, 2) [m] ZMP samples P; row 0 goes to the ZMP controller.
    df_xy: (2, 2) [m] footstep displacements; rows = step 1/2, columns = x/y.
    cp_pred_xy: (N+1, 2) [m] predicted CP, row 0 = the measured CP.
    solve_time_s: wall time of the solve call [s].
    """

    found: bool
    status: str
    zmp_xy: FloatArray
    df_xy: FloatArray
    cp_pred_xy: FloatArray
    solve_time_s: float


# What `mpc_prepare` returns: the QP can be solved, or why not.
PREPARED, NON_FINITE_INPUT, INCONSISTENT_BOUNDS = 0, 1, 2


def mpc_prepare(
    lb: FloatArray,
    ub: FloatArray,
    sel: FloatArray,
    df_lb: FloatArray,
    df_ub: FloatArray,
    xi0: FloatArray,
    xi_ref: FloatArray,
    prev: FloatArray,
    use_df: bool,
    z_lb: FloatArray,
    z_ub: FloatArray,
) -> int:
    """`DenseBoxMpc.solve`'s checks and bounds in one pass: z's bounds (rows of ``lb`` /
    ``ub`` on r, then ``df_lb`` / ``df_ub`` on dF with ``use_df``; a ΔF whose column of S_f is
    all zero gets ±1 m, see `solve`) written into ``z_lb`` / ``z_ub`` (n_vars, 2); returns
    PREPARED, NON_FINITE_INPUT (NaN or inf in the data, NaN in a bound; ±inf bounds mean "no
    limit") or INCONSISTENT_BOUNDS (a lower bound above its upper one). The reference of
    :data:`mpc_prepare_compiled`: it replaced ~12 numpy calls (~60 µs a solve in the loop)."""
    n = lb.shape[0]
    ok = True
    for a in range(2):
        ok = ok and math.isfinite(xi0[a]) and math.isfinite(prev[a])
    for k in range(xi_ref.shape[0]):
        for a in range(2):
            ok = ok and math.isfinite(xi_ref[k, a])
    for k in range(n):
        for a in range(2):
            z_lb[k, a] = lb[k, a]
            z_ub[k, a] = ub[k, a]
    if use_df:
        for j in range(sel.shape[1]):
            active = False
            for k in range(n):
                ok = ok and math.isfinite(sel[k, j])
                active = active or sel[k, j] != 0.0
            for a in range(2):
                z_lb[n + j, a] = df_lb[j, a] if active else -1.0
                z_ub[n + j, a] = df_ub[j, a] if active else 1.0
    else:
        for j in range(sel.shape[1]):
            for k in range(n):
                ok = ok and math.isfinite(sel[k, j])
    if not ok:
        return NON_FINITE_INPUT
    consistent = True
    for k in range(z_lb.shape[0]):
        for a in range(2):
            lo, hi = z_lb[k, a], z_ub[k, a]
            if math.isnan(lo) or math.isnan(hi):
                return NON_FINITE_INPUT
            consistent = consistent and lo <= hi
    return PREPARED if consistent else INCONSISTENT_BOUNDS


mpc_prepare_compiled = compiled(mpc_prepare)


def cp_mpc_gradient_into(
    phi: FloatArray,
    gamma_t_wxi: FloatArray,
    two_w_p0: float,
    s_f: FloatArray,
    xi0: FloatArray,
    xi_ref: FloatArray,
    prev: FloatArray,
    use_df: bool,
    grad: FloatArray,
) -> None:
    """:func:`cp_mpc_gradient` written into ``grad`` (n_vars, 2), ``two_w_p0`` = 2 w_p[0]:
    the same operations in the same order, its two matrix products by ``np.dot`` (numba's
    calls the same BLAS product numpy's ``@`` does: bit for bit, tests/test_cp_mpc_kernels.py).
    The reference of :data:`cp_mpc_gradient_into_compiled`."""
    n = phi.shape[0]
    free = np.empty((n, 2))
    for k in range(n):
        for a in range(2):
            free[k, a] = phi[k] * xi0[a] - xi_ref[k + 1, a]
    grad_p = 2.0 * np.dot(gamma_t_wxi, free)
    for a in range(2):
        grad_p[0, a] -= two_w_p0 * prev[a]
    for k in range(n):
        for a in range(2):
            grad[k, a] = grad_p[k, a]
    if use_df:
        g_df = np.dot(s_f.T, grad_p)
        for j in range(g_df.shape[0]):
            for a in range(2):
                grad[n + j, a] = g_df[j, a]


cp_mpc_gradient_into_compiled = compiled(cp_mpc_gradient_into)


def mpc_finish(
    z: FloatArray,
    sel: FloatArray,
    phi: FloatArray,
    gamma: FloatArray,
    xi0: FloatArray,
    use_df: bool,
    zmp: FloatArray,
    df: FloatArray,
    cp_pred: FloatArray,
) -> bool:
    """From the solution z (n_vars, 2): the ZMP samples P = r + S_f dF (or P = z) into
    ``zmp`` (N, 2), dF into ``df`` (2, 2; zero without footstep variables), the predicted CP
    xi[0..N] = (xi0, phi xi0 + gamma P) into ``cp_pred`` (N+1, 2); False when any of them is
    not finite. The reference of :data:`mpc_finish_compiled` (`DenseBoxMpc._solve_qp`'s
    numpy did the same sums: S_f's 0/1 entries make its products exact in any order, and
    gamma P is numpy's BLAS product)."""
    n = zmp.shape[0]
    for j in range(df.shape[0]):
        for a in range(2):
            df[j, a] = z[n + j, a] if use_df else 0.0
    for k in range(n):
        for a in range(2):
            if use_df:
                zmp[k, a] = z[k, a] + (sel[k, 0] * df[0, a] + sel[k, 1] * df[1, a])
            else:
                zmp[k, a] = z[k, a]
    gz = np.dot(gamma, zmp)
    finite = True
    for a in range(2):
        cp_pred[0, a] = xi0[a]
        finite = finite and math.isfinite(df[0, a]) and math.isfinite(df[1, a])
    for k in range(n):
        for a in range(2):
            v = phi[k] * xi0[a] + gz[k, a]
            cp_pred[k + 1, a] = v
            finite = finite and math.isfinite(v)
    return finite


mpc_finish_compiled = compiled(mpc_finish)


def _check_shape(name: str, value: np.ndarray, shape: tuple[int, ...]) -> None:
    if value.shape != shape:
        raise ValueError(f"{name} has shape {value.shape}, expected {shape}")


class MpcConfigLike(Protocol):
    """What ``DenseBoxMpc`` needs from an MPC config (read-only)."""

    @property
    def n_samples(self) -> int: ...
    @property
    def use_footstep_variables(self) -> bool: ...
    @property
    def eps_abs(self) -> float: ...
    @property
    def eps_rel(self) -> float: ...
    @property
    def max_iter(self) -> int: ...
    @property
    def n_vars(self) -> int: ...
    @property
    def solver(self) -> str: ...
    @property
    def active_set_max_iter(self) -> int: ...


class DenseBoxMpc:
    """A per-axis box-only MPC QP in z = [r; dF] (P = r + S_f dF), solved per axis.

    Subclasses give the Hessian (shared by x and y, depends on S_f only) and the gradient.
    By default (``solver="active_set"``) each axis is solved exactly by the active-set method
    of controller/box_qp.py, warm started from that axis' previous active set shifted by one
    sample (the horizon moves one sample per solve): on the QPs of pushed walks (9 436 solves
    of three methods, some falling) it needs 1 iteration at the median and p90, 3 at p99, 18
    at most, and its cost is never above piqp's optimum (piqp stops at its tolerance: its ΔF
    up to 4.4 mm off, p99 1 mm; its p[0] up to 6e-5 m, p99 6e-7 m). When it does not
    converge in ``active_set_max_iter`` iterations, piqp solves that call (2 of 14 820 solves
    in 36 walks pushed with 400 N, measured).

    piqp (``solver="piqp"``, or the fallback): one native workspace for both axes, as x and
    y share the Hessian (only the gradient and the bounds change between the axes); H is
    re-sent only when S_f changes. It is an interior point with no primal warm start; what is
    reused is the workspace. Measured: two 77-variable solves take ~0.85 ms, one
    154-variable block-diagonal QP ~2 ms (dense Cholesky is cubic in size).
    """

    def __init__(self, config: MpcConfigLike, phi: FloatArray, gamma: FloatArray) -> None:
        self.config = config
        self._phi, self._gamma = phi, gamma
        self._solver: piqp.DenseSolver | None = None
        # S_f changes counted; piqp's workspace was last sent H at the count it keeps. H is
        # re-sent after every change, as before the active set (a re-sent H, even the same
        # one, is part of piqp's bits: `solver="piqp"` gives the old results bit for bit).
        self._hess_version = 0
        self._piqp_version = -1
        self._s_f: FloatArray | None = None
        self._hess_f: FloatArray | None = None
        self._last: MpcSolution | None = None
        n = config.n_vars
        # Active set of each axis' last solve (box_qp.FREE / LOWER / UPPER), the next guess.
        self._active = np.zeros((2, n), dtype=np.int8)
        self._z_axis = np.empty(n)
        self._work = np.empty(n)
        # Cholesky factors of the Hessian's free blocks, one per S_f pattern (box_qp_solve's
        # fac / fac_state), oldest out first; the current pattern's in _fac.
        self._factors: dict[bytes, tuple[FloatArray, np.ndarray]] = {}
        self._fac: tuple[FloatArray, np.ndarray] | None = None
        # The active set's iterations on x and y in the last solve (0: not run, or piqp).
        self.last_iterations = (0, 0)

    def _hessian(self, s_f: FloatArray) -> FloatArray:
        raise NotImplementedError

    def _gradient(
        self, s_f: FloatArray, xi0: FloatArray, xi_ref: FloatArray, prev: FloatArray
    ) -> FloatArray:
        raise NotImplementedError

    @property
    def last_solution(self) -> MpcSolution | None:
        """The previous result (solved or fallback), None before the first call."""
        return self._last

    def reset(self) -> None:
        """Forget the previous solution and active sets (the workspace is kept)."""
        self._last = None
        self._active[:] = box_qp.FREE

    def _new_solver(
        self, hess_f: FloatArray, grad: FloatArray, lb: FloatArray, ub: FloatArray
    ) -> piqp.DenseSolver:
        solver = piqp.DenseSolver()
        st = solver.settings
        st.verbose = False
        st.num_threads = 1  # threading only adds overhead at this size (measured)
        st.eps_abs = self.config.eps_abs
        st.eps_rel = self.config.eps_rel
        st.eps_duality_gap_abs = self.config.eps_abs
        st.eps_duality_gap_rel = self.config.eps_rel
        st.max_iter = self.config.max_iter
        solver.setup(hess_f, grad, None, None, None, None, None, lb, ub)
        return solver

    def _validate(self, *arrays: FloatArray) -> None:
        """Wrong shapes are programming errors: raise, unlike numerical failures."""
        n = self.config.n_samples
        xi0, xi_ref, zmp_lb, zmp_ub, s_f, zmp_prev, df_lb, df_ub = arrays
        _check_shape("xi0_xy", xi0, (2,))
        _check_shape("xi_ref_xy", xi_ref, (n + 1, 2))
        _check_shape("zmp_lb_xy", zmp_lb, (n, 2))
        _check_shape("zmp_ub_xy", zmp_ub, (n, 2))
        _check_shape("s_f", s_f, (n, N_STEPS))
        _check_shape("zmp_prev_xy", zmp_prev, (2,))
        _check_shape("df_lb_xy", df_lb, (N_STEPS, 2))
        _check_shape("df_ub_xy", df_ub, (N_STEPS, 2))

    def solve(
        self,
        xi0_xy: np.ndarray,
        xi_ref_xy: np.ndarray,
        zmp_lb_xy: np.ndarray,
        zmp_ub_xy: np.ndarray,
        s_f: np.ndarray,
        zmp_prev_xy: np.ndarray,
        df_lb_xy: np.ndarray,
        df_ub_xy: np.ndarray,
    ) -> MpcSolution:
        """One MPC update for both axes.

        xi0_xy (2,) [m] measured CP; xi_ref_xy (N+1, 2) [m] reference CP, row 0 = now;
        zmp_lb_xy / zmp_ub_xy (N, 2) [m] bounds on p[k] - S_f[k] dF; s_f (N, 2) selection
        matrix (see ``selection_matrix``); zmp_prev_xy (2,) [m] p[-1] for the rate term;
        df_lb_xy / df_ub_xy (2, 2) [m] bounds on dF (rows step 1/2, columns x/y).
        Raises ValueError only for wrong shapes; a failed solve returns found=False.
        """
        t0 = time.perf_counter()
        arrays = [
            np.asarray(a, dtype=float)
            for a in (xi0_xy, xi_ref_xy, zmp_lb_xy, zmp_ub_xy, s_f, zmp_prev_xy, df_lb_xy, df_ub_xy)
        ]
        self._validate(*arrays)
        xi0, xi_ref, lb, ub, sel, prev, df_lb, df_ub = arrays
        cfg = self.config
        # One compiled pass (`mpc_prepare`): the bounds on z, column-major as each axis'
        # solve reads a column, and the checks. A ΔF whose column of S_f is zero moves no ZMP
        # sample: only w_f sees it, so its optimum is 0 and its box is irrelevant -- but a
        # zero-width box there (lower == upper) makes piqp report the whole QP primal
        # infeasible: such a ΔF gets ±1 m. NaN or inf in the data, or NaN in the bounds,
        # cannot be solved (±inf bounds mean "no limit" and are allowed).
        z_lb = np.empty((cfg.n_vars, 2), order="F")
        z_ub = np.empty((cfg.n_vars, 2), order="F")
        prepared = mpc_prepare_compiled(
            lb, ub, sel, df_lb, df_ub, xi0, xi_ref, prev, cfg.use_footstep_variables, z_lb, z_ub
        )
        if prepared == NON_FINITE_INPUT:
            return self._fallback("non-finite input", t0, *arrays)
        if prepared == INCONSISTENT_BOUNDS:  # the caller's bug, not a numerical failure
            return self._fallback("inconsistent bounds (lower > upper)", t0, *arrays)
        try:
            sol = self._solve_qp(xi0, xi_ref, sel, prev, z_lb, z_ub, t0)
        except Exception as exc:  # the hot path must never raise: log and fall back
            _LOG.warning("CP-MPC solver raised %r; using fallback", exc)
            sol = None
        if sol is None or not sol.found:
            status = "solver exception" if sol is None else sol.status
            return self._fallback(status, t0, *arrays)
        self._last = sol
        return sol

    def _solve_qp(
        self,
        xi0: FloatArray,
        xi_ref: FloatArray,
        sel: FloatArray,
        prev: FloatArray,
        z_lb: FloatArray,
        z_ub: FloatArray,
        t0: float,
    ) -> MpcSolution:
        cfg = self.config
        new_hess = self._s_f is None or not np.array_equal(sel, self._s_f)
        if new_hess:
            self._hess_f = np.asfortranarray(self._hessian(sel))
            self._s_f = sel.copy()
            self._fac = None
            self._hess_version += 1
        assert self._hess_f is not None
        grad = self._gradient(sel, xi0, xi_ref, prev)
        z_lb_f = np.asfortranarray(z_lb)  # columns contiguous (`solve` built them so)
        z_ub_f = np.asfortranarray(z_ub)
        grad_f = np.asfortranarray(grad)
        z = np.empty((cfg.n_vars, 2), order="F")
        status_name = ""
        if cfg.solver == "active_set":
            status_name = self._solve_active_set(grad_f, z_lb_f, z_ub_f, z)
        if not status_name:  # piqp: chosen, or the active set did not converge
            statuses = []
            for axis in range(2):
                g, zl, zu = grad_f[:, axis], z_lb_f[:, axis], z_ub_f[:, axis]
                if self._solver is None:
                    self._solver = self._new_solver(self._hess_f, g, zl, zu)
                    self._piqp_version = self._hess_version
                elif self._piqp_version != self._hess_version:
                    self._solver.update(P=self._hess_f, c=g, x_l=zl, x_u=zu)
                    self._piqp_version = self._hess_version
                else:
                    self._solver.update(c=g, x_l=zl, x_u=zu)
                statuses.append(self._solver.solve())
                z[:, axis] = self._solver.result.x
            bad = [s for s in statuses if s != piqp.PIQP_SOLVED]
            status_name = (bad[0] if bad else statuses[0]).name
            ok = not bad
        else:
            ok = True
        n = cfg.n_samples
        zmp, df, cp_pred = np.empty((n, 2)), np.empty((N_STEPS, 2)), np.empty((n + 1, 2))
        finite = mpc_finish_compiled(
            z, sel, self._phi, self._gamma, xi0, cfg.use_footstep_variables, zmp, df, cp_pred
        )
        if ok and not finite:
            ok, status_name = False, "non-finite solution"
        return MpcSolution(ok, status_name, zmp, df, cp_pred, time.perf_counter() - t0)

    def _solve_active_set(
        self, grad_f: FloatArray, z_lb_f: FloatArray, z_ub_f: FloatArray, z: FloatArray
    ) -> str:
        """Both axes by the active-set method into ``z`` (n, 2): its status name, or "" when
        an axis did not converge (piqp then solves both; the guesses are forgotten)."""
        assert self._hess_f is not None
        hess_c = self._hess_f.T  # symmetric: the transpose of the column-major H is H, C order
        n_samples = self.config.n_samples
        z_axis, work, cap = self._z_axis, self._work, self.config.active_set_max_iter
        if self._fac is None:
            self._fac = self._factor_slot()
        fac, fac_state = self._fac
        iterations = [0, 0]
        self.last_iterations = (0, 0)
        for axis in range(2):
            guess = box_qp.shifted_guess(self._active[axis], n_samples)
            status, iterations[axis] = box_qp.box_qp_solve_compiled(
                hess_c,
                grad_f[:, axis],
                z_lb_f[:, axis],
                z_ub_f[:, axis],
                guess,
                z_axis,
                fac,
                fac_state,
                work,
                cap,
            )
            if status != box_qp.SOLVED:
                self._active[:] = box_qp.FREE
                _LOG.debug("active set: %s on axis %d", box_qp.STATUS_NAMES[status], axis)
                return ""
            self._active[axis] = guess
            z[:, axis] = z_axis
        self.last_iterations = (iterations[0], iterations[1])
        return box_qp.STATUS_NAMES[box_qp.SOLVED]

    def _factor_slot(self) -> tuple[FloatArray, np.ndarray]:
        """The factorisation kept for the current S_f pattern (a new, invalid one for a
        pattern not seen among the last HESSIAN_CACHE_SIZE)."""
        assert self._s_f is not None
        # Without footstep variables H does not depend on S_f: one slot.
        key = self._s_f.tobytes() if self.config.use_footstep_variables else b""
        slot = self._factors.get(key)
        if slot is None:
            n = self.config.n_vars
            slot = (np.empty((n, n)), np.zeros(n + 1, dtype=np.int8))
            if len(self._factors) >= HESSIAN_CACHE_SIZE:
                del self._factors[next(iter(self._factors))]
            self._factors[key] = slot
        return slot

    def _predict(self, xi0: FloatArray, zmp: FloatArray) -> FloatArray:
        """xi[0..N] (N+1, 2) by the stacked model (a Python loop over eq. 4 costs ~0.4 ms)."""
        out = np.empty((self.config.n_samples + 1, 2))
        out[0] = xi0
        out[1:] = self._phi[:, None] * xi0[None, :] + self._gamma @ zmp
        return out

    def _fallback(self, reason: str, t0: float, *arrays: FloatArray) -> MpcSolution:
        """Finite stand-in: the previous ZMP plan shifted by one sample, or the middle of the
        bounds, clipped to the bounds with dF = 0 (clipped to its own bounds)."""
        xi0, _, lb, ub, sel, _, df_lb, df_ub = arrays
        cfg = self.config
        df = np.clip(np.zeros((N_STEPS, 2)), np.nan_to_num(df_lb), np.nan_to_num(df_ub))
        df = df if cfg.use_footstep_variables else np.zeros((N_STEPS, 2))
        lo = np.nan_to_num(lb, nan=0.0, posinf=1e3, neginf=-1e3)
        hi = np.nan_to_num(ub, nan=0.0, posinf=1e3, neginf=-1e3)
        if self._last is not None:
            zmp = np.vstack([self._last.zmp_xy[1:], self._last.zmp_xy[-1:]])
        else:
            zmp = 0.5 * (lo + hi)
        shift = np.nan_to_num(sel) @ df
        zmp = np.minimum(np.maximum(zmp, lo + shift), hi + shift)  # an empty box yields hi
        zmp = np.nan_to_num(zmp)
        xi0_safe = np.where(np.isfinite(xi0), xi0, zmp[0])
        cp_pred = np.nan_to_num(self._predict(xi0_safe, zmp))
        _LOG.debug("CP-MPC fallback: %s", reason)
        sol = MpcSolution(False, reason, zmp, df, cp_pred, time.perf_counter() - t0)
        self._last = sol
        return sol


class CpMpc(DenseBoxMpc):
    """The CP-MPC of eq. 6 (or Krause et al. 2012's without footstep variables)."""

    def __init__(self, config: CpMpcConfig | None = None) -> None:
        self.cp_config = config if config is not None else CpMpcConfig()
        self.model = cp_mpc_model(self.cp_config)
        super().__init__(self.cp_config, self.model.phi, self.model.gamma)
        self._hess_by_s_f: dict[bytes, FloatArray] = {}
        self._two_w_p0 = float(2.0 * self.model.w_p[0])  # as cp_mpc_gradient forms it

    def _hessian(self, s_f: FloatArray) -> FloatArray:
        """The Hessian for ``s_f`` (read only), column-major as piqp takes it, from the cache
        when this S_f was seen: it depends on S_f alone, and the horizon's S_f changes on
        most solves while walking (256 of 300) but cycles through few patterns. A rebuild
        cost ~25 µs of cold numpy plus its Fortran copy."""
        # float64 (N, 2): `solve` checked the shape and dtype. Without footstep variables H
        # is the same for every S_f: one entry.
        key = s_f.tobytes() if self.cp_config.use_footstep_variables else b""
        hess = self._hess_by_s_f.get(key)
        if hess is None:
            hess = np.asfortranarray(cp_mpc_hessian(self.cp_config, self.model, s_f))
            if len(self._hess_by_s_f) >= HESSIAN_CACHE_SIZE:
                del self._hess_by_s_f[next(iter(self._hess_by_s_f))]
            self._hess_by_s_f[key] = hess
        return hess

    def _gradient(
        self, s_f: FloatArray, xi0: FloatArray, xi_ref: FloatArray, prev: FloatArray
    ) -> FloatArray:
        """:func:`cp_mpc_gradient`, compiled (`cp_mpc_gradient_into`: bit for bit; numpy's ten
        calls cost ~40 µs a solve in the loop), column-major."""
        cfg, m = self.cp_config, self.model
        grad = np.empty((cfg.n_vars, 2), order="F")
        cp_mpc_gradient_into_compiled(
            m.phi,
            m.gamma_t_wxi,
            self._two_w_p0,
            s_f,
            xi0,
            xi_ref,
            prev,
            cfg.use_footstep_variables,
            grad,
        )
        return grad


@on_warm_up
def _warm_up_solve() -> None:
    """The compiled parts of a solve, with the argument types the balance stage passes."""
    mpc = CpMpc()
    n = mpc.cp_config.n_samples
    box = np.full((n, 2), 0.1)
    s_f = np.zeros((n, N_STEPS))
    s_f[n // 2 :, 0] = 1.0
    mpc.solve(np.zeros(2), np.zeros((n + 1, 2)), -box, box, s_f, np.zeros(2), -box[:2], box[:2])


def benchmark_cp_mpc(
    n_solves: int = 200, seed: int = 0, cp_error_std_m: float = 0.1
) -> dict[str, float]:
    """Time ``n_solves`` full solves (both axes) on walking-like random instances.

    Each call shifts the S_f pattern by one sample, as the horizon does while walking, so
    the Hessian is re-sent on every call (the worst case); the CP error is normal with
    ``cp_error_std_m`` per axis (0.1 m: most instances saturate the ZMP, like a push).
    Returns n_solves and p50/p99/max in us.
    """
    cfg = CpMpcConfig()
    mpc = CpMpc(cfg)
    rng = np.random.default_rng(seed)
    n = cfg.n_samples
    k = np.arange(n)
    times = []
    for i in range(n_solves):
        ssp = ((k + i) % 45 >= 8) & ((k + i) % 45 < 38)  # 0.9 s steps, 0.6 s SSP
        steps = (k + i) // 45
        s_f = selection_matrix(steps, ssp, int(steps[0]), 0, 100)
        ref = np.zeros((n + 1, 2))
        xi0 = rng.normal(0.0, cp_error_std_m, 2)
        lb = np.tile([-0.10, -0.07], (n, 1))
        df_b = np.array([[0.15, 0.08], [0.15, 0.08]])
        sol = mpc.solve(xi0, ref, lb, -lb, s_f, np.zeros(2), -df_b, df_b)
        times.append(sol.solve_time_s)
    t_us = np.asarray(times) * 1e6
    return {
        "n_solves": float(n_solves),
        "p50_us": float(np.percentile(t_us, 50)),
        "p99_us": float(np.percentile(t_us, 99)),
        "max_us": float(np.max(t_us)),
    }
