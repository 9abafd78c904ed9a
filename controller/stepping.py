"""Stepping QP of eq. 7 (Khadiv et al. 2016/2020): next footstep, SSP duration, CP offset.

Variables x = [U_x, U_y, tau, b_x, b_y] with tau = e^{omega T_ssp} (makes eq. 3 linear)::

    min  w_F/2 ||U - U_nom||^2 + w_tau/2 (tau - tau_nom)^2 + w_b/2 ||b - b_nom||^2
    s.t. U + b - (xi - u0) e^{-omega t} tau = u0        (per axis, eq. 3 at T = T_ssp)
         U_lb <= U <= U_ub,  tau(T_min) <= tau <= tau(T_max),  b_lb <= b <= b_ub

u0 is the support foot (ZMP assumed there), t the time since the swing started. All positions
are in one common horizontal frame [m]; b = xi(T_ssp) - U is the CP offset at touch-down.
The landing can never be in the past: the lower T bound is raised to t. +-inf bounds mean
"no limit".

Closed form (the default backend; ``backend="piqp"`` keeps the interior-point solver as a
reference). Per axis, eq. 3 says the step and the offset share the touch-down CP
c(tau) = a tau + u0, a = (xi - u0) e^{-omega t}: U + b = c. The axes only meet in tau::

    V(tau) = f_x(c_x(tau)) + f_y(c_y(tau)) + w_tau/2 (tau - tau_nom)^2
    f(c)   = min  w_F/2 (U - U_nom)^2 + w_b/2 (c - U - b_nom)^2   over U in [L(c), H(c)]
    L(c)   = max(U_lb, c - b_ub),   H(c) = min(U_ub, c - b_lb)

f is convex (partial minimum of a jointly convex QP), so V is strongly convex (w_tau > 0).
f'(c) = lambda is the price of c in the equality; KKT at a common price gives
U = clamp(U_nom + lambda/w_F, U_lb, U_ub) and b = clamp(b_nom + lambda/w_b, b_lb, b_ub),
and on each regime lambda = k (c - r) is affine in c::

    U and b free:        k = w_F w_b / (w_F + w_b),   r = U_nom + b_nom
    U on its bound U*:   k = w_b,                     r = U* + b_nom
    b on its bound b*:   k = w_F,                     r = b* + U_nom

Hence V'(tau) = sum_axes a k (a tau + u0 - r) + w_tau (tau - tau_nom) is piecewise affine and
non-decreasing; it can jump up where U and b are both on a bound (V has a kink there). The
regime changes where U or b reaches a bound: at the prices w_F (U_lb - U_nom),
w_b (b_lb - b_nom) (leaving the lower bounds) and w_F (U_ub - U_nom), w_b (b_ub - b_nom)
(reaching the upper ones). Below the lower two both sit on their lower bounds, c = U_lb + b_lb;
above the upper two on their upper ones, c = U_ub + b_ub: the axis is feasible only for c in
[U_lb + b_lb, U_ub + b_ub]. In between, lambda(c) has three pieces split at c_2 and c_3 (U + b
at the later lower and the earlier upper price): one variable free, both free, one free
(the middle one is empty when a variable reaches its upper bound before the other leaves its
lower one: then lambda jumps at c_2 = c_3). c = a tau + u0 turns these into a feasible tau
interval and two breakpoints per axis. Intersected with [tau_lb, tau_ub] (empty: infeasible,
the nominal fallback), the sorted breakpoints cut tau into at most five segments; the piece
of each axis is read at the segment midpoint. The first segment where V' reaches >= 0 holds
the optimum: the root of V' there, or the segment's left end when V' jumps over 0. Then
U = clamp(unconstrained minimiser, L(c), H(c)) and b = c - U per axis. a = 0 (CP on the
support foot) makes c constant: that axis has no breakpoints and only its feasibility counts.
+-inf bounds give +-inf breakpoints, which never fall inside the range.

Shortcut taken first (about half the cost): up to two Newton steps on V' from tau_nom, each
with the regime read at the current tau. If the regime at the new tau is the one that gave it,
V' = 0 there (or points out of [tau_lb, tau_ub] at a clamp), which is the optimum by
convexity. Unconfirmed steps, kinks and feasibility edges go to the breakpoint walk.
Everything runs on plain floats: at 2 kHz each numpy call (~1 us) would be a large share; the
whole of it is compiled (controller/jit.py), the Python functions below its reference.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import piqp
from numba.extending import register_jitable

from controller.jit import compiled, entry_point, on_warm_up
from controller.lipm import FloatArray

_LOG = logging.getLogger(__name__)

_INF = math.inf
_new_tuple = tuple.__new__
BACKENDS = ("closed_form", "piqp")


@dataclass(frozen=True)
class SteppingConfig:
    """Weights and bound sizes of the stepping QP (defaults: the paper's proposed method).

    The half-widths are only numbers for the caller, which builds the boxes around the right
    centre (``box_around``): proposed: U around its nominal (planned step + dF1 of the
    CP-MPC), b around its nominal; Khadiv baseline: U_x around the swing foot's current x,
    U_y around the planned step, b around its nominal.
    """

    w_step: float = 500.0
    w_tau: float = 1.0
    w_offset: float = 1000.0
    t_ssp_min_s: float = 0.45
    t_ssp_max_s: float = 0.75
    step_half_width_xy_m: tuple[float, float] = (0.05, 0.03)
    offset_half_width_xy_m: tuple[float, float] = (0.10, 0.10)

    def __post_init__(self) -> None:
        for name in ("w_step", "w_tau", "w_offset"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f"{name}={value!r} must be finite and > 0")
        if not 0.0 < self.t_ssp_min_s < self.t_ssp_max_s:
            raise ValueError(
                f"T_ssp range [{self.t_ssp_min_s}, {self.t_ssp_max_s}] s must satisfy "
                "0 < t_ssp_min_s < t_ssp_max_s"
            )
        for name in ("step_half_width_xy_m", "offset_half_width_xy_m"):
            value = getattr(self, name)
            if len(value) != 2 or min(value) < 0.0:
                raise ValueError(f"{name}={value!r} must be two half-widths >= 0 m")

    @classmethod
    def proposed(cls) -> SteppingConfig:
        """The paper's proposed weights w_F : w_tau : w_b = 500 : 1 : 1000."""
        return cls()

    @classmethod
    def authors_code(cls) -> SteppingConfig:
        """The weights found in the authors' controller, 200 : 1 : 2000."""
        return cls(w_step=200.0, w_tau=1.0, w_offset=2000.0)

    @classmethod
    def khadiv_baseline(cls) -> SteppingConfig:
        """Methods 2-4 of the paper: Khadiv's weights 1 : 5 : 1000 and wide step bounds.

        U_x +-0.20 m (around the swing foot), U_y +-0.08 m, b_x +-0.02 m. The b_y half-width
        is not given by the reference; 0.10 m (the proposed one) is kept.
        """
        return cls(
            w_step=1.0,
            w_tau=5.0,
            w_offset=1000.0,
            step_half_width_xy_m=(0.20, 0.08),
            offset_half_width_xy_m=(0.02, 0.10),
        )


def box_around(center_xy: FloatArray, half_width_xy: tuple[float, float]) -> tuple:
    """(lb, ub), each (2,) [m]: the box center +- half-width."""
    c = np.asarray(center_xy, dtype=float)
    h = np.asarray(half_width_xy, dtype=float)
    return c - h, c + h


def khadiv_nominal_offset(
    step_length_m: float,
    step_width_m: float,
    t_nom_s: float,
    omega: float,
    support_is_left: bool,
    lateral_step_m: float = 0.0,
) -> FloatArray:
    """Nominal CP offset b_nom (2,) [m] of a periodic gait (Khadiv et al. 2016, 2020).

    With E = e^{omega T_nom}, L the step length, l_p the (positive) distance between the feet
    and W a sideways step (0 in place)::

        b_x = L / (E - 1)
        b_y = +-l_p / (1 + E) + W / (E - 1),   + on left support, - on right support

    Derivation: for a constant CoP at each support foot the offset b_n = xi_end - u_{n+1}
    obeys b_{n+1} = E b_n - (u_{n+2} - u_{n+1}); the sagittal fixed point gives b_x, the
    lateral 2-periodic one (steps -l_p + W, then +l_p + W) gives b_y. On left support the
    next (right) foot is at -y, and the CP ends l_p/(1+E) inside it, i.e. towards +y.
    In-place walking: L = 0 so b_x = 0.
    """
    e = float(np.exp(omega * t_nom_s))
    b_x = step_length_m / (e - 1.0)
    sign = 1.0 if support_is_left else -1.0
    b_y = sign * step_width_m / (1.0 + e) + lateral_step_m / (e - 1.0)
    return np.array([b_x, b_y])


class SteppingSolution(NamedTuple):
    """Result of the stepping QP. Never contains NaN.

    found: an optimum was found; False means a fallback (nominal step and time).
    status: "solved" (closed form) / the piqp status name, or the reason of the fallback.
    step_xy: (2,) [m] landing position U.   t_ssp_s: SSP duration T_ssp [s] (from swing start).
    tau: e^{omega T_ssp} [-].   offset_xy: (2,) [m] CP offset b at touch-down.
    solve_time_s: wall time of the call [s].
    """

    found: bool
    status: str
    step_xy: FloatArray
    t_ssp_s: float
    tau: float
    offset_xy: FloatArray
    solve_time_s: float


# One axis of the problem as plain floats, the layout every helper below unpacks:
# (a, u0, U_nom, b_nom, U_lb, U_ub, b_lb, b_ub), a = (xi - u0) e^{-omega t} [m].
_Axis = tuple[float, float, float, float, float, float, float, float]
# (w_F, w_b, w_tau, U's share of a CP excess when U and b are free = w_b / (w_F + w_b),
#  series stiffness w_F w_b / (w_F + w_b), 1 / w_F, 1 / w_b)
_Weights = tuple[float, float, float, float, float, float, float]
# (U_x, U_y, tau, b_x, b_y)
_Solution5 = tuple[float, float, float, float, float]

STATUS_SOLVED = "solved"
STATUS_INFEASIBLE = "infeasible: no step and offset in their boxes reach the CP at any T_ssp"
STATUS_NON_FINITE = "non-finite input"
STATUS_EMPTY_BOUNDS = "empty bounds (lb > ub, lb = +inf or ub = -inf, or t > t_ssp_max_s)"
STATUS_OVERFLOW = "input out of range (e^{omega T} overflows)"


class SteppingQp:
    """Eq. 7, by default in closed form (module docstring); ``backend="piqp"`` for the solver.

    The closed form keeps no state between calls. The piqp backend keeps one native
    DenseSolver, set up on its first call and ``update()``-d after; a deep copy or a pickle
    starts a fresh one (the native object can be neither). config and omega are read once, here.
    """

    def __init__(
        self,
        config: SteppingConfig | None = None,
        omega_per_s: float = 3.6658,
        backend: str = "closed_form",
    ):
        if not np.isfinite(omega_per_s) or omega_per_s <= 0.0:
            raise ValueError(f"omega_per_s={omega_per_s!r} must be finite and > 0")
        if backend not in BACKENDS:
            raise ValueError(f"backend={backend!r} must be one of {BACKENDS}")
        self.config = config if config is not None else SteppingConfig()
        self.omega = float(omega_per_s)
        self.backend = backend
        cfg = self.config
        w_f, w_b, w_tau = float(cfg.w_step), float(cfg.w_offset), float(cfg.w_tau)
        w_sum = w_f + w_b
        self._weights: _Weights = (
            w_f,
            w_b,
            w_tau,
            w_b / w_sum,
            w_f * w_b / w_sum,
            1.0 / w_f,
            1.0 / w_b,
        )
        self._t_ssp_min_s, self._t_ssp_max_s = float(cfg.t_ssp_min_s), float(cfg.t_ssp_max_s)
        self._tau_min = math.exp(self.omega * cfg.t_ssp_min_s)
        self._tau_max = math.exp(self.omega * cfg.t_ssp_max_s)
        self._piqp = _PiqpStepping(self._weights) if backend == "piqp" else None
        self._closed_form = _closed_form_entry(self._weights)

    # The closed form's entry point is machine code, which does not pickle: made again.
    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["_closed_form"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._closed_form = _closed_form_entry(self._weights)

    def solve(
        self,
        xi_xy: FloatArray,
        support_xy: FloatArray,
        t_since_swing_start_s: float,
        step_nom_xy: FloatArray,
        t_ssp_nom_s: float,
        offset_nom_xy: FloatArray,
        step_lb_xy: FloatArray,
        step_ub_xy: FloatArray,
        offset_lb_xy: FloatArray,
        offset_ub_xy: FloatArray,
    ) -> SteppingSolution:
        """Solve eq. 7. All xy arguments are (2,) [m]; times in s. Never raises on numbers.

        xi_xy: measured CP; support_xy: support foot u0; step_nom_xy: U_nom; t_ssp_nom_s:
        T_nom (-> tau_nom); offset_nom_xy: b_nom; step/offset lb/ub: boxes on U and b.
        Raises ValueError only if an xy argument is not two numbers.
        """
        t0 = time.perf_counter()
        try:
            # ndarray.tolist() is the cheapest way to plain floats; lists and wrong shapes
            # raise somewhere in this block and take the checked path below.
            xi_x, xi_y = xi_xy.tolist()
            u0_x, u0_y = support_xy.tolist()
            un_x, un_y = step_nom_xy.tolist()
            bn_x, bn_y = offset_nom_xy.tolist()
            s_lx, s_ly = step_lb_xy.tolist()
            s_ux, s_uy = step_ub_xy.tolist()
            o_lx, o_ly = offset_lb_xy.tolist()
            o_ux, o_uy = offset_ub_xy.tolist()
            t, t_nom = float(t_since_swing_start_s), float(t_ssp_nom_s)
            # numbers, not nested lists (an (2, 1) array unpacks into two lists): raises here
            xi_x + xi_y + u0_x + u0_y + un_x + un_y + bn_x + bn_y  # noqa: B018
            s_lx + s_ly + s_ux + s_uy + o_lx + o_ly + o_ux + o_uy  # noqa: B018
        except (AttributeError, TypeError, ValueError):
            # Converted here, the retry takes the fast path: no deeper recursion.
            t, t_nom = float(t_since_swing_start_s), float(t_ssp_nom_s)
            xi, u0, u_nom, b_nom, s_lb, s_ub, o_lb, o_ub = _as_xy_arrays(
                (xi_xy, support_xy, step_nom_xy, offset_nom_xy)
                + (step_lb_xy, step_ub_xy, offset_lb_xy, offset_ub_xy)
            )
            return self.solve(xi, u0, t, u_nom, t_nom, b_nom, s_lb, s_ub, o_lb, o_ub)
        return self.solve_xy(
            (xi_x, xi_y),
            (u0_x, u0_y),
            t,
            (un_x, un_y),
            t_nom,
            (bn_x, bn_y),
            (s_lx, s_ly),
            (s_ux, s_uy),
            (o_lx, o_ly),
            (o_ux, o_uy),
            t0,
        )

    def solve_xy(
        self,
        xi_xy: tuple[float, float],
        support_xy: tuple[float, float],
        t_since_swing_start_s: float,
        step_nom_xy: tuple[float, float],
        t_ssp_nom_s: float,
        offset_nom_xy: tuple[float, float],
        step_lb_xy: tuple[float, float],
        step_ub_xy: tuple[float, float],
        offset_lb_xy: tuple[float, float],
        offset_ub_xy: tuple[float, float],
        t0: float | None = None,
    ) -> SteppingSolution:
        """:meth:`solve` on (x, y) pairs of Python floats, as the walking tick has them (no
        arrays made and read back); ``t0``: when the call began (perf_counter; default now).
        Never raises on numbers."""
        if t0 is None:
            t0 = time.perf_counter()
        xi_x, xi_y = xi_xy
        u0_x, u0_y = support_xy
        un_x, un_y = step_nom_xy
        bn_x, bn_y = offset_nom_xy
        s_lx, s_ly = step_lb_xy
        s_ux, s_uy = step_ub_xy
        o_lx, o_ly = offset_lb_xy
        o_ux, o_uy = offset_ub_xy
        t, t_nom = t_since_swing_start_s, t_ssp_nom_s
        data_sum = xi_x + xi_y + u0_x + u0_y + un_x + un_y + bn_x + bn_y + t + t_nom
        # A lower bound of +inf (or an upper one of -inf) admits no point; NaN fails both.
        lb_sum, ub_sum = s_lx + s_ly + o_lx + o_ly, s_ux + s_uy + o_ux + o_uy
        inputs_ok = (
            math.isfinite(data_sum)
            and lb_sum < _INF
            and ub_sum > -_INF
            and s_lx <= s_ux
            and s_ly <= s_uy
            and o_lx <= o_ux
            and o_ly <= o_uy
        )
        omega = self.omega
        if not inputs_ok:
            reason = _why_inputs_fail(data_sum, (s_lx, s_ly, s_ux, s_uy, o_lx, o_ly, o_ux, o_uy))
        elif t > self._t_ssp_max_s:  # the foot can no longer land within T_max
            reason = STATUS_EMPTY_BOUNDS
        else:
            try:
                decay = math.exp(-omega * t)
                tau_nom = math.exp(omega * t_nom)
            except OverflowError:
                decay = tau_nom = math.nan
            # T_ssp >= t: the foot cannot land before now; e^{omega t} = 1/decay.
            tau_lb = self._tau_min if t <= self._t_ssp_min_s else 1.0 / decay
            a_x, a_y = (xi_x - u0_x) * decay, (xi_y - u0_y) * decay  # xi(T) - u0 = a tau
            axis_x = (a_x, u0_x, un_x, bn_x, s_lx, s_ux, o_lx, o_ux)
            axis_y = (a_y, u0_y, un_y, bn_y, s_ly, s_uy, o_ly, o_uy)
            if tau_nom != tau_nom:
                result, reason = None, STATUS_OVERFLOW
            elif self._piqp is None:
                result = self._closed_form(
                    axis_x, axis_y, self._weights, tau_lb, self._tau_max, tau_nom
                )
                reason = STATUS_SOLVED if result is not None else STATUS_INFEASIBLE
            else:
                result, reason = self._piqp.solve(axis_x, axis_y, tau_lb, self._tau_max, tau_nom)
            if result is not None:
                step_x, step_y, tau, off_x, off_y = result
                if math.isfinite(step_x + step_y + tau + off_x + off_y):  # never NaN out
                    # The NamedTuple constructor only wraps tuple.__new__ (~0.4 us a call).
                    return _new_tuple(
                        SteppingSolution,
                        (
                            True,
                            reason,
                            np.array([step_x, step_y]),
                            math.log(tau) / omega,
                            tau,
                            np.array([off_x, off_y]),
                            time.perf_counter() - t0,
                        ),
                    )
                reason = "non-finite solution"
        data = (xi_x, xi_y, u0_x, u0_y, un_x, un_y, bn_x, bn_y)
        return self._fallback(reason, t0, data, t, t_nom)

    def _fallback(
        self,
        reason: str,
        t0: float,
        data: tuple[float, ...],
        t: float,
        t_ssp_nom_s: float,
    ) -> SteppingSolution:
        """Nominal step and nominal time; the offset those imply by eq. 3 (b_nom if unknown).

        data: (xi_x, xi_y, u0_x, u0_y, U_nom_x, U_nom_y, b_nom_x, b_nom_y), may hold NaN/inf.
        """
        cfg = self.config
        xi_x, xi_y, u0_x, u0_y, un_x, un_y, bn_x, bn_y = data
        t_nom = (
            t_ssp_nom_s if math.isfinite(t_ssp_nom_s) else 0.5 * (cfg.t_ssp_min_s + cfg.t_ssp_max_s)
        )
        t_ssp = min(max(t_nom, cfg.t_ssp_min_s), cfg.t_ssp_max_s)
        tau = math.exp(self.omega * t_ssp)
        step_x = un_x if math.isfinite(un_x) else 0.0
        step_y = un_y if math.isfinite(un_y) else 0.0
        try:
            decay = math.exp(-self.omega * t) if math.isfinite(t) else 0.0
        except OverflowError:
            decay = _INF
        off_x = (xi_x - u0_x) * decay * tau + u0_x - step_x
        off_y = (xi_y - u0_y) * decay * tau + u0_y - step_y
        if not math.isfinite(off_x):
            off_x = bn_x if math.isfinite(bn_x) else 0.0
        if not math.isfinite(off_y):
            off_y = bn_y if math.isfinite(bn_y) else 0.0
        _LOG.debug("stepping QP fallback: %s", reason)
        return SteppingSolution(
            False,
            reason,
            np.array((step_x, step_y)),
            t_ssp,
            tau,
            np.array((off_x, off_y)),
            time.perf_counter() - t0,
        )


def _why_inputs_fail(data_sum: float, bounds: tuple[float, ...]) -> str:
    """The fallback reason for inputs that failed the quick checks in ``solve``."""
    if not math.isfinite(data_sum) or any(v != v for v in bounds):
        return STATUS_NON_FINITE
    return STATUS_EMPTY_BOUNDS


def _as_xy_arrays(values: tuple) -> list[FloatArray]:
    """Each value as a (2,) float array; ValueError naming the shape otherwise."""
    arrays = []
    for value in values:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"stepping QP: xy arguments must be (2,) each, got {value!r}") from exc
        if arr.shape != (2,):
            raise ValueError(f"stepping QP: xy arguments must be (2,) each, got shape {arr.shape}")
        arrays.append(arr)
    return arrays


def _closed_form(
    axis_x: _Axis, axis_y: _Axis, w: _Weights, tau_lb: float, tau_ub: float, tau_nom: float
) -> _Solution5 | None:
    """Eq. 7 exactly (module docstring): the tau where V' changes sign, then U and b per axis.

    None if no tau in [tau_lb, tau_ub] lets both axes fit their boxes. (A builtin min/max
    call costs several comparisons here, hence the spelled-out conditionals.)
    """
    lo_x, hi_x = _axis_feasible_tau(axis_x)
    lo_y, hi_y = _axis_feasible_tau(axis_y)
    tau_lo = lo_x if lo_x > tau_lb else tau_lb
    if lo_y > tau_lo:
        tau_lo = lo_y
    tau_hi = hi_x if hi_x < tau_ub else tau_ub
    if hi_y < tau_hi:
        tau_hi = hi_y
    if not tau_lo <= tau_hi:
        return None
    a_x, u0_x, a_y, u0_y = axis_x[0], axis_x[1], axis_y[0], axis_y[1]
    newton = _newton_solution(tau_lo, tau_hi, axis_x, axis_y, w, tau_nom)
    n_tau = newton[0]
    # On a feasibility edge U and b sit on bounds together: leave that to the breakpoints.
    if n_tau != n_tau or (n_tau == tau_lo != tau_lb) or (n_tau == tau_hi != tau_ub):
        tau = _tau_by_breakpoints(tau_lo, tau_hi, axis_x, axis_y, w, tau_nom)
        step_x = _axis_regime(a_x * tau + u0_x, axis_x, w)[2]
        step_y = _axis_regime(a_y * tau + u0_y, axis_y, w)[2]
    else:
        tau, step_x, step_y = newton
    return step_x, step_y, tau, a_x * tau + u0_x - step_x, a_y * tau + u0_y - step_y


# `_closed_form_compiled` (below, once its helpers exist) is `_closed_form` compiled
# (controller/jit.py); the helpers are Python functions compiled code may call too
# (register_jitable), so the Python functions stay the reference.
_NO_NEWTON = (math.nan, math.nan, math.nan)


@register_jitable
def _axis_feasible_tau(axis: _Axis) -> tuple[float, float]:
    """[lo, hi]: the taus where c = a tau + u0 is in [U_lb + b_lb, U_ub + b_ub] (U + b = c)."""
    a, u0, _, _, u_lb, u_ub, b_lb, b_ub = axis
    c_lo, c_hi = u_lb + b_lb, u_ub + b_ub  # no inf - inf: lb < +inf and ub > -inf
    # A tiny a overflows these to +-inf, as it should.
    if a > 0.0:
        return (c_lo - u0) / a, (c_hi - u0) / a
    if a < 0.0:
        return (c_hi - u0) / a, (c_lo - u0) / a
    # a = 0: c = u0 whatever tau is
    return (-_INF, _INF) if c_lo <= u0 <= c_hi else (_INF, -_INF)


@register_jitable
def _newton_solution(
    tau_lo: float,
    tau_hi: float,
    axis_x: _Axis,
    axis_y: _Axis,
    w: _Weights,
    tau_nom: float,
) -> tuple[float, float, float]:
    """(tau, U_x, U_y) if two Newton steps on V' from tau_nom confirm the optimum, else
    `_NO_NEWTON` (NaNs: a confirmed tau is never NaN; compiled code has no Optional indexing).

    Each step reads the regime at the current tau, jumps to the root of that regime's affine V'
    and clamps it into range. When the regime at the new tau is the one that produced it, V'
    is 0 there (or pushes out of the range at a clamp): by convexity the optimum. It confirms
    on 96 % of ``benchmark_stepping``'s push-like instances; kinks (V' jumps over 0) and
    regimes farther away never confirm and go to the breakpoint walk.
    """
    a_x, u0_x, a_y, u0_y, w_tau = axis_x[0], axis_x[1], axis_y[0], axis_y[1], w[2]
    tau = tau_nom if tau_lo < tau_nom < tau_hi else tau_lo if tau_nom <= tau_lo else tau_hi
    k_x, r_x, _ = _axis_regime(a_x * tau + u0_x, axis_x, w)
    k_y, r_y, _ = _axis_regime(a_y * tau + u0_y, axis_y, w)
    for _ in range(2):
        slope = (
            a_x * k_x * (a_x * tau + u0_x - r_x)
            + a_y * k_y * (a_y * tau + u0_y - r_y)
            + w_tau * (tau - tau_nom)
        )
        tau -= slope / (a_x * a_x * k_x + a_y * a_y * k_y + w_tau)
        if not tau > tau_lo:  # also catches NaN
            tau = tau_lo
        elif not tau < tau_hi:
            tau = tau_hi
        new_k_x, new_r_x, step_x = _axis_regime(a_x * tau + u0_x, axis_x, w)
        new_k_y, new_r_y, step_y = _axis_regime(a_y * tau + u0_y, axis_y, w)
        if new_k_x == k_x and new_r_x == r_x and new_k_y == k_y and new_r_y == r_y:
            return tau, step_x, step_y
        k_x, r_x, k_y, r_y = new_k_x, new_r_x, new_k_y, new_r_y
    return _NO_NEWTON


@register_jitable
def _axis_regime(c: float, axis: _Axis, w: _Weights) -> tuple[float, float, float]:
    """(k, r, U) at touch-down CP c: the price of c is lambda = f'(c) = k (c - r), and U is the
    minimiser of the axis' cost on U + b = c: the free one clamped into [L(c), H(c)]."""
    _, _, un, bn, u_lb, u_ub, b_lb, b_ub = axis
    u_free = un + w[3] * (c - un - bn)
    u_min_by_b = c - b_ub
    if u_free < u_lb or u_free < u_min_by_b:
        if u_lb >= u_min_by_b:
            return w[1], u_lb + bn, u_lb  # U on its lower bound, b takes the rest
        return w[0], b_ub + un, u_min_by_b  # b on its upper bound, U takes the rest
    u_max_by_b = c - b_lb
    if u_free > u_ub or u_free > u_max_by_b:
        if u_ub <= u_max_by_b:
            return w[1], u_ub + bn, u_ub
        return w[0], b_lb + un, u_max_by_b
    return w[4], un + bn, u_free


@register_jitable
def _tau_by_breakpoints(
    tau_lo: float,
    tau_hi: float,
    axis_x: _Axis,
    axis_y: _Axis,
    w: _Weights,
    tau_nom: float,
) -> float:
    """The optimal tau by walking V's breakpoints in [tau_lo, tau_hi] (module docstring)."""
    a_x, u0_x, a_y, u0_y = axis_x[0], axis_x[1], axis_y[0], axis_y[1]
    knots = [k for k in _axis_knots(axis_x, w) + _axis_knots(axis_y, w) if tau_lo < k < tau_hi]
    knots.sort()
    knots.append(tau_hi)
    w_tau = w[2]
    left = tau_lo
    for right in knots:
        if right <= left:  # coinciding breakpoints: nothing between them
            continue
        # The pieces of the open segment, read at its midpoint, make V' affine on it.
        mid = 0.5 * (left + right)
        c_x, c_y = a_x * mid + u0_x, a_y * mid + u0_y
        k_x, r_x, _ = _axis_regime(c_x, axis_x, w)
        k_y, r_y, _ = _axis_regime(c_y, axis_y, w)
        slope = a_x * k_x * (c_x - r_x) + a_y * k_y * (c_y - r_y) + w_tau * (mid - tau_nom)
        curvature = a_x * a_x * k_x + a_y * a_y * k_y + w_tau  # > 0
        root = mid - slope / curvature
        if root <= right:  # V' >= 0 at the segment's right end: the optimum is in it
            return root if root > left else left  # left: V' jumps over 0 there
        left = right
    return tau_hi


@register_jitable
def _axis_knots(axis: _Axis, w: _Weights) -> tuple[float, float]:
    """The taus where one axis' price lambda(c) = f'(c) changes piece (c = a tau + u0).

    lambda is affine in c on three pieces: k_1 (c - r_1) on [U_lb + b_lb, c_2], the free piece
    w_F w_b/(w_F + w_b) (c - U_nom - b_nom) on [c_2, c_3] (empty when c_2 = c_3: U and b are
    both on bounds there and lambda jumps), k_3 (c - r_3) on [c_3, U_ub + b_ub]
    (`_axis_regime` gives the piece at a c). Going up in price from -inf, U and b leave their
    lower bounds at w_F (U_lb - U_nom) and w_b (b_lb - b_nom): the later one ends piece 1.
    Piece 3 mirrors this at the upper bounds. Returns the two knots tau-sorted, +inf (none)
    for a = 0.
    """
    a, u0, un, bn, u_lb, u_ub, b_lb, b_ub = axis
    w_f, w_b, _, _, _, per_w_f, per_w_b = w
    # prices where U and b leave their lower bounds (U = U_nom + lambda/w_F, b likewise)
    price_u, price_b = w_f * (u_lb - un), w_b * (b_lb - bn)
    if price_u >= price_b:  # b leaves b_lb first: U still on U_lb
        b_there = bn + price_u * per_w_b  # b at the price where U leaves U_lb
        c_2 = u_lb + (b_there if b_there < b_ub else b_ub)
    else:  # U leaves U_lb first: b still on b_lb
        u_there = un + price_b * per_w_f
        c_2 = b_lb + (u_there if u_there < u_ub else u_ub)
    price_u, price_b = w_f * (u_ub - un), w_b * (b_ub - bn)  # ... reach their upper bounds
    if price_u <= price_b:  # U reaches U_ub first: b still free
        b_there = bn + price_u * per_w_b
        c_3 = u_ub + (b_there if b_there > b_lb else b_lb)
    else:  # b reaches b_ub first: U still free
        u_there = un + price_b * per_w_f
        c_3 = b_ub + (u_there if u_there > u_lb else u_lb)
    # A tiny a overflows the knots to +-inf: outside every range, as it should be.
    if a > 0.0:
        return (c_2 - u0) / a, (c_3 - u0) / a
    if a < 0.0:
        return (c_3 - u0) / a, (c_2 - u0) / a
    return _INF, _INF


_closed_form_compiled = compiled(_closed_form)


@register_jitable
def solve_common_case(
    xi_x: float,
    xi_y: float,
    u0_x: float,
    u0_y: float,
    t: float,
    un_x: float,
    un_y: float,
    t_nom: float,
    bn_x: float,
    bn_y: float,
    s_lx: float,
    s_ly: float,
    s_ux: float,
    s_uy: float,
    o_lx: float,
    o_ly: float,
    o_ux: float,
    o_uy: float,
    omega: float,
    t_min: float,
    t_max: float,
    tau_min: float,
    tau_max: float,
    w: _Weights,
) -> tuple[bool, float, float, float, float, float, float]:
    """`SteppingQp.solve_xy`'s closed-form path when it finds an optimum, for compiled
    callers (controller/walking/step_adjustment.py): (True, U_x, U_y, T_ssp, tau, b_x, b_y)
    by the same operations in the same order; (False, ...) wherever `solve_xy` would take
    another branch (bad input, t past T_max, an exp that overflows -- Python raises there,
    compiled code gives inf --, infeasible, not finite), which the caller then hands to
    `solve_xy` itself."""
    nan = math.nan
    data_sum = xi_x + xi_y + u0_x + u0_y + un_x + un_y + bn_x + bn_y + t + t_nom
    lb_sum, ub_sum = s_lx + s_ly + o_lx + o_ly, s_ux + s_uy + o_ux + o_uy
    inputs_ok = (
        math.isfinite(data_sum)
        and lb_sum < _INF
        and ub_sum > -_INF
        and s_lx <= s_ux
        and s_ly <= s_uy
        and o_lx <= o_ux
        and o_ly <= o_uy
    )
    if not inputs_ok or t > t_max:
        return False, nan, nan, nan, nan, nan, nan
    decay = math.exp(-omega * t)
    tau_nom = math.exp(omega * t_nom)
    if not (math.isfinite(decay) and math.isfinite(tau_nom)):
        return False, nan, nan, nan, nan, nan, nan
    tau_lb = tau_min if t <= t_min else 1.0 / decay
    a_x, a_y = (xi_x - u0_x) * decay, (xi_y - u0_y) * decay
    result = _closed_form_compiled(
        (a_x, u0_x, un_x, bn_x, s_lx, s_ux, o_lx, o_ux),
        (a_y, u0_y, un_y, bn_y, s_ly, s_uy, o_ly, o_uy),
        w,
        tau_lb,
        tau_max,
        tau_nom,
    )
    if result is None:
        return False, nan, nan, nan, nan, nan, nan
    step_x, step_y, tau, off_x, off_y = result
    if not math.isfinite(step_x + step_y + tau + off_x + off_y):
        return False, nan, nan, nan, nan, nan, nan
    return True, step_x, step_y, math.log(tau) / omega, tau, off_x, off_y


def _closed_form_entry(weights: _Weights) -> Any:
    """`_closed_form_compiled`'s machine code for its argument types, floats and tuples of
    them (controller/jit.py `entry_point`): numba's dispatch typed the nested tuples on every
    solve, 0.35 µs of its 0.7 µs."""
    axis = (0.0,) * 8
    return entry_point(_closed_form_compiled, axis, axis, weights, 1.0, 2.0, 1.5)


@on_warm_up
def _warm_up() -> None:
    w = SteppingQp()._weights
    axis = (0.01, 0.0, 0.1, 0.0, -0.1, 0.3, -0.1, 0.1)
    _closed_form_compiled(axis, axis, w, 1.0, 20.0, 9.0)


class _PiqpStepping:
    """The reference backend: eq. 7 as a 5-variable QP in one native piqp DenseSolver.

    Only the tau column of the equality matrix, the right-hand side, the linear cost and the
    bounds change between calls; the Hessian is constant.
    """

    def __init__(self, weights: _Weights):
        w_f, w_b, w_tau = weights[0], weights[1], weights[2]
        self._weights = weights
        self._w = np.array([w_f, w_f, w_tau, w_b, w_b])
        self._hess = np.asfortranarray(np.diag(self._w))
        self._a_eq = np.asfortranarray([[1.0, 0.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0, 1.0]])
        self._b_eq = np.zeros(2)
        self._c = np.zeros(5)
        self._x_l = np.zeros(5)
        self._x_u = np.zeros(5)
        self._solver: piqp.DenseSolver | None = None

    def __getstate__(self) -> dict:
        # The native solver can be neither copied nor pickled: a copy sets up its own.
        return {**self.__dict__, "_solver": None}

    def solve(
        self, axis_x: _Axis, axis_y: _Axis, tau_lb: float, tau_ub: float, tau_nom: float
    ) -> tuple[_Solution5 | None, str]:
        """(solution or None, piqp status name or the reason of the failure)."""
        a_x, u0_x, un_x, bn_x, s_lx, s_ux, o_lx, o_ux = axis_x
        a_y, u0_y, un_y, bn_y, s_ly, s_uy, o_ly, o_uy = axis_y
        x_l, x_u, c, a_eq, b_eq = self._x_l, self._x_u, self._c, self._a_eq, self._b_eq
        x_l[:] = (s_lx, s_ly, tau_lb, o_lx, o_ly)
        x_u[:] = (s_ux, s_uy, tau_ub, o_ux, o_uy)
        c[:] = (un_x, un_y, tau_nom, bn_x, bn_y)
        c *= -self._w
        a_eq[:, 2] = (-a_x, -a_y)
        b_eq[:] = (u0_x, u0_y)
        try:
            if self._solver is None:
                self._solver = piqp.DenseSolver()
                st = self._solver.settings
                st.verbose = False
                st.num_threads = 1
                st.eps_abs = 1e-10  # 5 variables: full accuracy costs no extra iteration
                st.eps_rel = 0.0
                # The default relative duality gap stops early when the weights are small
                # (up to 6e-6 m off the closed form); absolute 1e-10 agrees to < 1e-7.
                st.eps_duality_gap_abs = 1e-10
                st.eps_duality_gap_rel = 0.0
                self._solver.setup(self._hess, c, a_eq, b_eq, None, None, None, x_l, x_u)
            else:
                self._solver.update(c=c, A=a_eq, b=b_eq, x_l=x_l, x_u=x_u)
            status = self._solver.solve()
            x = self._solver.result.x.tolist()
        except Exception as exc:  # the 2 kHz loop must never raise
            _LOG.warning("stepping QP raised %r; using fallback", exc)
            return None, "solver exception"
        if status != piqp.PIQP_SOLVED or not math.isfinite(sum(x)) or x[2] <= 0.0:
            return None, str(status.name)
        return (x[0], x[1], x[2], x[3], x[4]), str(status.name)


def benchmark_stepping(
    n_solves: int = 2000, seed: int = 0, backend: str = "closed_form"
) -> dict[str, float]:
    """Time ``n_solves`` stepping-QP solves on random push-like instances (p50/p99 in us)."""
    rng = np.random.default_rng(seed)
    qp = SteppingQp(SteppingConfig(), backend=backend)
    times, n_found = [], 0
    omega, support = qp.omega, np.array([0.0, 0.1225])
    for _ in range(n_solves):
        u_nom = np.array([0.0, -0.1225]) + rng.normal(0.0, 0.01, 2)
        b_nom = khadiv_nominal_offset(0.0, 0.245, 0.6, omega, support_is_left=True)
        t = rng.uniform(0.0, 0.5)
        # the undisturbed CP that reaches u_nom + b_nom at T = 0.6 s, plus a push-like error
        xi = support + (u_nom + b_nom - support) * np.exp(-omega * (0.6 - t))
        xi += rng.normal(0.0, 0.02, 2)
        lb, ub = box_around(u_nom, (0.05, 0.03))
        b_lb, b_ub = box_around(b_nom, (0.10, 0.10))
        sol = qp.solve(xi, support, t, u_nom, 0.6, b_nom, lb, ub, b_lb, b_ub)
        times.append(sol.solve_time_s)
        n_found += sol.found
    t_us = np.asarray(times) * 1e6
    return {
        "n_solves": float(n_solves),
        "found_fraction": n_found / n_solves,
        "p50_us": float(np.percentile(t_us, 50)),
        "p99_us": float(np.percentile(t_us, 99)),
        "max_us": float(np.max(t_us)),
    }
