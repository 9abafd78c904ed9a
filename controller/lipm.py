"""Linear inverted pendulum and capture-point (CP) dynamics (paper Sec. II, eq. 1-4).

All functions act on one axis at a time (x and y are decoupled in the LIPM), but accept numpy
arrays so that both axes, or many samples, are handled in one vectorised call.

Discrete model (eq. 4), ZMP held constant over each sample of length ``ts_s``::

    xi[k+1] = A xi[k] + B p[k],   A = e^{omega ts},  B = 1 - e^{omega ts}

Index convention of the prediction helpers: ``xi[0]`` is the measured CP now, ``p[k]`` acts
over ``[k ts, (k+1) ts)``, and the stacked prediction covers ``xi[1..N]`` (``N`` = len(p)).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

GRAVITY_MPS2 = 9.81

FloatArray = NDArray[np.float64]


def natural_frequency(z_c_m: float, g_mps2: float = GRAVITY_MPS2) -> float:
    """omega = sqrt(g / z_c) [1/s] for a CoM height ``z_c_m`` [m] above the ground."""
    if not np.isfinite(z_c_m) or z_c_m <= 0.0:
        raise ValueError(f"CoM height z_c_m={z_c_m!r} must be finite and > 0 m")
    if not np.isfinite(g_mps2) or g_mps2 <= 0.0:
        raise ValueError(f"gravity g_mps2={g_mps2!r} must be finite and > 0 m/s^2")
    return float(np.sqrt(g_mps2 / z_c_m))


def _check_omega_ts(omega: float, ts_s: float) -> None:
    if not np.isfinite(omega) or omega <= 0.0:
        raise ValueError(f"omega={omega!r} must be finite and > 0 1/s")
    if not np.isfinite(ts_s) or ts_s <= 0.0:
        raise ValueError(f"sample time ts_s={ts_s!r} must be finite and > 0 s")


def discrete_cp_coefficients(omega: float, ts_s: float) -> tuple[float, float]:
    """(A, B) of eq. 4: A = e^{omega ts}, B = 1 - e^{omega ts} (dimensionless)."""
    _check_omega_ts(omega, ts_s)
    a = float(np.exp(omega * ts_s))
    return a, 1.0 - a


def cp_end_of_step(
    xi_m: ArrayLike, zmp_m: ArrayLike, omega: float, t_s: ArrayLike, t_end_s: ArrayLike
) -> FloatArray:
    """Analytic CP at time ``t_end_s`` for a constant ZMP (eq. 3) [m].

    xi_T = (xi - p) e^{omega (T - t)} + p, with ``xi_m`` the CP at time ``t_s``. Broadcasts.
    """
    xi = np.asarray(xi_m, dtype=float)
    p = np.asarray(zmp_m, dtype=float)
    dt = np.asarray(t_end_s, dtype=float) - np.asarray(t_s, dtype=float)
    return np.asarray((xi - p) * np.exp(omega * dt) + p, dtype=float)


class CpPrediction(NamedTuple):
    """Stacked prediction xi[1..N] = phi * xi[0] + gamma @ p[0..N-1].

    phi:   (N,)   free response A^k, k = 1..N (dimensionless).
    gamma: (N, N) lower-triangular forced response, gamma[k-1, j] = A^{k-1-j} B for j < k.
    """

    phi: FloatArray
    gamma: FloatArray


def cp_prediction_matrices(omega: float, ts_s: float, n_samples: int) -> CpPrediction:
    """Prediction matrices of the discrete CP model (eq. 4) over ``n_samples`` samples."""
    if n_samples < 1:
        raise ValueError(f"n_samples={n_samples!r} must be >= 1")
    a, b = discrete_cp_coefficients(omega, ts_s)
    powers = a ** np.arange(n_samples + 1, dtype=float)  # A^0 .. A^N
    phi = powers[1:].copy()
    # gamma[i, j] = A^{i-j} B on and below the diagonal (row i predicts xi[i+1]).
    diff = np.arange(n_samples)[:, None] - np.arange(n_samples)[None, :]
    gamma = np.where(diff >= 0, powers[np.clip(diff, 0, None)] * b, 0.0)
    return CpPrediction(phi=phi, gamma=np.ascontiguousarray(gamma))


def cp_rollout(xi0_m: ArrayLike, zmp_m: ArrayLike, omega: float, ts_s: float) -> FloatArray:
    """Roll eq. 4 forward from ``xi0_m`` through the ZMP samples ``zmp_m`` [m].

    ``zmp_m`` has shape (N,) or (N, d) (d independent axes); ``xi0_m`` is a scalar or (d,).
    Returns xi[0..N] with shape (N+1,) or (N+1, d), row 0 being ``xi0_m``.
    """
    a, b = discrete_cp_coefficients(omega, ts_s)
    p = np.asarray(zmp_m, dtype=float)
    out = np.empty((p.shape[0] + 1,) + p.shape[1:], dtype=float)
    out[0] = xi0_m
    for k in range(p.shape[0]):
        out[k + 1] = a * out[k] + b * p[k]
    return out
