"""The walking controller's numbers: one frozen config, validated on construction."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from controller.assets import CONTROL_DT_S
from controller.cp_mpc import CpMpcConfig
from controller.dsp_scaler import DspScalerConfig
from controller.instant_cp import InstantCpConfig
from controller.stepping import SteppingConfig
from controller.zmp_mpc import ZmpMpcConfig


@dataclass(frozen=True)
class WalkingConfig:
    """Numbers of the walking controller (the authors' values unless said otherwise)."""

    method: str = "proposed"
    dsp_scaler: bool = False
    dsp: DspScalerConfig = field(default_factory=DspScalerConfig)
    # The balance MPCs' weights and solver settings; their horizon, sample time, ω and whether
    # ΔF exists come from this config and the method (build_balance_mpc).
    cp_mpc: CpMpcConfig = field(default_factory=CpMpcConfig)
    zmp_mpc: ZmpMpcConfig = field(default_factory=ZmpMpcConfig)
    instant_cp: InstantCpConfig = field(default_factory=InstantCpConfig)
    # The stepping QP's weights and boxes; None: the method's own preset (controller/methods.py)
    stepping: SteppingConfig | None = None
    dt_s: float = CONTROL_DT_S  # the model's timestep (controller/assets.py)
    mpc_every_ticks: int = 40  # 50 Hz
    mpc_horizon: int = 75
    mpc_ts_s: float = 0.02
    # ZMP box around the reference [m] (a box around the moving reference, as the authors').
    zmp_half_x_m: float = 0.10
    zmp_half_y_m: float = 0.07
    # ΔF bounds [m]: x around the swing foot, y never toward the other leg.
    df_half_x_m: float = 0.15
    max_step_x_m: float = 0.25
    df_y_outward_m: float = 0.08
    df_y_inward_m: float = 0.03
    swing_height_m: float = 0.055
    fix_margin_s: float = 0.1
    t_ssp_min_s: float = 0.45
    t_ssp_max_s: float = 0.75
    # CoM servo through the pelvis: xy = measured + gain (c_ref − c) + gain_v (ċ_ref − ċ).
    # The authors use 0.7 and no velocity term; with our servo that lags the lateral sway by
    # ~0.1 s (CP error 3.5 cm RMS); 1.0 and 0.4 s bring it to 1.4 cm (measured, in place).
    com_feedback_gain: float = 1.0
    com_velocity_gain_s: float = 0.4
    zmp_measure_period_s: float = 0.005
    velocity_ff_step_s: float = 0.005  # finite-difference step of the joint velocity feed-forward
    velocity_ff_every_ticks: int = 4
    # The whole-body layer (estimate, stepping QP, DSP scaler, swing, IK, contact
    # feed-forward) every n-th tick; the joint servo runs every tick (servo.py).
    wholebody_every_ticks: int = 1
    com_velocity_cutoff_hz: float = 3.0
    # The stance legs' velocity feed-forward moves the pelvis at ċ_ref − ḋ, ḋ the rate of the
    # CoM's offset from the pelvis (measured: ċ − pelvis velocity). A swinging leg carries
    # the CoM ahead of the pelvis; moving the pelvis at ċ_ref alone put the CoM ahead of its
    # reference early in each SSP and behind it late (±1 cm at 0.2 m/s, once per step).
    pelvis_ff_internal_motion: bool = True
    # The contact feed-forward puts the CoP where the LIPM wants its force line (the CMP,
    # the MPC's desired ZMP) shifted by the swinging leg's angular momentum rate: CoP =
    # p_des + (−L̇_y, L̇_x)/(m g). Its L̇ is what the LIPM leaves out: walking at 0.2 m/s it
    # is ±8 cm of CoP in x over each SSP, measured as the residual of c̈/ω² − (c − p_CoP);
    # asked for the bare p_des, the ankles fought the joint servo and the CoM lagged its
    # reference by ±1 cm once per step (±2.5 cm of CP). Only the swing leg's joints count:
    # the whole body's measured L̇ also holds a push's rotation, and feeding that back cut
    # the push recovery (Fig. 3(a): max CP error 12 → 19 cm). 0 Hz: off.
    angular_momentum_cutoff_hz: float = 10.0
    # Which of the CoP shift's axes (in the support sole's frame) is applied: "sagittal" or
    # "both". Laterally L̇ explains only half of the LIPM's residual (in place ±1.5 of ±3 cm,
    # the rest is the CoM height the ω leaves out) and applying it made the lateral CP error
    # worse (in place 0.81 → 1.05 cm RMS, no stepping).
    angular_momentum_axes: str = "sagittal"
    # CoP shift from the ZMP reference the ankles may be asked for [m] (x back, x front, y).
    # (sole centre based: the sole reaches −0.15 … +0.15 m in x and ±0.065 m in y)
    ankle_shift_x_m: tuple[float, float] = (-0.12, 0.12)
    ankle_shift_y_m: float = 0.05

    def __post_init__(self) -> None:
        n = self.wholebody_every_ticks
        if not (isinstance(n, int) and 1 <= n <= 8):
            raise ValueError(f"wholebody_every_ticks={n!r} is outside the allowed range [1, 8]")
        # The freeze must fall inside the shortest SSP the stepping QP may choose.
        if not (math.isfinite(self.fix_margin_s) and 0.0 <= self.fix_margin_s < self.t_ssp_min_s):
            raise ValueError(
                f"fix_margin_s={self.fix_margin_s!r} is outside the allowed range "
                f"[0, t_ssp_min_s={self.t_ssp_min_s}) s"
            )
        if self.angular_momentum_axes not in ("sagittal", "both"):
            raise ValueError(
                f"angular_momentum_axes={self.angular_momentum_axes!r} is not one of "
                "'sagittal', 'both'"
            )
        for name in ("mpc_every_ticks", "velocity_ff_every_ticks"):
            if getattr(self, name) % n != 0:
                raise ValueError(
                    f"{name}={getattr(self, name)} must be a multiple of wholebody_every_ticks={n}"
                )
