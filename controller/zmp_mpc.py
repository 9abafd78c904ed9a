"""ZMP-tracking MPC with step adjustment (Joe & Oh 2018 style): the paper's method 4.

Same model, variables and constraints as the CP-MPC (CP dynamics eq. 4, ZMP samples P and
footstep displacements dF with the same S_f, ZMP box relaxed by S_f dF), but the objective
tracks the ZMP reference -- shifted with the moved footsteps -- instead of the CP::

    sum_k w_zmp (p[k] - p_ref[k] - S_f[k] dF)^2 + w_rate (p[k] - p[k-1])^2
        + w_terminal (xi[N] - xi_ref[N] - S_f[N-1] dF)^2 + w_f ||dF||^2

The single terminal CP term is what keeps the unstable CP bounded (a pure ZMP-tracking cost
would ignore any CP error); along the horizon only the ZMP is tracked. The ZMP reference is
recovered from the CP reference by inverting eq. 4, p_ref[k] = (xi_ref[k+1] - A xi_ref[k]) / B,
so ``ZmpMpc.solve`` takes exactly the arguments of ``CpMpc.solve`` and the walking controller
can swap the two. Index conventions and signs are those of ``controller.cp_mpc``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from controller.cp_mpc import N_STEPS, DenseBoxMpc, check_solver_settings
from controller.lipm import (
    FloatArray,
    cp_prediction_matrices,
    discrete_cp_coefficients,
    natural_frequency,
)


@dataclass(frozen=True)
class ZmpMpcConfig:
    """ZMP-MPC parameters (weights are per sample; see the module docstring)."""

    n_samples: int = 75
    ts_s: float = 0.02
    omega_per_s: float = natural_frequency(0.73)
    w_zmp: float = 1.0
    # Small rate weight, as ZMP-tracking MPCs use. With the tracking target moving with dF,
    # dF is free for the tracking term, so w_f must be large enough that the rate term alone
    # does not move the footsteps (w_f 0.01 -> 27 mm, 10 -> 0.2 mm undisturbed).
    w_rate: float = 0.1
    w_terminal: float = 100.0
    w_f: float = 10.0
    use_footstep_variables: bool = True
    eps_abs: float = 1e-6
    eps_rel: float = 0.0
    max_iter: int = 60
    solver: str = "active_set"  # as CpMpcConfig.solver
    active_set_max_iter: int = 30

    def __post_init__(self) -> None:
        if self.n_samples < 2:
            raise ValueError(f"n_samples={self.n_samples} must be >= 2")
        check_solver_settings(self.solver, self.active_set_max_iter)
        for name in ("ts_s", "omega_per_s", "w_zmp", "w_rate", "w_terminal", "w_f", "eps_abs"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f"{name}={value!r} must be finite and > 0")
        if not 0.0 <= self.eps_rel < 1.0:
            raise ValueError(f"eps_rel={self.eps_rel!r} must be in [0, 1)")

    @property
    def n_vars(self) -> int:
        return self.n_samples + (N_STEPS if self.use_footstep_variables else 0)


class ZmpMpcTerms(NamedTuple):
    """Linear maps of z for each cost term (n = n_vars).

    track (N, n): r (= P - S_f dF); rate (N, n): D P; terminal (n,): xi[N] - S_f[N-1] dF
    without the free response.
    """

    track: FloatArray
    rate: FloatArray
    terminal: FloatArray


def zmp_mpc_terms(config: ZmpMpcConfig, gamma_last: FloatArray, s_f: FloatArray) -> ZmpMpcTerms:
    """Cost-term maps for the given S_f (``gamma_last`` = last row of the prediction matrix)."""
    n = config.n_samples
    diff = np.eye(n) - np.eye(n, k=-1)
    if not config.use_footstep_variables:
        return ZmpMpcTerms(np.eye(n), diff, gamma_last.copy())
    to_p = np.hstack([np.eye(n), s_f])  # P = [I, S_f] z
    track = np.hstack([np.eye(n), np.zeros((n, N_STEPS))])
    terminal = np.concatenate([gamma_last, gamma_last @ s_f - s_f[-1]])
    return ZmpMpcTerms(track, diff @ to_p, terminal)


def zmp_mpc_hessian(config: ZmpMpcConfig, terms: ZmpMpcTerms) -> FloatArray:
    """H = 2 (w_zmp T^T T + w_rate R^T R + w_terminal t t^T + w_f on dF)."""
    hess = config.w_zmp * terms.track.T @ terms.track + config.w_rate * terms.rate.T @ terms.rate
    hess += config.w_terminal * np.outer(terms.terminal, terms.terminal)
    if config.use_footstep_variables:
        hess[config.n_samples :, config.n_samples :] += config.w_f * np.eye(N_STEPS)
    return 2.0 * hess


def zmp_reference_from_cp(xi_ref_xy: FloatArray, omega: float, ts_s: float) -> FloatArray:
    """The piecewise-constant ZMP (N, 2) that makes xi_ref follow eq. 4 exactly."""
    a, b = discrete_cp_coefficients(omega, ts_s)
    return np.asarray((xi_ref_xy[1:] - a * xi_ref_xy[:-1]) / b, dtype=float)


def zmp_mpc_gradient(
    config: ZmpMpcConfig,
    terms: ZmpMpcTerms,
    phi_last: float,
    xi0_xy: FloatArray,
    xi_ref_xy: FloatArray,
    zmp_prev_xy: FloatArray,
) -> FloatArray:
    """Linear term (n, 2) of the cost (constant part dropped)."""
    zmp_ref = zmp_reference_from_cp(xi_ref_xy, config.omega_per_s, config.ts_s)
    rate_target = np.zeros((config.n_samples, 2))
    rate_target[0] = zmp_prev_xy  # (D P)[0] = p[0], its target is p[-1]
    terminal_target = xi_ref_xy[-1] - phi_last * xi0_xy  # (2,)
    grad = config.w_zmp * terms.track.T @ zmp_ref + config.w_rate * terms.rate.T @ rate_target
    grad += config.w_terminal * np.outer(terms.terminal, terminal_target)
    return np.asarray(-2.0 * grad, dtype=float)


class ZmpMpc(DenseBoxMpc):
    """Method 4's MPC on the same piqp machinery and with the same ``solve`` as ``CpMpc``."""

    def __init__(self, config: ZmpMpcConfig | None = None) -> None:
        self.zmp_config = config if config is not None else ZmpMpcConfig()
        cfg = self.zmp_config
        pred = cp_prediction_matrices(cfg.omega_per_s, cfg.ts_s, cfg.n_samples)
        self._gamma_last = pred.gamma[-1].copy()
        self._phi_last = float(pred.phi[-1])
        self._terms: ZmpMpcTerms | None = None
        super().__init__(cfg, pred.phi, pred.gamma)

    def _hessian(self, s_f: FloatArray) -> FloatArray:
        # called whenever S_f changes: cache the term maps for the gradient
        self._terms = zmp_mpc_terms(self.zmp_config, self._gamma_last, s_f)
        return zmp_mpc_hessian(self.zmp_config, self._terms)

    def _gradient(
        self, s_f: FloatArray, xi0: FloatArray, xi_ref: FloatArray, prev: FloatArray
    ) -> FloatArray:
        assert self._terms is not None  # _hessian runs first for every new S_f
        return zmp_mpc_gradient(self.zmp_config, self._terms, self._phi_last, xi0, xi_ref, prev)
