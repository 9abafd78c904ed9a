"""The stepping QP's every-tick path in single support, compiled: eq. 7's problem for the
swing (nominals, boxes, leg reach), its closed-form solve, the landing in world and the
bounds it sits on, in one call on floats.

`StepAdjuster._stepping_qp` calls :func:`stepping_tick` and keeps its own Python
(`_stepping_qp_reference`, built from `stepping_nominals`, `stepping_bounds`,
`swing_anchor`, `reach_interval`, `SteppingQp.solve_xy`, `on_box`, `on_timing`) for
everything else: the piqp backend, and any tick where the closed form finds no optimum
even without b's box (the fallback). On the ticks it takes,
the kernel does those functions' operations in their order, Python's ``min`` / ``max``
spelled out (they decide which of two equal or NaN values wins), so the two agree bit for
bit (tests/test_compiled_kernels.py runs both on walks pushed until they fall). In Python
the chain cost ~30 µs a single-support tick in the 2 kHz loop (~12 calls, ~40 tuples).
"""

from __future__ import annotations

import numpy as np
from numba.extending import register_jitable

from controller.jit import compiled, monotonic_ns
from controller.stepping import solve_common_case
from controller.walking.landing import MIN_BOX_WIDTH_M
from controller.walking.limits import AT_BOUND_M, AT_BOUND_S

# `problem` (in and out of :func:`stepping_tick`): F_nom, b_nom, U's box, b's box, (x, y)
# each, in the frame given by `frame_c` / `frame_s`.
PROBLEM_FLOATS = 12
# `out`: the landing U in world (x, y) [m], T_ssp [s], tau, the limit bits (below), 1.0
# when eq. 7 was solved as posed (0.0: only without b's box, "stepping_relaxed"), and the
# call's own time [s] (the problem, the solve and its bounds, on perf_counter's clock: what
# the telemetry reports as the stepping QP's solve time, whoever calls the kernel).
OUT_FLOATS = 7

# The bounds a solution sits on, in the order `StepAdjuster._limits` names them.
LIMIT_BITS = (
    "step_x",
    "step_x_reach",
    "step_y",
    "offset_x",
    "offset_y",
    "stepping_relaxed",
    "t_ssp_min",
    "t_ssp_now",
    "t_ssp_max",
)
_NAMES_BY_BITS: dict[int, tuple[str, ...]] = {}


def limit_names(bits: int) -> tuple[str, ...]:
    """The names of the set bits of ``bits`` (:data:`LIMIT_BITS`), in their order."""
    names = _NAMES_BY_BITS.get(bits)
    if names is None:
        names = _NAMES_BY_BITS[bits] = tuple(
            name for i, name in enumerate(LIMIT_BITS) if bits & (1 << i)
        )
    return names


@register_jitable
def _py_max(a: float, b: float) -> float:
    """Python's ``max(a, b)``: ``a`` unless ``b`` is greater."""
    return b if b > a else a


@register_jitable
def _py_min(a: float, b: float) -> float:
    """Python's ``min(a, b)``: ``a`` unless ``b`` is smaller."""
    return b if b < a else a


@register_jitable
def _box_bits(v: float, lo: float, hi: float) -> tuple[bool, bool]:
    """`on_box`'s test on one axis: (on a bound, on the lower one)."""
    at_lo, at_hi = v - lo <= AT_BOUND_M, hi - v <= AT_BOUND_M
    return at_lo or at_hi, at_lo


