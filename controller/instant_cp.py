"""Instantaneous CP feedback control (Englsberger 2011, Joe & Oh 2019 style): method 3's ZMP.

The desired ZMP is the constant ZMP that, by eq. 3, brings the measured CP xi onto the
reference xi_ref(t + dt) after the preview time dt::

    xi_ref(t+dt) = (xi - p) E + p,  E = e^{omega dt}   =>   p = (xi_ref(t+dt) - E xi) / (1 - E)

then clipped to the ZMP bounds. If the reference itself follows eq. 3 with its ZMP p_ref over
dt, this is exactly the gain form p = p_ref + k (xi - xi_ref(t)) with k = 1 / (1 - e^{-omega dt})
(k = 3.26 for dt = 0.1 s, omega = 3.67 1/s). We use the first form: it needs only the CP
reference, which the pattern generator provides.

Note: the form p = (xi - e^{omega dt} xi_ref)/(1 - e^{omega dt}) (xi and xi_ref swapped) solves
eq. 3 backwards in time and is not a stabilising law.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from controller.cp_mpc import N_STEPS, MpcSolution
from controller.lipm import FloatArray, discrete_cp_coefficients, natural_frequency


def instant_cp_zmp(
    xi_xy: FloatArray,
    xi_ref_next_xy: FloatArray,
    omega: float,
    preview_s: float,
    zmp_lb_xy: FloatArray,
    zmp_ub_xy: FloatArray,
) -> FloatArray:
    """Desired ZMP (2,) [m] that brings xi to xi_ref_next after preview_s, clipped to [lb, ub]."""
    e = math.exp(omega * preview_s)
    p = (np.asarray(xi_ref_next_xy, dtype=float) - e * np.asarray(xi_xy, dtype=float)) / (1.0 - e)
    return np.minimum(np.maximum(p, zmp_lb_xy), zmp_ub_xy)


def instant_cp_gain(omega: float, preview_s: float) -> float:
    """Feedback gain k of the equivalent form p = p_ref + k (xi - xi_ref)."""
    return 1.0 / (1.0 - math.exp(-omega * preview_s))


@dataclass(frozen=True)
class InstantCpConfig:
    """preview_s: dt of the law [s], a multiple of ts_s (the reference is sampled at ts_s)."""

    n_samples: int = 75
    ts_s: float = 0.02
    omega_per_s: float = natural_frequency(0.73)
    preview_s: float = 0.1

    def __post_init__(self) -> None:
        k = self.preview_s / self.ts_s
        if not (1 <= round(k) <= self.n_samples and abs(k - round(k)) < 1e-9):
            raise ValueError(
                f"preview_s={self.preview_s!r} must be a multiple of ts_s={self.ts_s} in "
                f"[{self.ts_s}, {self.n_samples * self.ts_s:.3g}] s"
            )


class InstantCp:
    """The instantaneous law behind the MPC interface, so method 3 can swap it in.

    Row k of zmp_xy is the law applied to the closed-loop predicted CP xi[k] (the reference
    beyond the horizon is held at its last value); dF is always zero.
    """

    def __init__(self, config: InstantCpConfig | None = None) -> None:
        self.config = config if config is not None else InstantCpConfig()
        self._a, self._b = discrete_cp_coefficients(self.config.omega_per_s, self.config.ts_s)
        self._lead = round(self.config.preview_s / self.config.ts_s)

    def solve(
        self,
        xi0_xy: FloatArray,
        xi_ref_xy: FloatArray,
        zmp_lb_xy: FloatArray,
        zmp_ub_xy: FloatArray,
        s_f: FloatArray | None = None,
        zmp_prev_xy: FloatArray | None = None,
        df_lb_xy: FloatArray | None = None,
        df_ub_xy: FloatArray | None = None,
    ) -> MpcSolution:
        """Same arguments as ``CpMpc.solve``; s_f, zmp_prev and the dF bounds are unused."""
        t0 = time.perf_counter()
        cfg = self.config
        n = cfg.n_samples
        xi0 = np.asarray(xi0_xy, dtype=float)
        ref = np.asarray(xi_ref_xy, dtype=float)
        lb, ub = np.asarray(zmp_lb_xy, dtype=float), np.asarray(zmp_ub_xy, dtype=float)
        for name, arr, shape in (
            ("xi0_xy", xi0, (2,)),
            ("xi_ref_xy", ref, (n + 1, 2)),
            ("zmp_lb_xy", lb, (n, 2)),
            ("zmp_ub_xy", ub, (n, 2)),
        ):
            if arr.shape != shape:
                raise ValueError(f"{name} has shape {arr.shape}, expected {shape}")
        ok = bool(np.isfinite(xi0).all() and np.isfinite(ref).all())
        lo = np.where(np.isnan(lb), -np.inf, lb)
        hi = np.where(np.isnan(ub), np.inf, ub)
        xi = np.where(np.isfinite(xi0), xi0, np.nan_to_num(ref[0]))
        ref = np.nan_to_num(ref)
        zmp = np.empty((n, 2))
        pred = np.empty((n + 1, 2))
        pred[0] = xi
        e = math.exp(cfg.omega_per_s * cfg.preview_s)
        for k in range(n):
            target = ref[min(k + self._lead, n)]
            p = np.minimum(np.maximum((target - e * pred[k]) / (1.0 - e), lo[k]), hi[k])
            zmp[k] = np.where(np.isfinite(p), p, 0.0)
            pred[k + 1] = self._a * pred[k] + self._b * zmp[k]
        pred = np.nan_to_num(pred)
        status = "closed form" if ok else "non-finite input"
        return MpcSolution(ok, status, zmp, np.zeros((N_STEPS, 2)), pred, time.perf_counter() - t0)
