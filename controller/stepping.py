"""Stepping QP of eq. 7 (Khadiv et al. 2016/2020): next footstep, SSP duration, CP offset.

Variables x = [U_x, U_y, tau, b_x, b_y] with tau = e^{omega T_ssp} (makes eq. 3 linear)::

    min  w_F/2 ||U - U_nom||^2 + w_tau/2 (tau - tau_nom)^2 + w_b/2 ||b - b_nom||^2
    s.t. U + b - (xi - u0) e^{-omega t} tau = u0        (per axis, eq. 3 at T = T_ssp)
         U_lb <= U <= U_ub,  tau(T_min) <= tau <= tau(T_max),  b_lb <= b <= b_ub

u0 is the support foot (ZMP assumed there), t the time since the swing started. All positions
are in one common horizontal frame [m]; b = xi(T_ssp) - U is the CP offset at touch-down.
The landing can never be in the past: the lower T bound is raised to t.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import piqp

from controller.lipm import FloatArray

_LOG = logging.getLogger(__name__)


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

    found: the solver reported an optimum; False means a fallback (nominal step and time).
    status: solver status name or the reason of the fallback.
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


class SteppingQp:
    """Eq. 7 with one native piqp DenseSolver: set up on the first call, ``update()`` after.

    Only the tau column of the equality matrix, the right-hand side, the linear cost and the
    bounds change between calls; the Hessian is constant.
    """

    def __init__(self, config: SteppingConfig | None = None, omega_per_s: float = 3.6658):
        if not np.isfinite(omega_per_s) or omega_per_s <= 0.0:
            raise ValueError(f"omega_per_s={omega_per_s!r} must be finite and > 0")
        self.config = config if config is not None else SteppingConfig()
        self.omega = float(omega_per_s)
        cfg = self.config
        self._weights = np.array([cfg.w_step, cfg.w_step, cfg.w_tau, cfg.w_offset, cfg.w_offset])
        self._hess = np.asfortranarray(np.diag(self._weights))
        self._a_eq = np.asfortranarray([[1.0, 0.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0, 1.0]])
        self._b_eq = np.zeros(2)
        self._c = np.zeros(5)
        self._x_l = np.zeros(5)
        self._x_u = np.zeros(5)
        self._solver: piqp.DenseSolver | None = None

    def tau_of(self, t_ssp_s: float) -> float:
        """tau = e^{omega T_ssp}."""
        return float(np.exp(self.omega * t_ssp_s))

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
        """
        t0 = time.perf_counter()
        cfg = self.config
        # Plain floats in the hot path: at 2 kHz every numpy call (~1-3 us here) counts.
        parts = (xi_xy, support_xy, step_nom_xy, offset_nom_xy, step_lb_xy, step_ub_xy)
        v = np.concatenate(parts + (offset_lb_xy, offset_ub_xy), dtype=float)
        if v.shape != (16,):  # one cheap check: eight (2,) arrays make 16 numbers
            raise ValueError(
                f"stepping QP: xy arguments must be (2,) each, got {v.shape[0]} values"
            )
        xi_x, xi_y, u0_x, u0_y, un_x, un_y, bn_x, bn_y = v[:8].tolist()
        s_lx, s_ly, s_ux, s_uy, o_lx, o_ly, o_ux, o_uy = v[8:].tolist()
        t = float(t_since_swing_start_s)
        decay = math.exp(-self.omega * t) if math.isfinite(t) else math.nan
        a_x, a_y = (xi_x - u0_x) * decay, (xi_y - u0_y) * decay  # xi(T) - u0 = a tau (eq. 3)
        data_sum = a_x + a_y + u0_x + u0_y + un_x + un_y + bn_x + bn_y + t_ssp_nom_s
        # +-inf bounds mean "no limit"; NaN anywhere cannot be solved (NaN != NaN).
        bounds_nan = s_lx != s_lx or s_ly != s_ly or s_ux != s_ux or s_uy != s_uy
        bounds_nan = bounds_nan or o_lx != o_lx or o_ly != o_ly or o_ux != o_ux or o_uy != o_uy
        if not math.isfinite(data_sum) or bounds_nan:
            return self._fallback("non-finite input", t0, v, t, t_ssp_nom_s)
        # T_ssp >= t: the foot cannot land before now.
        tau_lb = math.exp(self.omega * max(cfg.t_ssp_min_s, t))
        tau_ub = math.exp(self.omega * cfg.t_ssp_max_s)
        if not (
            s_lx <= s_ux and s_ly <= s_uy and o_lx <= o_ux and o_ly <= o_uy and tau_lb <= tau_ub
        ):
            return self._fallback(
                "empty bounds (lb > ub, or t > t_ssp_max_s)", t0, v, t, t_ssp_nom_s
            )
        x_l, x_u, c, a_eq, b_eq = self._x_l, self._x_u, self._c, self._a_eq, self._b_eq
        x_l[:] = (s_lx, s_ly, tau_lb, o_lx, o_ly)
        x_u[:] = (s_ux, s_uy, tau_ub, o_ux, o_uy)
        w_s, w_o = cfg.w_step, cfg.w_offset
        tau_nom = math.exp(self.omega * t_ssp_nom_s)
        c[:] = (-w_s * un_x, -w_s * un_y, -cfg.w_tau * tau_nom, -w_o * bn_x, -w_o * bn_y)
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
                self._solver.setup(self._hess, c, a_eq, b_eq, None, None, None, x_l, x_u)
            else:
                self._solver.update(c=c, A=a_eq, b=b_eq, x_l=x_l, x_u=x_u)
            status = self._solver.solve()
            x = self._solver.result.x
        except Exception as exc:  # the 2 kHz loop must never raise
            _LOG.warning("stepping QP raised %r; using fallback", exc)
            return self._fallback("solver exception", t0, v, t, t_ssp_nom_s)
        tau = float(x[2])
        if status != piqp.PIQP_SOLVED or not math.isfinite(float(x.sum())) or tau <= 0.0:
            return self._fallback(status.name, t0, v, t, t_ssp_nom_s)
        return SteppingSolution(
            True,
            status.name,
            x[0:2].copy(),
            math.log(tau) / self.omega,
            tau,
            x[3:5].copy(),
            time.perf_counter() - t0,
        )

    def _fallback(
        self, reason: str, t0: float, v: FloatArray, t: float, t_ssp_nom_s: float
    ) -> SteppingSolution:
        """Nominal step and nominal time; the offset those imply by eq. 3 (b_nom if unknown)."""
        cfg = self.config
        xi, u0, u_nom, b_nom = v[0:2], v[2:4], v[4:6], v[6:8]
        t_nom = (
            t_ssp_nom_s if math.isfinite(t_ssp_nom_s) else 0.5 * (cfg.t_ssp_min_s + cfg.t_ssp_max_s)
        )
        t_ssp = min(max(t_nom, cfg.t_ssp_min_s), cfg.t_ssp_max_s)
        tau = math.exp(self.omega * t_ssp)
        step = np.where(np.isfinite(u_nom), u_nom, 0.0)
        decay = math.exp(-self.omega * t) if math.isfinite(t) else 0.0
        offset = (xi - u0) * decay * tau + u0 - step
        offset = np.where(np.isfinite(offset), offset, np.where(np.isfinite(b_nom), b_nom, 0.0))
        _LOG.debug("stepping QP fallback: %s", reason)
        return SteppingSolution(False, reason, step, t_ssp, tau, offset, time.perf_counter() - t0)


def benchmark_stepping(n_solves: int = 2000, seed: int = 0) -> dict[str, float]:
    """Time ``n_solves`` stepping-QP solves on random push-like instances (p50/p99 in us)."""
    rng = np.random.default_rng(seed)
    qp = SteppingQp(SteppingConfig())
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
