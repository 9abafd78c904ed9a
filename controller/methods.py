"""The compared methods (the paper's Section VI), as compositions of the same pieces.

Each method is a `MethodSpec`: which balance MPC produces the ZMP (and ΔF), which stepping QP
weights and bounds it uses, and where the stepping QP's nominal step and CP offset come from.
The walking controller runs every method through the same code path.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from controller.cp_mpc import CpMpc, CpMpcConfig, MpcSolution
from controller.instant_cp import InstantCp, InstantCpConfig
from controller.stepping import SteppingConfig
from controller.zmp_mpc import ZmpMpc, ZmpMpcConfig


class BalanceMpc(Protocol):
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
    ) -> MpcSolution: ...


@dataclass(frozen=True)
class MethodSpec:
    """What one method is made of.

    mpc: 'cp-mpc-df' (eq. 6 with ΔF), 'cp-mpc' (Krause et al. 2012, eq. 6 without ΔF),
    'zmp-mpc' (ZMP tracking with step adjustment, Joe & Oh 2018), 'instant-cp' (Joe & Oh
    2019). stepping: the QP's weights and bounds, None for no stepping at all.
    footstep_from_mpc: the QP's nominal step is F_ref + ΔF₁ and its nominal offset the MPC's
    predicted CP at SSP end minus that step (the paper's coupling); otherwise the planned step
    and Khadiv's closed-form offset (the baselines, "solved independently").
    """

    name: str
    mpc: str
    stepping: SteppingConfig | None
    footstep_from_mpc: bool
    summary: str


METHODS: dict[str, MethodSpec] = {
    "proposed": MethodSpec(
        "proposed",
        "cp-mpc-df",
        SteppingConfig.proposed(),
        True,
        "CP-MPC with footstep variables ΔF (eq. 6) feeding the stepping QP 500:1:1000 (eq. 7)",
    ),
    "proposed-code": MethodSpec(
        "proposed-code",
        "cp-mpc-df",
        SteppingConfig.authors_code(),
        True,
        "as proposed, with the weights of the authors' code, 200:1:2000",
    ),
    "krause": MethodSpec(
        "krause",
        "cp-mpc",
        SteppingConfig.khadiv_baseline(),
        False,
        "Krause et al. 2012 CP-MPC and Khadiv's stepping QP 1:5:1000, solved independently",
    ),
    "instant-cp": MethodSpec(
        "instant-cp",
        "instant-cp",
        SteppingConfig.khadiv_baseline(),
        False,
        "instantaneous CP feedback (Joe & Oh 2019) and Khadiv's stepping QP 1:5:1000, "
        "independently",
    ),
    "zmp-mpc": MethodSpec(
        "zmp-mpc",
        "zmp-mpc",
        SteppingConfig.proposed(),
        True,
        "ZMP-tracking MPC with step adjustment (Joe & Oh 2018) feeding the stepping QP "
        "500:1:1000 as the proposed method does",
    ),
    "fixed": MethodSpec(
        "fixed",
        "cp-mpc",
        None,
        False,
        "no stepping: planned footsteps and timing, CP-MPC for the ZMP only",
    ),
}


def method_names() -> list[str]:
    return list(METHODS)


def method_spec(name: str) -> MethodSpec:
    if name not in METHODS:
        raise ValueError(f"method={name!r} is unknown; valid methods: {', '.join(METHODS)}")
    return METHODS[name]


def build_balance_mpc(
    spec: MethodSpec,
    omega: float,
    n: int,
    ts_s: float,
    *,
    cp_mpc: CpMpcConfig | None = None,
    zmp_mpc: ZmpMpcConfig | None = None,
    instant_cp: InstantCpConfig | None = None,
) -> BalanceMpc:
    """The method's balance MPC: weights and solver settings from the given configs (their
    defaults if None); horizon n, sample time ts_s, ω and the ΔF switch set here."""
    if spec.mpc in ("cp-mpc-df", "cp-mpc"):
        return CpMpc(
            replace(
                cp_mpc or CpMpcConfig(),
                n_samples=n,
                ts_s=ts_s,
                omega_per_s=omega,
                use_footstep_variables=spec.mpc == "cp-mpc-df",
            )
        )
    if spec.mpc == "zmp-mpc":
        cfg = zmp_mpc or ZmpMpcConfig()
        return ZmpMpc(replace(cfg, n_samples=n, ts_s=ts_s, omega_per_s=omega))
    if spec.mpc == "instant-cp":
        icfg = instant_cp or InstantCpConfig()
        return InstantCp(replace(icfg, n_samples=n, ts_s=ts_s, omega_per_s=omega))
    raise ValueError(f"MPC kind {spec.mpc!r} of method {spec.name!r} is not available")


XY = tuple[float, float]


def stepping_nominals(
    spec: MethodSpec, f_ref_xy: XY, df1_xy: XY, cp_pred_end_xy: XY, cp_ref_end_xy: XY
) -> tuple[XY, XY]:
    """(F_nom, b_nom) of the stepping QP for this method, as (x, y) floats [m].

    Proposed (and zmp-mpc): F_ref + ΔF₁ and the MPC's predicted CP at SSP end minus it.
    Baselines: the planned step and the CP offset of the *nominal* gait, b = ξ_ref(SSP end) −
    F_ref, from the reference CP — the quantity Khadiv's closed form
    (`khadiv_nominal_offset`) gives for a gait without double support. Our gait has 0.3 s of
    double support, where that closed form is off by ~7 cm laterally and drags every step
    ~8 cm off its plan (measured); the reference CP gives the same concept exactly for our
    gait, still without any feedback from the MPC (the baselines stay "independent").
    Plain floats: this runs every whole-body tick of a single support.
    """
    fx, fy = f_ref_xy
    if spec.footstep_from_mpc:
        fx, fy = fx + df1_xy[0], fy + df1_xy[1]
        return (fx, fy), (cp_pred_end_xy[0] - fx, cp_pred_end_xy[1] - fy)
    return (fx, fy), (cp_ref_end_xy[0] - fx, cp_ref_end_xy[1] - fy)


def stepping_bounds(
    spec: MethodSpec, f_nom_xy: XY, b_nom_xy: XY, swing_anchor_xy: XY
) -> tuple[XY, XY, XY, XY]:
    """(U_lb, U_ub, b_lb, b_ub) as (x, y) floats, in the support frame: proposed boxes around
    the nominals; the baselines' U_x box around where the swing foot is headed on its plan
    (Khadiv's kinematic reach; the authors' "±0.20 m of the swing foot" walking in place,
    `controller.walking.landing.swing_anchor`)."""
    assert spec.stepping is not None
    hx, hy = spec.stepping.step_half_width_xy_m
    bhx, bhy = spec.stepping.offset_half_width_xy_m
    cx = f_nom_xy[0] if spec.footstep_from_mpc else swing_anchor_xy[0]
    cy = f_nom_xy[1]
    bx, by = b_nom_xy
    return (cx - hx, cy - hy), (cx + hx, cy + hy), (bx - bhx, by - bhy), (bx + bhx, by + bhy)
