"""An exact solver for the MPCs' box-only QPs:  min 1/2 z^T H z + g^T z,  l <= z <= u,  H > 0.

A primal-dual active-set method (Hintermüller, Ito & Kunisch 2002, "The primal-dual active
set strategy as a semismooth Newton method"), warm started from a guess of the active set:
the authors solved their CP-MPC with qpOASES, an active-set solver warm started from the
previous solve, and this does the same. The MPC horizon moves by one sample per solve, so the
previous solve's active set shifted by one sample is a guess that is usually right or one
iteration away (`shifted_guess`).

Each iteration fixes the active variables at their bounds, solves the free ones exactly from
H_FF z_F = -(g_F + H_FA z_A) (a Cholesky factorisation of H_FF), reads the multipliers
lambda = -(H z + g) and re-sorts:

    free i:          z_i > u_i -> upper,  z_i < l_i -> lower,  else free
    upper-active i:  lambda_i >= 0 stays, else free      (lambda_i is i's upper multiplier)
    lower-active i:  lambda_i <= 0 stays, else free

until no variable moves: then z is feasible and every multiplier has its sign, the KKT
conditions hold to the rounding of one Cholesky solve (~cond(H) eps; cond ~5e9 for the
CP-MPC's H, so ~1e-8 m) -- an exact solution, unlike an interior point that stops at a
tolerance. The method converges in a few iterations on these problems but can cycle on a
general H: after ``max_iter`` iterations it reports failure and the caller falls back to
piqp. A variable with l_i == u_i is fixed (a zero-width box is not an infeasibility here).

Everything is plain loops on float64 arrays, compiled (controller/jit.py) without fastmath;
the Python functions below are the reference the tests run. The factorisation is the
right-looking (outer-product) Cholesky: its inner loop is an axpy on a contiguous row, which
the compiler vectorises without reassociating any sum.
"""

from __future__ import annotations

import math

import numpy as np
from numba import uint64 as _U
from numba.extending import register_jitable

from controller.jit import compiled, on_warm_up

FREE, LOWER, UPPER = 0, -1, 1
SOLVED, MAX_ITER, NOT_POSITIVE_DEFINITE = 0, 1, 2
STATUS_NAMES = ("ACTIVE_SET_SOLVED", "ACTIVE_SET_MAX_ITER", "ACTIVE_SET_NOT_POSITIVE_DEFINITE")


@register_jitable
def cholesky_upper_into(a: np.ndarray, m: int) -> bool:
    """Factor the leading m x m block of the symmetric ``a`` in place: on return its upper
    triangle holds U with U^T U = A (only the upper triangle is read or written). False when
    a pivot is not positive (A not positive definite).

    Written for the compiler: rows taken as views and unsigned loop indices (numba checks a
    signed index for wrap-around on every access, which keeps the axpy from vectorising):
    104 µs -> 30-54 µs at m = 77 (measured; LAPACK's dpotrf ~19 µs)."""
    mu = _U(m)
    for k in range(mu):
        rk = a[k]
        d = rk[k]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        rk[k] = d
        inv = 1.0 / d
        for j in range(k + _U(1), mu):
            rk[j] *= inv
        for j in range(k + _U(1), mu):
            ukj = rk[j]
            if ukj != 0.0:
                rj = a[j]
                for i in range(j, mu):
                    rj[i] -= ukj * rk[i]
    return True


@register_jitable
def cholesky_solve_into(u: np.ndarray, m: int, b: np.ndarray) -> None:
    """Solve U^T U x = b in place (b of length >= m), U from `cholesky_upper_into`."""
    mu = _U(m)
    for k in range(mu):  # U^T y = b, column by column: y_k, then b[k+1:] -= U[k, k+1:] y_k
        uk = u[k]
        y = b[k] / uk[k]
        b[k] = y
        if y != 0.0:
            for i in range(k + _U(1), mu):
                b[i] -= uk[i] * y
    for kk in range(mu):  # U x = y, row by row from the last
        r = mu - _U(1) - kk
        ur = u[r]
        s = b[r]
        for i in range(r + _U(1), mu):
            s -= ur[i] * b[i]
        b[r] = s / ur[r]


