"""The walking controller: the paper's Fig. 1, composed from the building blocks.

One `step(measurement)` per 0.5 ms control tick, in the order of the authors' controller:
state estimate → where we are in the schedule → (every 40th tick) pattern + MPC → stepping QP
and DSP scaler → ZMP (ankle) control → swing foot → pelvis → leg IK → PD + gravity.
The MPC runs synchronously in the same thread (piqp and pinocchio hold the GIL: a background
thread would starve the physics, stack notes); its outputs are interpolated between solves.
Which MPC / stepping / scaler runs is chosen by a `MethodSpec` (controller/methods.py); the
methods share every other piece.

Rates. Physics and the joint servo (PD + feed-forward torque) run every 0.5 ms tick. The
whole-body layer — estimate, stepping QP and DSP scaler, swing, IK, contact feed-forward —
runs every `wholebody_every_ticks` ticks (1 = the paper's 2 kHz everywhere; the lab and the
batch tools default to 4 = 500 Hz through `SessionConfig.wholebody_hz`); between its ticks
the servo tracks the last joint reference advanced along its velocity feed-forward
(first-order hold) with the contact feed-forward held. In Python the whole-body layer costs
~3x the physics step, so this is what brings the loop above 2x real time on one core
(`pushlab bench`). Measured against 2 kHz: the same Fig. 3(a) step timing to 5 ms and
touchdowns to 1.5 cm, the same no-stepping threshold (270 N survived, 280 N falls) and the
proposed one within one 10 N bisection step (420 vs 430 N) — tests/test_walking.py pins the
first. The DSP scaler's gains are tuned at 500 Hz (controller/dsp_scaler.py).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import pinocchio as pin  # noqa: F401  (types)

from controller.assets import CONTROL_DT_S
from controller.cp_mpc import CpMpcConfig, MpcSolution, selection_matrix
from controller.dsp_scaler import DspScaler, DspScalerConfig
from controller.footsteps import Phase, StepSchedule
from controller.frames import SupportFrame, mean_yaw, yaw_toward
from controller.gravity import contact_wrench_torque, foot_wrench
from controller.ik import Rot3, Vec3, ankle_pose_for_sole_floats, leg_ik_floats, rot_z_rows
from controller.instant_cp import InstantCpConfig
from controller.joint_pd import gains_for, pd_torque
from controller.lipm import natural_frequency
from controller.methods import (
    BalanceMpc,
    MethodSpec,
    build_balance_mpc,
    method_spec,
    stepping_bounds,
    stepping_nominals,
)
from controller.pattern import sample_references
from controller.robot import LEG_JOINTS, Robot
from controller.stepping import SteppingConfig, SteppingQp
from controller.swing import swing_pose
from controller.telemetry import Telemetry
from controller.types import Command, Measurement
from controller.zmp_mpc import ZmpMpcConfig

GRAVITY = 9.81
_ZERO2 = np.zeros(2)  # read only
_SOLE_FRAME = {"l": "l_sole_site", "r": "r_sole_site"}
# Narrowest box handed to a QP [m]: piqp's interior point reports a zero-width box (lower ==
# upper) as PIQP_PRIMAL_INFEASIBLE, so a bound pinched by the leg reach keeps this width.
MIN_BOX_WIDTH_M = 0.002


def reach_interval(
    anchor_m: float, half_m: float, centre_m: float, reach_m: float
) -> tuple[float, float]:
    """[anchor ± half] ∩ [centre ± reach] along one axis, lower < upper by construction.

    When the two do not overlap by MIN_BOX_WIDTH_M the reach wins (a leg cannot go further):
    a box of that width at the reach's edge on the anchor's side.
    """
    lo = max(anchor_m - half_m, centre_m - reach_m)
    hi = min(anchor_m + half_m, centre_m + reach_m)
    if hi - lo >= MIN_BOX_WIDTH_M:
        return lo, hi
    w = 0.5 * MIN_BOX_WIDTH_M
    mid = min(max(0.5 * (lo + hi), centre_m - reach_m + w), centre_m + reach_m - w)
    return mid - w, mid + w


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
    # feed-forward) every n-th tick; the joint servo runs every tick (see _servo_tick).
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


class SteppingProblem(NamedTuple):
    """Eq. 7's data for one step, in the support ``frame``: nominal step F_nom and CP offset
    b_nom, boxes on U (f_lb, f_ub) and b (b_lb, b_ub), all (2,) [m]."""

    frame: SupportFrame
    f_nom: np.ndarray
    b_nom: np.ndarray
    f_lb: np.ndarray
    f_ub: np.ndarray
    b_lb: np.ndarray
    b_ub: np.ndarray


class WalkingController:
    """Walks a `StepSchedule` on the robot; edits the schedule as the stepping QP decides."""

    def __init__(
        self,
        robot: Robot,
        schedule: StepSchedule,
        q_stand: np.ndarray,
        config: WalkingConfig | None = None,
        com_height_m: float | None = None,
    ) -> None:
        self.robot = robot
        self.config = cfg = config or WalkingConfig()
        spec = method_spec(cfg.method)
        if cfg.stepping is not None and spec.stepping is not None:
            spec = dataclasses.replace(spec, stepping=cfg.stepping)
        self.spec: MethodSpec = spec
        self.schedule = schedule
        self.q_stand = np.asarray(q_stand, dtype=float).copy()
        self.kp, self.kd = gains_for(robot.joint_names)
        self.leg_index = {
            s: np.array([robot.joint_index(f"{s}_{j}") for j in LEG_JOINTS]) for s in ("l", "r")
        }
        self.mpc: BalanceMpc | None = None
        self.stepping: SteppingQp | None = None
        self.scaler = DspScaler(cfg.dsp if cfg.dsp_scaler else DspScalerConfig(enabled=False))
        self.tick = 0
        self._com_height = com_height_m
        self.omega = 0.0
        self._v_com_f = (0.0, 0.0)
        # the swing leg's angular momentum at the last tick (None in double support: the
        # swing side only changes through one, so the difference never spans two legs)
        self._l_prev: tuple[float, float] | None = None
        self._ldot_f = (0.0, 0.0)  # its rate, low-passed [N m]
        self._alpha_ldot = min(
            1.0,
            2 * math.pi * cfg.angular_momentum_cutoff_hz * cfg.dt_s * cfg.wholebody_every_ticks,
        )
        self._qd_ref = np.zeros(robot.n_joints)
        self._ff_swing_side: str | None = None
        self._alpha_lpf = (
            2 * math.pi * cfg.com_velocity_cutoff_hz * cfg.dt_s * cfg.wholebody_every_ticks
        )
        # (time, joint reference, feed-forward torque) of the last whole-body tick
        self._servo_ref: tuple[float, np.ndarray, np.ndarray] | None = None
        self._mpc: MpcSolution | None = None
        self._mpc_t0 = 0.0
        self._mpc_frame = SupportFrame(0.0)
        self.mpc_failure_counts: dict[str, int] = {}  # failed MPC solves by solver status
        self._phase = Phase(-1, "stand", 0.0, 1.0)
        self._zmp_prev = np.zeros(2)
        self._com0_xy = np.zeros(2)
        self._c_ref = (0.0, 0.0)
        self._mpc_first = ((0.0,) * 4,) * 3
        self._f_des: np.ndarray | None = None  # current swing target [m]
        self._f_fix: np.ndarray | None = None
        self._fix_problem: SteppingProblem | None = None
        # (MPC's predicted CP samples, their t0, the QP's step on it at the freeze)
        self._fix_plan: tuple[np.ndarray, float, np.ndarray | None] | None = None
        self._stance_hold: dict[str, tuple[float, float, float]] = {}
        self._next_zmp_meas_s = 0.0
        self._late_landing: tuple[int, str] | None = None  # (step, side) landed in the air
        self._liftoff: np.ndarray | None = None
        self._liftoff_yaw = 0.0
        self._ssp_step = -1
        self._landed_step = -1
        self.landings: dict[int, np.ndarray] = {}
        self._feet_xy: dict[str, np.ndarray] = {}
        self._feet_yaw: dict[str, float] = {}
        self._zmp_meas = np.full(2, np.nan)
        self._pelvis_z = 0.0
        self._started = False
        self.telemetry = Telemetry.empty()

    # -- state estimate ----------------------------------------------------------------------
    def _start(self) -> None:
        c = self.robot.com()
        ankle_z = 0.5 * sum(self.robot.frame_pose(f"{s}_ankle").translation[2] for s in "lr")
        # ω from the CoM height above the ankles at walking start (the authors' choice).
        z_c = self._com_height if self._com_height is not None else float(c[2] - ankle_z)
        self.omega = natural_frequency(z_c)
        cfg = self.config
        self.mpc = build_balance_mpc(
            self.spec,
            self.omega,
            cfg.mpc_horizon,
            cfg.mpc_ts_s,
            cp_mpc=cfg.cp_mpc,
            zmp_mpc=cfg.zmp_mpc,
            instant_cp=cfg.instant_cp,
        )
        if self.spec.stepping is not None:
            self.stepping = SteppingQp(self.spec.stepping, omega_per_s=self.omega)
        self._com0_xy = c[:2].copy()
        self._c_ref = (float(c[0]), float(c[1]))
        self._zmp_prev = c[:2].copy()
        self._pelvis_z = float(self.robot.frame_pose("pelvis").translation[2])
        self._started = True

    def _estimate(self) -> tuple[float, float, float, float]:
        """CoM xy and CP = c + v_f / ω (floats), v_f the CoM velocity low-passed at 3 Hz."""
        cx, cy = self.robot.data.com[0][:2].tolist()
        vx, vy = self.robot.data.vcom[0][:2].tolist()
        a = self._alpha_lpf
        fx, fy = self._v_com_f
        fx += a * (vx - fx)
        fy += a * (vy - fy)
        self._v_com_f = (fx, fy)
        return cx, cy, cx + fx / self.omega, cy + fy / self.omega

    def _filter_angular_momentum_rate(self, swing_side: str | None) -> None:
        """The swing leg's L̇ about the CoM (x, y): finite difference over one whole-body
        tick, low-passed; 0 in (and no difference across the switches to and from) double
        support, where no leg swings. (Differenced across a switch, the leg's momentum
        appearing or vanishing at once read as 35 cm of CoP shift for one tick.)"""
        a = self._alpha_ldot
        fx, fy = self._ldot_f
        if swing_side is None:
            self._l_prev = None
            self._ldot_f = (fx - a * fx, fy - a * fy)
            return
        lx, ly = self.robot.leg_angular_momentum_xy(swing_side)
        if self._l_prev is not None:
            dt = self.config.dt_s * self.config.wholebody_every_ticks
            px, py = self._l_prev
            self._ldot_f = (fx + a * ((lx - px) / dt - fx), fy + a * ((ly - py) / dt - fy))
        self._l_prev = (lx, ly)

    # -- feet --------------------------------------------------------------------------------
    # A foot is planned by its sole centre on the ground (the ZMP reference sits there).
    # Both feet are read once per tick (`_read_feet`): the pose look-ups are ~4 µs each.
    def _read_feet(self) -> None:
        for side, frame in (("l", "l_sole_site"), ("r", "r_sole_site")):
            # One homogeneous matrix per foot: pinocchio's SE3 accessors cost ~2 µs each.
            (m00, _, _, x), (m10, _, _, y), _, _ = self.robot.frame_pose(frame).homogeneous.tolist()
            self._feet_xy[side] = np.array((x, y))
            self._feet_yaw[side] = math.atan2(m10, m00)

    def _sole_xy(self, side: str) -> np.ndarray:
        return self._feet_xy[side]

    def _foot_yaw(self, side: str) -> float:
        return self._feet_yaw[side]

    # -- MPC ---------------------------------------------------------------------------------
    def _support_frame(self, k: int) -> SupportFrame:
        """Frame of the support foot of step k (its measured yaw); standing before the first
        step or after the last one, the heading half-way between the feet."""
        if 0 <= k < self.schedule.n_steps:
            side = "l" if self.schedule.step(k).support == "L" else "r"
            return SupportFrame(self._feet_yaw[side])
        return SupportFrame(mean_yaw(self._feet_yaw["l"], self._feet_yaw["r"]))

    def _solve_mpc(self, t: float, xi: np.ndarray, k: int, frame: SupportFrame) -> None:
        """One MPC solve, built in the support foot's frame (its ZMP box and ΔF bounds are
        sagittal/lateral, controller/frames.py); the solution is kept in world frame."""
        cfg = self.config
        n = cfg.mpc_horizon
        ref = sample_references(self.schedule, t, n, cfg.mpc_ts_s, self.omega, self._com0_xy)
        zmp_ref_l = frame.rows_to_local(ref.zmp_ref_xy[:n])
        half = np.array([cfg.zmp_half_x_m, cfg.zmp_half_y_m])
        n_steps = self.schedule.n_steps
        s_f = selection_matrix(ref.step_index[:n], ref.in_ssp[:n], k, 1, n_steps - 2)
        df_lb, df_ub = self._df_bounds(k, frame)
        assert self.mpc is not None
        sol = self.mpc.solve(
            frame.rows_to_local(xi),
            frame.rows_to_local(ref.cp_ref_xy),
            zmp_ref_l - half,
            zmp_ref_l + half,
            s_f,
            frame.rows_to_local(self._zmp_prev),
            df_lb,
            df_ub,
        )
        if not sol.found:  # counted by status; the lab and the reports show it
            self.mpc_failure_counts[sol.status] = self.mpc_failure_counts.get(sol.status, 0) + 1
        self._mpc = sol._replace(
            zmp_xy=frame.rows_to_world(sol.zmp_xy),
            df_xy=frame.rows_to_world(sol.df_xy),
            cp_pred_xy=frame.rows_to_world(sol.cp_pred_xy),
        )
        self._mpc_frame = frame
        self._mpc_ref = ref
        self._mpc_t0 = t
        self._zmp_prev = self._mpc.zmp_xy[0].copy()
        # The tick interpolates between the first two samples: keep them as floats.
        p, z, r = self._mpc.zmp_xy, ref.zmp_ref_xy, ref.cp_ref_xy
        self._mpc_first = (
            tuple(p[0].tolist()) + tuple(p[1].tolist()),
            tuple(z[0].tolist()) + tuple(z[1].tolist()),
            tuple(r[0].tolist()) + tuple(r[1].tolist()),
        )

    def _swing_anchor(self, k: int, side: str) -> tuple[float, float]:
        """Where step k's swing foot is headed on its plan, in world xy [m]: its position now
        plus the part of its planned travel still ahead, (1 − σ)(F_plan − lift-off), σ the
        swing's progress (0 before lift-off, 1 after touchdown).

        The authors bound the landing around the swing foot's *current* x. Walking in place
        (F_plan = lift-off) that is exactly this; walking forward, their rule would forbid
        every planned stride at lift-off (the foot is a stride behind its landing), this one
        centres the box on the plan and moves it with any adjustment the foot has made.
        """
        fx, fy = self.schedule.landing_xy(k)
        nx, ny = self._feet_xy[side].tolist()
        phase = self._phase
        if phase.k != k or phase.name == "dsp_out":
            return nx, ny
        if phase.name == "ssp" and self._ssp_step == k and self._liftoff is not None:
            u = min(max(phase.t_in_phase_s / phase.duration_s, 0.0), 1.0)
            ahead = 1.0 - u * u * (3.0 - 2.0 * u)  # the swing's cubic (controller/swing.py)
            lx, ly = self._liftoff.tolist()
        else:  # before lift-off the foot stands where it lifts off
            ahead, lx, ly = 1.0, nx, ny
        return nx + ahead * (fx - lx), ny + ahead * (fy - ly)

    def _df_bounds(self, k: int, frame: SupportFrame) -> tuple[np.ndarray, np.ndarray]:
        """ΔF bounds (rows: next step, the one after; columns: sagittal, lateral of the
        support ``frame``): sagittal within ±df_half_x_m of where the foot is headed
        (``_swing_anchor``) and within the leg reach of its support foot; lateral never toward
        the other leg. lower < upper always (piqp calls a zero-width box infeasible)."""
        cfg = self.config
        lb = np.full((2, 2), -1.0)  # steps outside the schedule: ΔF moves nothing there
        ub = np.full((2, 2), 1.0)
        for j in range(2):
            kk = k + j  # step whose swing foot lands at support of kk+1
            if kk < 0 or kk >= self.schedule.n_steps:
                continue
            st = self.schedule.step(kk)
            planned_x, _ = frame.to_local(*self.schedule.landing_xy(kk))
            if j == 0:
                side = "l" if st.swing == "L" else "r"
                anchor_x, _ = frame.to_local(*self._swing_anchor(kk, side))
            else:
                anchor_x = planned_x
            # Leg reach: a landing more than max_step_x_m from its support foot straightens
            # the legs (the paper's "kinematic constraints to avoid the singularity of legs").
            support_x, _ = frame.to_local(*st.support_xy)
            lo, hi = reach_interval(anchor_x, cfg.df_half_x_m, support_x, cfg.max_step_x_m)
            lb[j, 0], ub[j, 0] = lo - planned_x, hi - planned_x
            if st.swing == "R":
                lb[j, 1], ub[j, 1] = -cfg.df_y_outward_m, cfg.df_y_inward_m
            else:
                lb[j, 1], ub[j, 1] = -cfg.df_y_inward_m, cfg.df_y_outward_m
        return lb, ub

    def _sampled_at(self, samples: np.ndarray, t_query: float) -> tuple[float, float]:
        """Linear interpolation of a 50 Hz sampled (n, 2) trajectory of the last MPC solve,
        clamped to its horizon."""
        j = (t_query - self._mpc_t0) / self.config.mpc_ts_s
        j = min(max(j, 0.0), len(samples) - 1.0)
        i = min(int(j), len(samples) - 2)
        f = j - i
        (x0, y0), (x1, y1) = samples[i : i + 2].tolist()
        return x0 + f * (x1 - x0), y0 + f * (y1 - y0)

    # -- the tick ----------------------------------------------------------------------------
    # The tick works in plain floats: at 0.5-2 kHz each numpy call on a 2- or 3-vector (~1 µs)
    # counts, and there were ~150 of them. Arrays are made once, for the telemetry.
    def step(self, meas: Measurement) -> Command:
        cfg = self.config
        if self.tick % cfg.wholebody_every_ticks != 0 and self._servo_ref is not None:
            self.tick += 1
            return self._servo_tick(meas)
        t = meas.time_s
        dt = cfg.dt_s * cfg.wholebody_every_ticks  # the whole-body layer's period
        self.robot.update(meas.qpos, meas.qvel)
        self._read_feet()
        if not self._started:
            self._start()
        cx, cy, xix, xiy = self._estimate()
        xi = np.array((xix, xiy))
        phase = self._phase = self.schedule.locate(t)
        k = phase.k
        frame = self._support_frame(k)
        if self.tick % cfg.mpc_every_ticks == 0:
            self._solve_mpc(t, xi, k, frame)
        self.tick += 1
        assert self._mpc is not None
        frac = min(1.0, max(0.0, (t - self._mpc_t0) / cfg.mpc_ts_s))
        (p0x, p0y, p1x, p1y), (z0x, z0y, z1x, z1y), (r0x, r0y, r1x, r1y) = self._mpc_first
        pdx, pdy = p0x + frac * (p1x - p0x), p0y + frac * (p1y - p0y)  # desired ZMP P₀
        zrx, zry = z0x + frac * (z1x - z0x), z0y + frac * (z1y - z0y)
        crx, cry = r0x + frac * (r1x - r0x), r0y + frac * (r1y - r0y)  # reference CP
        df1 = self._mpc.df_xy[0]
        # CoM reference consistent with the CP reference: ċ = ω (ξ_ref − c). (Driving it with
        # the MPC's predicted CP instead was tried: the servo then stops correcting and the
        # robot falls within 8 s of walking.)
        w = self.omega
        gx, gy = self._c_ref
        gx += dt * w * (crx - gx)
        gy += dt * w * (cry - gy)
        self._c_ref = (gx, gy)

        in_ssp = phase.name == "ssp"
        support = self.schedule.step(k).support if 0 <= k < self.schedule.n_steps else None
        swing_side = None
        f_opt = None
        t_ssp_opt = None
        step_found, step_time = True, 0.0
        if in_ssp and support is not None:
            swing_side = "r" if support == "L" else "l"
            if self._ssp_step != k:  # SSP just began: remember lift-off
                self._ssp_step = k
                self._liftoff = self._sole_xy(swing_side)
                self._liftoff_yaw = self._foot_yaw(swing_side)
                self._f_des = np.asarray(self.schedule.landing_xy(k), dtype=float).copy()
                self._f_fix = None
                self._fix_problem = None
                self._fix_plan = None
            t_sw = phase.t_in_phase_s
            t_ssp = phase.duration_s
            frozen = t_sw >= t_ssp - cfg.fix_margin_s
            adjustable = 1 <= k <= self.schedule.n_steps - 2
            f_des = self._f_des
            assert f_des is not None
            if self.stepping is not None and adjustable:
                f_opt, t_ssp_opt, step_found, step_time = self._stepping_qp(
                    k, xi, t_sw, df1, swing_side, frozen, frame
                )
                if not frozen:
                    f_des = self._f_des = f_opt
                    # A step cannot end in the past: at least one more tick of swing.
                    t_new = max(t_ssp_opt, t_sw + 2 * dt)
                    # Re-timing the schedule costs ~20 µs; 0.1 ms changes are below a tick.
                    if abs(t_new - t_ssp) > 1e-4:
                        self.schedule.set_current_ssp(k, t_new)
            if frozen and self._f_fix is None:
                self._f_fix = f_des.copy()
                if self._mpc is not None:  # the plan the "expected drift" follows
                    self._fix_plan = (self._mpc.cp_pred_xy, self._mpc_t0, None)
            # Eq. 8 counts F_opt − F_fix only inside the fix window (after the freeze), in
            # the support frame (its gains and the outward rule are sagittal / lateral).
            if frozen and f_opt is not None and self._f_fix is not None:
                fr = self._fix_problem.frame if self._fix_problem is not None else frame
                f_fix = self._f_fix
                if cfg.dsp.error_reference == "plan":
                    f_fix = f_fix + self._expected_drift(k, t, t_sw)
                self.scaler.update(
                    dt,
                    True,
                    fr.to_local(*f_opt.tolist()),
                    fr.to_local(*f_fix.tolist()),
                    fr.to_local(*self.schedule.step(k).support_xy),
                )
            else:
                self.scaler.update(dt, False, _ZERO2, _ZERO2)
        else:
            self.scaler.update(dt, False, _ZERO2, _ZERO2)
            if phase.name == "dsp_out" and self._landed_step != k and 0 <= k:
                # Touchdown: the landing is where the foot is; the next DSP may be scaled.
                # A foot still in the air (a long step at the leg's reach lands late) is
                # taken at its target, and its leg keeps reaching there (the stance hold).
                self._landed_step = k
                side = "r" if self.schedule.step(k).support == "L" else "l"
                touching = meas.contact_left if side == "l" else meas.contact_right
                if touching or self._f_des is None:
                    landed = self._sole_xy(side)
                else:
                    landed = self._f_des.copy()
                    x, y = landed.tolist()
                    self._stance_hold[side] = (x, y, self._target_yaw(k))
                    self._late_landing = (k, side)
                self.landings[k] = landed
                if k + 1 < self.schedule.n_steps:
                    self.schedule.set_landing(k, landed)
                if cfg.dsp_scaler:
                    self.schedule.set_next_dsp(k, self.scaler.t_dsp_scaled(self.t_dsp_nominal_s))

        # -- targets for the legs ------------------------------------------------------------
        ph = self.robot.frame_pose("pelvis").homogeneous.tolist()
        pelvis_meas_pos = (ph[0][3], ph[1][3], ph[2][3])
        pelvis_meas_rot = (tuple(ph[0][:3]), tuple(ph[1][:3]), tuple(ph[2][:3]))
        pelvis_rot_yaw = mean_yaw(self._feet_yaw["l"], self._feet_yaw["r"])
        pelvis_rot = rot_z_rows(pelvis_rot_yaw)
        vrx, vry = w * (crx - gx), w * (cry - gy)  # reference CoM velocity
        vfx, vfy = self._v_com_f
        kc, kv = cfg.com_feedback_gain, cfg.com_velocity_gain_s
        pelvis_pos = (
            pelvis_meas_pos[0] + kc * (gx - cx) + kv * (vrx - vfx),
            pelvis_meas_pos[1] + kc * (gy - cy) + kv * (vry - vfy),
            self._pelvis_z,
        )
        pvx, pvy = vrx, vry  # the pelvis velocity the stance legs' feed-forward plans
        if cfg.pelvis_ff_internal_motion:
            vcx, vcy = self.robot.data.vcom[0][:2].tolist()
            bvx, bvy, bvz = self.robot.v[:3].tolist()  # base frame
            (r00, r01, r02), (r10, r11, r12), _ = pelvis_meas_rot
            pvx -= vcx - (r00 * bvx + r01 * bvy + r02 * bvz)
            pvy -= vcy - (r10 * bvx + r11 * bvy + r12 * bvz)
        q_ref = self.q_stand.copy()
        h = cfg.velocity_ff_step_s
        # The joint velocity feed-forward (a second IK h ahead) is refreshed every
        # velocity_ff_every_ticks ticks and held in between.
        refresh_ff = (self.tick - 1) % cfg.velocity_ff_every_ticks == 0 or (
            swing_side != self._ff_swing_side
        )
        for side in ("l", "r"):
            lo = 0 if side == "l" else 6
            if side == swing_side:
                assert self._liftoff is not None and self._f_des is not None
                # The swing leg is solved from the *measured* pelvis: a tilted pelvis would
                # otherwise move the foot off its target (the prototype's yaw drift).
                # The velocity feed-forward also follows the pelvis' own motion (predicted from
                # its measured twist), which the swing leg has to make up for.
                # The planned yaw accumulates over turns, the measured one wraps at ±π.
                target_yaw = yaw_toward(self._liftoff_yaw, self._target_yaw(k))
                ankle_p, ankle_r = self._swing_ankle(
                    phase.t_in_phase_s, phase.duration_s, target_yaw
                )
                q_now = leg_ik_floats(side, pelvis_meas_pos, pelvis_meas_rot, ankle_p, ankle_r)
                if refresh_ff:
                    pel_p, pel_r = self._pelvis_ahead(pelvis_meas_pos, pelvis_meas_rot, h)
                    ankle_p, ankle_r = self._swing_ankle(
                        phase.t_in_phase_s + h, phase.duration_s, target_yaw
                    )
                    q_next = leg_ik_floats(side, pel_p, pel_r, ankle_p, ankle_r)
            else:
                # A stance foot is held where it is while it touches the floor (so the leg
                # never fights a foot that slipped), and at its last contact pose (or its
                # landing target) while it does not: an unloaded foot otherwise drifts
                # with the leg, and nothing brings it back.
                if meas.contact_left if side == "l" else meas.contact_right:
                    sx, sy = self._feet_xy[side].tolist()
                    syaw = self._foot_yaw(side)
                    self._stance_hold[side] = (sx, sy, syaw)
                    if self._late_landing is not None and self._late_landing[1] == side:
                        # A late touchdown is reported where the foot came down. (The plan
                        # keeps the target it was given at the scheduled touchdown, which the
                        # held leg reaches for; measured in Fig. 3(a): 1.6 cm apart.)
                        self.landings[self._late_landing[0]] = self._feet_xy[side]
                        self._late_landing = None
                    ankle_p, ankle_r = ankle_pose_for_sole_floats(sx, sy, 0.0, syaw)
                    q_now = leg_ik_floats(side, pelvis_pos, pelvis_rot, ankle_p, ankle_r)
                    if refresh_ff:
                        ahead = (pelvis_pos[0] + h * pvx, pelvis_pos[1] + h * pvy, pelvis_pos[2])
                        q_next = leg_ik_floats(side, ahead, pelvis_rot, ankle_p, ankle_r)
                else:
                    sx, sy, syaw = self._stance_hold.get(
                        side, (*self._feet_xy[side].tolist(), self._foot_yaw(side))
                    )
                    # A foot in the air is placed from the *measured* pelvis, as the swing
                    # foot is: a leg solved from the commanded (level) pelvis swings with
                    # the pelvis' real tilt. After a wide side step the pelvis rolls 2.6°,
                    # and that lifted the landed foot 1 cm and slid it 3 cm inward through
                    # the whole double support (it touched down 0.15 s late, at the next
                    # step's start, and the other foot left the floor at once).
                    ankle_p, ankle_r = ankle_pose_for_sole_floats(sx, sy, 0.0, syaw)
                    q_now = leg_ik_floats(side, pelvis_meas_pos, pelvis_meas_rot, ankle_p, ankle_r)
                    if refresh_ff:
                        pel_p, pel_r = self._pelvis_ahead(pelvis_meas_pos, pelvis_meas_rot, h)
                        q_next = leg_ik_floats(side, pel_p, pel_r, ankle_p, ankle_r)
            q_ref[lo : lo + 6] = q_now
            # Joint velocity feed-forward along the planned motion: damping toward zero velocity
            # (the authors' −Kd q̇) lags a 0.6 s swing by ~1.5 cm and the sway by ~0.1 s.
            if refresh_ff:
                self._qd_ref[lo : lo + 6] = [
                    (b - a) / h for a, b in zip(q_now, q_next, strict=True)
                ]
        self._ff_swing_side = swing_side

        # -- torques: LIPM feed-forward through the contacts + joint PD ----------------------
        loaded: tuple[str, ...]
        if in_ssp and support is not None:
            loaded = ("l",) if support == "L" else ("r",)
        else:
            loaded = ("l", "r")
        foot_frame = (
            frame if len(loaded) == 1 else SupportFrame(pelvis_rot_yaw)
        )  # the sole's axes, for its CoP limits
        if self._alpha_ldot > 0.0:
            self._filter_angular_momentum_rate(swing_side)
        mg = self.robot.mass_kg * GRAVITY
        ldx, ldy = self._ldot_f
        sag, lat = foot_frame.to_local(-ldy / mg, ldx / mg)
        if cfg.angular_momentum_axes == "sagittal":
            lat = 0.0
        tau_ff = self._contact_feedforward(
            loaded, cx, cy, pdx, pdy, foot_frame, cop_shift=foot_frame.to_world(sag, lat)
        )
        if t >= self._next_zmp_meas_s:  # telemetry only: 200 Hz is plenty
            self._next_zmp_meas_s = t + cfg.zmp_measure_period_s
            self._zmp_meas = self._measured_zmp(meas)
        tau = pd_torque(
            self.kp, self.kd, q_ref, meas.q_joints, meas.qd_joints - self._qd_ref, tau_ff
        )
        self._servo_ref = (t, q_ref, tau_ff)

        # The ZMP box lives in the support frame; the telemetry gives its world-axis extent.
        hx, hy = self._mpc_frame.box_extent_world(cfg.zmp_half_x_m, cfg.zmp_half_y_m)
        self.telemetry = Telemetry(
            time_s=t,
            step_index=k,
            phase=phase.name,
            cp_xy=xi,
            cp_ref_xy=np.array((crx, cry)),
            com_xy=np.array((cx, cy)),
            com_ref_xy=np.array((gx, gy)),
            zmp_des_xy=np.array((pdx, pdy)),
            zmp_ref_xy=np.array((zrx, zry)),
            zmp_lb_xy=np.array((zrx - hx, zry - hy)),
            zmp_ub_xy=np.array((zrx + hx, zry + hy)),
            zmp_meas_xy=self._zmp_meas,
            df_xy=self._mpc.df_xy,
            f_des_xy=self._f_des,
            f_opt_xy=f_opt,
            f_fix_xy=self._f_fix,
            t_ssp_opt_s=t_ssp_opt,
            dsp_S=self.scaler.S,
            dsp_s=self.scaler.s,
            mpc_found=bool(self._mpc.found),
            mpc_status=self._mpc.status,
            support_yaw_rad=frame.yaw_rad,
            mpc_solve_time_s=self._mpc.solve_time_s,
            stepping_found=step_found,
            stepping_solve_time_s=step_time,
        )
        return Command(torque=tau)

    def _servo_tick(self, meas: Measurement) -> Command:
        """Joint servo between whole-body ticks: PD on the last reference advanced along its
        velocity feed-forward (first-order hold), the contact feed-forward held."""
        assert self._servo_ref is not None
        t0, q_ref, tau_ff = self._servo_ref
        q_now = q_ref + (meas.time_s - t0) * self._qd_ref
        tau = pd_torque(
            self.kp, self.kd, q_now, meas.q_joints, meas.qd_joints - self._qd_ref, tau_ff
        )
        return Command(torque=tau)

    def _target_yaw(self, k: int) -> float:
        return float(self.schedule.landing_yaw_rad(k))

    def _swing_ankle(self, t_s: float, t_ssp_s: float, target_yaw: float) -> tuple[Vec3, Rot3]:
        assert self._liftoff is not None and self._f_des is not None
        x, y, z, yaw = swing_pose(
            t_s,
            t_ssp_s,
            self._liftoff,
            self._f_des,
            self._liftoff_yaw,
            target_yaw,
            self.config.swing_height_m,
        )
        return ankle_pose_for_sole_floats(x, y, z, yaw)

    def _pelvis_ahead(self, pos: Vec3, rot: Rot3, h_s: float) -> tuple[Vec3, Rot3]:
        """Pelvis pose h_s ahead, from its measured twist (base-frame velocity in robot.v)."""
        vx, vy, vz, wx, wy, wz = (self.robot.v[:6] * h_s).tolist()
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rot
        new_pos = (
            pos[0] + r00 * vx + r01 * vy + r02 * vz,
            pos[1] + r10 * vx + r11 * vy + r12 * vz,
            pos[2] + r20 * vx + r21 * vy + r22 * vz,
        )
        # rot · (I + [ω h]×): first order in ω h (h = 5 ms); exp3 would cost 10 µs for a
        # 1e-5 difference.
        new_rot = tuple(
            (a + b * wz - c * wy, -a * wz + b + c * wx, a * wy - b * wx + c) for a, b, c in rot
        )
        return new_pos, new_rot  # type: ignore[return-value]

    def _contact_feedforward(
        self,
        loaded: tuple[str, ...],
        cx: float,
        cy: float,
        px: float,
        py: float,
        foot_frame: SupportFrame,
        cop_shift: tuple[float, float] = (0.0, 0.0),
    ) -> np.ndarray:
        """Foot wrenches that realise the desired ZMP p_des: the weight split between the
        loaded feet by where the CoP (p_des + ``cop_shift``, the angular momentum's part)
        lies between them, each foot's CoP shifted (inside its sole, whose axes are
        ``foot_frame``'s) by what the split leaves over, and the LIPM horizontal force
        m ω² (c − p_des)."""
        cfg = self.config
        mass = self.robot.mass_kg
        w2 = mass * self.omega**2
        fx, fy = w2 * (cx - px), w2 * (cy - py)
        px, py = px + cop_shift[0], py + cop_shift[1]
        if len(loaded) == 2:
            lx, ly = self._feet_xy["l"].tolist()
            rx, ry = self._feet_xy["r"].tolist()
            dx, dy = lx - rx, ly - ry
            share_l = ((px - rx) * dx + (py - ry) * dy) / max(dx * dx + dy * dy, 1e-9)
            share_l = min(1.0, max(0.0, share_l))
            sx = share_l * lx + (1.0 - share_l) * rx
            sy = share_l * ly + (1.0 - share_l) * ry
        else:
            share_l = 1.0 if loaded[0] == "l" else 0.0
            sx, sy = self._feet_xy[loaded[0]].tolist()
        lo_x, hi_x = cfg.ankle_shift_x_m
        sag, lat = foot_frame.to_local(px - sx, py - sy)
        res_x, res_y = foot_frame.to_world(
            min(hi_x, max(lo_x, sag)), min(cfg.ankle_shift_y_m, max(-cfg.ankle_shift_y_m, lat))
        )
        fz = mass * GRAVITY
        frames, wrenches = [], []
        for side in loaded:
            sh = share_l if side == "l" else 1.0 - share_l
            frames.append(_SOLE_FRAME[side])
            wrenches.append(foot_wrench((sh * fx, sh * fy, sh * fz), (res_x, res_y)))
        return contact_wrench_torque(self.robot, frames, wrenches)

    @property
    def t_dsp_nominal_s(self) -> float:
        """The planned double support: step 0's halves, which the scaler never touches."""
        st = self.schedule.step(0)
        return st.t_dsp_in_s + st.t_dsp_out_s

    def _stepping_qp(
        self,
        k: int,
        xi: np.ndarray,
        t_sw: float,
        df1: np.ndarray,
        swing_side: str,
        frozen: bool,
        frame: SupportFrame,
    ) -> tuple[np.ndarray, float, bool, float]:
        """Eq. 7 for step k, built and solved in the support frame; the step in world xy."""
        assert self.stepping is not None and self._mpc is not None
        if frozen and self._fix_problem is not None:
            problem = self._fix_problem
        else:
            problem = self._stepping_problem(k, df1, swing_side, frame)
            # After the freeze the QP only feeds the DSP scaler (eq. 8): its nominals and
            # boxes are latched at the freeze, so F_opt − F_fix measures how far the CP has
            # drifted since, not the MPC re-planning a step that can no longer move (ΔF₁
            # and the predicted CP change every 20 ms and made F_opt jitter by ~1 cm).
            if frozen:
                self._fix_problem = problem
        frame = problem.frame
        xi_l = np.array(frame.to_local(*xi.tolist()))
        u0 = np.array(frame.to_local(*self.schedule.step(k).support_xy))
        t_nom = self.t_ssp_nominal_s
        f_nom, b_nom, f_lb, f_ub, b_lb, b_ub = (
            problem.f_nom,
            problem.b_nom,
            problem.f_lb,
            problem.f_ub,
            problem.b_lb,
            problem.b_ub,
        )
        sol = self.stepping.solve(xi_l, u0, t_sw, f_nom, t_nom, b_nom, f_lb, f_ub, b_lb, b_ub)
        found, solve_time = sol.found, sol.solve_time_s
        if not found:
            # Under a large push the nominal offset (from the MPC, which plans ZMP motion the
            # end-of-step model of eq. 3 does not know) can make eq. 7 infeasible. Dropping
            # the box on b keeps the problem feasible (U and τ are still bounded) and still
            # penalises b − b_nom; the failure stays counted in the telemetry.
            relaxed = self.stepping.solve(
                xi_l, u0, t_sw, f_nom, t_nom, b_nom, f_lb, f_ub, b_nom - 10.0, b_nom + 10.0
            )
            solve_time += relaxed.solve_time_s
            if relaxed.found:
                sol = relaxed
        step_xy = np.array(frame.to_world(*sol.step_xy.tolist()))
        return step_xy, sol.t_ssp_s, found, solve_time

    def _expected_drift(self, k: int, t: float, t_sw: float) -> np.ndarray:
        """How far the QP's step would have moved since the freeze had the CP followed the
        MPC's plan made before it (world xy [m]; DspScalerConfig.error_reference 'plan').

        Eq. 7 models the ZMP at the support foot's centre for the rest of the SSP; the MPC
        plans it a centimetre or so off (it tracks the CP), so on an undisturbed step F^opt
        drifts anyway (measured: 5.4 mm in every in-place step's fix window, 8-17 mm walking
        at 0.2 m/s -- as much as Fig. 4(a)'s push gives, 16.6 mm). The scaler is to react to
        a disturbance, so this planned part is taken out.
        """
        assert self._fix_plan is not None and self._fix_problem is not None
        assert self.stepping is not None
        samples, t0, at_freeze = self._fix_plan
        j = (t - t0) / self.config.mpc_ts_s
        j = min(max(j, 0.0), len(samples) - 1.0)
        i = min(int(j), len(samples) - 2)
        f = j - i
        xi = samples[i] + f * (samples[i + 1] - samples[i])
        pr = self._fix_problem
        fr = pr.frame
        sol = self.stepping.solve(
            np.array(fr.to_local(*xi.tolist())),
            np.array(fr.to_local(*self.schedule.step(k).support_xy)),
            t_sw,
            pr.f_nom,
            self.t_ssp_nominal_s,
            pr.b_nom,
            pr.f_lb,
            pr.f_ub,
            pr.b_nom - 10.0,  # the expected step only needs the equality, not b's box
            pr.b_nom + 10.0,
        )
        step = np.array(fr.to_world(*sol.step_xy.tolist()))
        if at_freeze is None:
            self._fix_plan = (samples, t0, step)
            return np.zeros(2)
        return step - at_freeze

    def _stepping_problem(
        self, k: int, df1: np.ndarray, swing_side: str, frame: SupportFrame
    ) -> SteppingProblem:
        """Eq. 7's nominals and boxes for step k now, in the support ``frame``."""
        assert self._mpc is not None
        t_end = self.schedule.t_ssp_end_s(k)
        u0x, _ = frame.to_local(*self.schedule.step(k).support_xy)
        f_nom, b_nom = stepping_nominals(
            self.spec,
            frame.to_local(*self.schedule.landing_xy(k)),
            frame.to_local(*df1.tolist()),
            frame.to_local(*self._sampled_at(self._mpc.cp_pred_xy, t_end)),
            frame.to_local(*self._sampled_at(self._mpc_ref.cp_ref_xy, t_end)),
        )
        anchor = frame.to_local(*self._swing_anchor(k, swing_side))
        (flx, fly), (fux, fuy), b_lb, b_ub = stepping_bounds(self.spec, f_nom, b_nom, anchor)
        # Leg reach: the landing stays within max_step_x_m of the support foot (sagittal).
        reach = self.config.max_step_x_m
        flx, fux = reach_interval(0.5 * (flx + fux), 0.5 * (fux - flx), u0x, reach)
        return SteppingProblem(
            frame,
            np.array(f_nom),
            np.array(b_nom),
            np.array((flx, fly)),
            np.array((fux, fuy)),
            np.array(b_lb),
            np.array(b_ub),
        )

    @property
    def t_ssp_nominal_s(self) -> float:
        """The planned SSP duration: step 0's, which the stepping QP never touches."""
        return self.schedule.step(0).t_ssp_s

    def _measured_zmp(self, meas: Measurement) -> np.ndarray:
        """ZMP [m] from the ankle force/torque sensors (sole plane 0.0685 m below them)."""
        d = 0.1585 - 0.09
        num = np.zeros(2)
        fz_sum = 0.0
        for side, w, touching in (
            ("l", meas.wrench_left, meas.contact_left),
            ("r", meas.wrench_right, meas.contact_right),
        ):
            if not touching or w[2] < 10.0:
                continue
            px = -(w[4] + d * w[0]) / w[2]
            py = (w[3] - d * w[1]) / w[2]
            pose = self.robot.frame_pose(f"{side}_foot")
            site = pose.translation + pose.rotation @ np.array([0.0, 0.0, -0.09])
            p_world = site[:2] + (pose.rotation @ np.array([px, py, 0.0]))[:2]
            num += w[2] * p_world
            fz_sum += w[2]
        return num / fz_sum if fz_sum > 0 else np.full(2, np.nan)
