"""What the walking controller reports every tick: everything the paper's figures plot."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


class TickSummary(NamedTuple):
    """What the loops read on every whole-body tick (`WalkingController.summary`): a new one
    each whole-body tick, the same object on the servo's held ticks in between. The full
    `Telemetry` is built only when someone reads it (the recorder at 200 Hz, the lab's plots
    at 100 Hz, its snapshot at 30 Hz): at 2 kHz building it every tick cost ~4 % of the loop.

    cp_error_m: |CP - CP reference| [m]; limits: the bounds the MPC's and the stepping QP's
    solutions sit on (controller/walking/limits.py); stepping_ran: the stepping QP ran this
    tick (the telemetry's f_opt_xy is not None); the rest as in `Telemetry`.
    """

    time_s: float
    phase: str
    cp_error_m: float
    limits: tuple[str, ...]
    mpc_found: bool
    mpc_status: str
    mpc_solve_time_s: float
    stepping_ran: bool
    stepping_found: bool
    stepping_solve_time_s: float


@dataclass(slots=True)  # made every whole-body tick: slots make that ~0.3 µs cheaper
class Telemetry:
    """One control tick's record. Positions [m] in world xy, times [s].

    cp/cp_ref: measured and reference capture point; zmp_des: the MPC's first ZMP (P₀) as
    interpolated for this tick; zmp_ref: the pattern's ZMP; zmp_lb/ub: the MPC's ZMP box;
    zmp_meas: from the ankle F/T sensors (NaN in the air); df: ΔF rows (step 1, step 2) x
    (x, y); f_des: current swing target; f_opt: the stepping QP's step this tick (None when it
    did not run); f_fix: the target frozen at the fix margin; t_ssp_opt: the QP's SSP time;
    dsp_S/dsp_s: the DSP scaler's state and scale factor. For the capture region
    (controller/capture_region.py), in single support only (else None): support_foot_xy the
    stance foot; swing_t_s the time since the swing began; t_ssp_range_s the SSP bounds the
    stepping QP may choose from ((T, T) without stepping); step_box_local the QP's box on the
    step (lb, ub) in the support frame of heading step_box_yaw_rad.
    """

    time_s: float
    step_index: int
    phase: str
    cp_xy: np.ndarray
    cp_ref_xy: np.ndarray
    com_xy: np.ndarray
    com_ref_xy: np.ndarray
    zmp_des_xy: np.ndarray
    zmp_ref_xy: np.ndarray
    zmp_lb_xy: np.ndarray
    zmp_ub_xy: np.ndarray
    zmp_meas_xy: np.ndarray
    df_xy: np.ndarray
    f_des_xy: np.ndarray | None
    f_opt_xy: np.ndarray | None
    f_fix_xy: np.ndarray | None
    t_ssp_opt_s: float | None
    dsp_S: np.ndarray  # noqa: N815 (the paper's symbol)
    dsp_s: float
    mpc_found: bool
    mpc_solve_time_s: float
    stepping_found: bool = True
    stepping_solve_time_s: float = 0.0
    mpc_status: str = ""  # the solver's status name (or the fallback's reason)
    support_yaw_rad: float = 0.0  # heading of the support frame the boxes live in
    # the bounds the MPC's and the stepping QP's solutions sit on (controller/walking/limits.py)
    limits: tuple[str, ...] = ()
    support_foot_xy: tuple[float, float] | None = None
    swing_t_s: float | None = None
    t_ssp_range_s: tuple[float, float] | None = None
    step_box_local: tuple[np.ndarray, np.ndarray] | None = None
    step_box_yaw_rad: float = 0.0

    @property
    def in_ssp(self) -> bool:
        return self.phase == "ssp"

    @staticmethod
    def empty() -> Telemetry:
        z = np.zeros(2)
        return Telemetry(
            time_s=0.0,
            step_index=-1,
            phase="stand",
            cp_xy=z,
            cp_ref_xy=z,
            com_xy=z,
            com_ref_xy=z,
            zmp_des_xy=z,
            zmp_ref_xy=z,
            zmp_lb_xy=z,
            zmp_ub_xy=z,
            zmp_meas_xy=z,
            df_xy=np.zeros((2, 2)),
            f_des_xy=None,
            f_opt_xy=None,
            f_fix_xy=None,
            t_ssp_opt_s=None,
            dsp_S=z,
            dsp_s=0.0,
            mpc_found=True,
            mpc_solve_time_s=0.0,
        )
