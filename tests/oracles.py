"""Independent oracles for the tests: no code of controller/ or app/ in here.

The linear inverted pendulum x'' = (g / z_c)(x - p) integrated by RK4, and its capture point
x + x'/omega (omega = sqrt(g / z_c), the pendulum's own), for checking eq. 3 and eq. 4 and the
laws built on them against the physics they model rather than against their own formulas.
"""

from __future__ import annotations

import numpy as np

G_MPS2, Z_C_M = 9.81, 0.73


def pendulum(
    x0: np.ndarray, v0: np.ndarray, p: np.ndarray, g: float, z_c: float, t: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """(x, x') at time t of the LIPM x'' = (g / z_c)(x - p), constant ZMP p, by RK4 in n
    steps per sample (vectorised: every argument broadcasts)."""
    h = np.asarray(t, dtype=float) / n
    w2 = g / z_c
    x, v = np.array(x0, dtype=float), np.array(v0, dtype=float)
    for _ in range(n):
        k1x, k1v = v, w2 * (x - p)
        k2x, k2v = v + 0.5 * h * k1v, w2 * (x + 0.5 * h * k1x - p)
        k3x, k3v = v + 0.5 * h * k2v, w2 * (x + 0.5 * h * k2x - p)
        k4x, k4v = v + h * k3v, w2 * (x + h * k3x - p)
        x = x + h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
        v = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return x, v


def pendulum_cp(
    xi0: np.ndarray,
    p: np.ndarray,
    t: np.ndarray | float,
    g: float = G_MPS2,
    z_c: float = Z_C_M,
    n: int = 400,
) -> np.ndarray:
    """The pendulum's CP after t with the ZMP held at p, started at x0 = xi0 at rest (x0' = 0,
    so its CP is xi0)."""
    w = np.sqrt(g / z_c)
    xi0 = np.asarray(xi0, dtype=float)
    x, v = pendulum(xi0, np.zeros_like(xi0), np.asarray(p, dtype=float), g, z_c, np.asarray(t), n)
    return np.asarray(x + v / w)