def box_qp_solve(
    h: np.ndarray,
    g: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    state: np.ndarray,
    z: np.ndarray,
    fac: np.ndarray,
    fac_state: np.ndarray,
    work: np.ndarray,
    max_iter: int,
) -> tuple[int, int]:
    """Solve min 1/2 z^T h z + g^T z, lb <= z <= ub (h (n, n) symmetric positive definite).

    ``state`` (n,) int8: the active-set guess on entry (FREE / LOWER / UPPER), the optimal
    active set on return; a guess on an infinite bound is taken as free. ``z`` (n,): the
    solution on return. lb <= ub is the caller's to check; +-inf bounds mean no bound; a NaN
    anywhere never converges (MAX_ITER).

    ``fac`` (n, n) and ``fac_state`` (n + 1,) int8 keep one factorisation of ``h`` between
    calls: fac holds the Cholesky factor of h's free block for the free set in fac_state[:n],
    valid while fac_state[n] == 1 (set it to 0 whenever h changes). A call whose free set
    matches skips its factorisation: the two axes share h, and an undisturbed walk solves
    with all variables free on each S_f pattern again and again. ``work`` (n,): scratch.
    Returns (status, iterations): SOLVED, MAX_ITER or NOT_POSITIVE_DEFINITE."""
    n = h.shape[0]
    free = np.empty(n, dtype=np.int64)
    for i in range(n):
        if lb[i] == ub[i]:  # a zero-width box fixes its variable
            state[i] = LOWER
        elif (state[i] == LOWER and not lb[i] > -math.inf) or (
            state[i] == UPPER and not ub[i] < math.inf
        ):  # a guess on an infinite (or NaN) bound: no value to hold it at
            state[i] = FREE
    for it in range(max_iter):
        m = 0
        same = fac_state[n] == 1
        for i in range(n):
            s = state[i]
            if s == LOWER:
                z[i] = lb[i]
            elif s == UPPER:
                z[i] = ub[i]
            else:
                free[m] = i
                m += 1
            if (s == FREE) != (fac_state[i] == FREE):
                same = False
        # The right-hand side -(g_F + H_FA z_A) of the free block.
        rhs = work
        for a in range(m):
            i = free[a]
            s = -g[i]
            row = h[i]
            if m < n:
                for j in range(n):
                    if state[j] != FREE:
                        s -= row[j] * z[j]
            rhs[a] = s
        if m > 0:
            if not same:
                for a in range(m):
                    row = h[free[a]]
                    fa = fac[a]
                    for b in range(a, m):
                        fa[b] = row[free[b]]
                fac_state[n] = 0
                if not cholesky_upper_into(fac, m):
                    return NOT_POSITIVE_DEFINITE, it + 1
                for i in range(n):
                    fac_state[i] = FREE if state[i] == FREE else LOWER
                fac_state[n] = 1
            cholesky_solve_into(fac, m, rhs)
            for a in range(m):
                z[free[a]] = rhs[a]
        # Re-sort by primal feasibility (free) and the multiplier's sign (active).
        changed = False
        for i in range(n):
            s = state[i]
            if s == FREE:
                if z[i] > ub[i]:
                    state[i] = UPPER
                    changed = True
                elif z[i] < lb[i]:
                    state[i] = LOWER
                    changed = True
                elif not (z[i] == z[i]):  # NaN: no ordering holds
                    return MAX_ITER, it + 1
            elif lb[i] != ub[i]:
                lam = -g[i]
                row = h[i]
                for j in range(n):
                    lam -= row[j] * z[j]
                if (s == UPPER and lam < 0.0) or (s == LOWER and lam > 0.0):
                    state[i] = FREE
                    changed = True
                elif not (lam == lam):  # NaN: no sign to keep it by
                    return MAX_ITER, it + 1
        if not changed:
            return SOLVED, it + 1
    return MAX_ITER, max_iter


box_qp_solve_compiled = compiled(box_qp_solve)


def shifted_guess(state: np.ndarray, n_samples: int) -> np.ndarray:
    """The next solve's active-set guess from this one's: the horizon's samples move one
    forward (the last repeats), anything after them (the footstep variables) stays."""
    guess = state.copy()
    if n_samples > 1:
        guess[: n_samples - 1] = state[1:n_samples]
    return guess


@on_warm_up
def _warm_up() -> None:
    n = 4
    h = np.eye(n) * 2.0
    state = np.zeros(n, dtype=np.int8)
    fac_state = np.zeros(n + 1, dtype=np.int8)
    args = (h, np.ones(n), -np.ones(n) * 0.25, np.ones(n), state, np.empty(n))
    box_qp_solve_compiled(*args, np.empty((n, n)), fac_state, np.empty(n), 10)