def stepping_tick(
    build: bool,
    frame_c: float,
    frame_s: float,
    support_x: float,
    support_y: float,
    landing_x: float,
    landing_y: float,
    df1_x: float,
    df1_y: float,
    cp_pred_x: float,
    cp_pred_y: float,
    cp_ref_x: float,
    cp_ref_y: float,
    foot_x: float,
    foot_y: float,
    liftoff_x: float,
    liftoff_y: float,
    swing_progress: float,
    xi_x: float,
    xi_y: float,
    t_sw: float,
    t_nom: float,
    consts: np.ndarray,
    weights: tuple[float, float, float, float, float, float, float],
    problem: np.ndarray,
    out: np.ndarray,
) -> bool:
    """One single-support tick of eq. 7 in the support frame (cos, sin ``frame_c``,
    ``frame_s``), all xy in world [m]: with ``build``, the problem into ``problem`` from the
    support foot, the planned landing, the MPC plan's ΔF₁ and predicted / reference CP at
    the SSP's end, the swing foot now, its lift-off and the swing's progress t/T (as
    `StepAdjuster._stepping_problem`); without, ``problem`` (latched at the freeze) as it
    is. Then the solve from the CP ``xi`` at swing time ``t_sw`` [s] with the nominal SSP
    ``t_nom`` [s] into ``out`` (:data:`OUT_FLOATS`). ``consts``: 1.0 when the nominal step
    comes from the MPC (`MethodSpec.footstep_from_mpc`), U's and b's half-widths (x, y), the
    leg reach [m], ω, T_ssp's range [s], tau's range. False (``out`` untouched) where the
    closed form gives no optimum even without b's box: the caller takes the Python path."""
    t_start_ns = monotonic_ns()
    c, s = frame_c, frame_s
    u0x, u0y = c * support_x + s * support_y, -s * support_x + c * support_y
    if build:
        from_mpc = consts[0] != 0.0
        hx, hy, bhx, bhy, reach = consts[1], consts[2], consts[3], consts[4], consts[5]
        # stepping_nominals on the local frame's (x, y)
        fx = c * landing_x + s * landing_y
        fy = -s * landing_x + c * landing_y
        if from_mpc:
            fx = fx + (c * df1_x + s * df1_y)
            fy = fy + (-s * df1_x + c * df1_y)
            bx = (c * cp_pred_x + s * cp_pred_y) - fx
            by = (-s * cp_pred_x + c * cp_pred_y) - fy
        else:
            bx = (c * cp_ref_x + s * cp_ref_y) - fx
            by = (-s * cp_ref_x + c * cp_ref_y) - fy
        # swing_anchor in single support: the foot plus its planned travel still ahead
        u = _py_min(_py_max(swing_progress, 0.0), 1.0)
        ahead = 1.0 - u * u * (3.0 - 2.0 * u)
        ax = foot_x + ahead * (landing_x - liftoff_x)
        ay = foot_y + ahead * (landing_y - liftoff_y)
        anchor_x = c * ax + s * ay
        # stepping_bounds
        cx = fx if from_mpc else anchor_x
        flx, fly, fux, fuy = cx - hx, fy - hy, cx + hx, fy + hy
        # reach_interval(0.5 (lo + hi), 0.5 (hi - lo), u0x, reach) on x
        mid_x, half_x = 0.5 * (flx + fux), 0.5 * (fux - flx)
        lo = _py_max(mid_x - half_x, u0x - reach)
        hi = _py_min(mid_x + half_x, u0x + reach)
        if not hi - lo >= MIN_BOX_WIDTH_M:
            w = 0.5 * MIN_BOX_WIDTH_M
            mid = _py_min(_py_max(0.5 * (lo + hi), u0x - reach + w), u0x + reach - w)
            lo, hi = mid - w, mid + w
        problem[0], problem[1], problem[2], problem[3] = fx, fy, bx, by
        problem[4], problem[5], problem[6], problem[7] = lo, fly, hi, fuy
        problem[8], problem[9] = bx - bhx, by - bhy
        problem[10], problem[11] = bx + bhx, by + bhy
    xl, yl = c * xi_x + s * xi_y, -s * xi_x + c * xi_y
    omega, t_min, t_max, tau_min, tau_max = consts[6], consts[7], consts[8], consts[9], consts[10]
    p = problem
    ok, step_x, step_y, t_ssp, tau, off_x, off_y = solve_common_case(
        xl, yl, u0x, u0y, t_sw, p[0], p[1], t_nom, p[2], p[3],
        p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11],
        omega, t_min, t_max, tau_min, tau_max, weights,
    )  # fmt: skip
    relaxed = not ok
    if relaxed:
        # Eq. 7 infeasible with b's box (a large push): solved again without it, as
        # `_stepping_qp_reference` does (its "stepping_relaxed").
        bx, by = p[2], p[3]
        ok, step_x, step_y, t_ssp, tau, off_x, off_y = solve_common_case(
            xl, yl, u0x, u0y, t_sw, p[0], p[1], t_nom, bx, by,
            p[4], p[5], p[6], p[7], bx - 10.0, by - 10.0, bx + 10.0, by + 10.0,
            omega, t_min, t_max, tau_min, tau_max, weights,
        )  # fmt: skip
        if not ok:
            return False
    # the limits (StepAdjuster._limits: on_box on U with the reach, on b, on_timing)
    reach = consts[5]
    bits = 0
    on, at_lo = _box_bits(step_x, p[4], p[6])
    if on:
        bits |= 1
        bound = p[4] if at_lo else p[6]
        edge = u0x - reach if at_lo else u0x + reach
        if abs(bound - edge) <= AT_BOUND_M:
            bits |= 2
    if _box_bits(step_y, p[5], p[7])[0]:
        bits |= 4
    if relaxed:
        bits |= 32
    else:
        if _box_bits(off_x, p[8], p[10])[0]:
            bits |= 8
        if _box_bits(off_y, p[9], p[11])[0]:
            bits |= 16
    if t_ssp - t_min <= AT_BOUND_S and t_sw <= t_min:
        bits |= 64
    elif t_ssp - t_sw <= AT_BOUND_S and t_sw > t_min:
        bits |= 128
    elif t_max - t_ssp <= AT_BOUND_S:
        bits |= 256
    out[0] = c * step_x - s * step_y
    out[1] = s * step_x + c * step_y
    out[2], out[3], out[4] = t_ssp, tau, float(bits)
    out[5] = 0.0 if relaxed else 1.0
    out[6] = (monotonic_ns() - t_start_ns) * 1e-9
    return True


stepping_tick_compiled = compiled(stepping_tick)
