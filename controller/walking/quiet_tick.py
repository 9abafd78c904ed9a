"""The quiet whole-body tick: the walking tick's stages in flat floats, for the ticks where
nothing but the state moves.

Most whole-body ticks at 2 kHz change nothing but numbers: the same phase of the same step,
a schedule no one re-timed, no touchdown, no freeze. On those ticks `WalkingController.tick`
spent ~60 µs of Python between the compiled kernels on the stages' named results (the
estimate, the balance references, the adjustment, the phase, the support frame, ...) that the
next stage unpacks again. A quiet tick does the same operations, in the same order, in one
compiled call on the stages' own arrays (controller/walking/quiet_kernels.py: the robot's
update, the estimate, the balance between solves, the stepping tick, the legs, the contact
feed-forward, the servo), then the schedule's and the DSP scaler's Python, and makes the named
results only if someone reads the telemetry. On the MPC's tick (every 40th) it solves the MPC
first, as `Balance.update` does, and captures the new plan.

What makes a tick quiet is kept by the last full tick or MPC solve (`QuietTick.capture`): the
phase's time interval, the schedule's revision and the MPC plan, and what it read from them
(the step's support and landing, the lift-off, the landing yaw, the plan at the SSP's end).
Any change of those (a planner's re-plan, a re-timed step), the freeze (the stepping problem
latches, the DSP scaler's error runs), a touchdown, a late landing: a full tick. The full
tick stays the reference: tests/test_quiet_tick.py runs walks both ways and compares every
tick's state, summary and telemetry bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from controller.footsteps import Phase
from controller.frames import SupportFrame
from controller.jit import entry_point
from controller.robot import TICK_FLOATS
from controller.telemetry import TickSummary
from controller.types import Command, Measurement
from controller.walking.balance import BalanceRef, MpcPlan
from controller.walking.estimate import Estimate, Feet, measured_zmp, support_frame
from controller.walking.quiet_kernels import (
    CAP_ALPHA,
    CAP_CP_REF,
    CAP_DT,
    CAP_FIX_COS,
    CAP_FIX_SIN,
    CAP_FLOATS,
    CAP_LIFTOFF,
    CAP_OMEGA_BAL,
    CAP_OMEGA_EST,
    CAP_PHASE_START,
    CAP_STEP_INPUTS,
    CAP_STEP_MODE,
    CAP_SUPPORT,
    CAP_SWING,
    CAP_T0,
    CAP_T_NOM,
    CAP_T_SSP,
    CAP_TARGET_YAW,
    CAP_TS,
    CAP_ZMP_DES,
    RES_COM_REF,
    RES_CP,
    RES_CP_REF,
    RES_FLOATS,
    RES_MID_YAW,
    RES_SIN,
    RES_VCOM_F,
    RES_VCOM_REF,
    RES_YAW,
    RES_ZMP_DES,
    STEP_BUILD,
    STEP_LATCHED,
    STEP_NONE,
    quiet_whole_body_compiled,
)
from controller.walking.step_adjustment import (
    _ZERO2,
    Adjustment,
    problem_from_floats,
)
from controller.walking.stepping_tick import limit_names

if TYPE_CHECKING:
    from controller.walking.controller import WalkingController


class _Quiet(NamedTuple):
    """What a full tick left for the quiet ticks after it (`QuietTick.capture`); the floats
    the compiled call reads are in `QuietTick._cap` (quiet_kernels.CAP_*)."""

    revision: int  # the schedule's
    plan: MpcPlan  # the MPC plan (identity)
    t_from_s: float  # the phase's interval [from, until) [s]
    t_until_s: float
    phase_start_s: float
    phase_duration_s: float
    k: int
    phase: str
    swing_side: str | None
    stepping: bool  # the compiled stepping tick runs (an adjustable SSP)
    t_freeze_s: float  # time in the SSP from which the problem latches [s]
    frozen: bool  # captured after the freeze: the quiet ticks are the frozen ones
    step: Any  # the current Step (None outside the schedule)
    liftoff: Any  # Liftoff | None
    support_xy: tuple[float, float] | None  # for the telemetry, in single support


class QuietTick:
    """The quiet path of one `WalkingController` (it reads and writes the stages' state, as
    their own updates do)."""

    def __init__(self, ctrl: WalkingController) -> None:
        self.ctrl = ctrl
        self._quiet: _Quiet | None = None
        cfg = ctrl.config
        self._dt = cfg.dt_s * cfg.wholebody_every_ticks
        self.ticks = 0  # quiet ticks run (tests and benchmarks read it)
        self.solves = 0  # MPC solves run by the quiet path (`_new_plan`)
        # The compiled call's arrays (controller/walking/quiet_kernels.py): the stages'
        # own, which their updates read and write as well.
        robot, legs, contact = ctrl.robot, ctrl.legs, ctrl.contact
        kin = robot.kin
        self._robot_arrays = robot.update_arrays
        self._leg_arrays = (legs._inputs, legs._consts, legs._hold, legs.q_stand)
        self._contact_arrays = (
            contact._state,
            contact._consts,
            kin.leg_momentum,
            kin.sole_jac,
            kin.com_jac,
        )
        self._servo_gains = (ctrl.servo.kp, ctrl.servo.kd)
        self._n_joints = nj = robot.n_joints
        self._cap = np.zeros(CAP_FLOATS)  # the per-walk constants now, the rest by `capture`
        self._cap[CAP_ALPHA] = ctrl.estimator._alpha_lpf
        self._cap[CAP_OMEGA_EST] = ctrl.estimator.omega
        self._cap[CAP_TS] = ctrl.balance.config.mpc_ts_s
        self._cap[CAP_OMEGA_BAL] = ctrl.balance.omega
        self._cap[CAP_DT] = self._dt
        self._res = np.zeros(RES_FLOATS)
        # its machine code for these arrays (the state's in any layout, as `Robot.update`)
        any_q, any_v = np.zeros((robot.model.nq, 2))[:, 0], np.zeros((robot.model.nv, 2))[:, 0]
        adjuster = ctrl.adjuster
        if adjuster._tick_kernel is not None:  # the closed form's constants and weights
            self._step_args = (adjuster._tick_consts, adjuster._tick_weights)
        else:  # (never read: no quiet tick runs the stepping tick then)
            self._step_args = (np.zeros(11), (0.0,) * 7)
        self._step_arrays = (adjuster._problem_buf, adjuster._tick_out)
        out = np.empty(nj)
        self._kernel: Callable[..., bool] = entry_point(
            quiet_whole_body_compiled, any_q, any_v, *self._robot_arrays, self._cap,
            *(0.0,) * 7, True, True, True, *self._step_args, *self._step_arrays,
            np.zeros(len(adjuster._problem_buf)), *self._leg_arrays, out, out,
            *self._contact_arrays, out, *self._servo_gains, out, self._res,
        )  # fmt: skip

    # -- the full tick's part --------------------------------------------------------------------
    def capture(self, t: float, phase: Any, swing_side: str | None) -> None:
        """After a full or quiet tick at time ``t`` in ``phase`` (``swing_side``: the
        adjustment's): keep what the quiet ticks after it may reuse. If the tick changed the
        schedule (the stepping QP re-timed the step, a touchdown placed the landing and the
        next double support), the phase is looked up again first: the next tick's full path
        would find the same."""
        ctrl = self.ctrl
        sched = ctrl.schedule
        adjuster = ctrl.adjuster
        self._quiet = None
        memo = sched._phase_memo
        if memo is None or memo[2] != phase.k or memo[3] != phase.name:
            phase = sched.locate(t)
            memo = sched._phase_memo
            if phase.name == "ssp" and swing_side is None:
                return  # (a double support re-timed into a single support: the lift-off)
            if phase.name != "ssp":
                swing_side = None
        if memo is None or not memo[0] <= t < memo[1] or adjuster._late_landing is not None:
            return
        k = phase.k
        step = sched.step(k) if 0 <= k < sched.n_steps else None
        if phase.name == "dsp_out" and adjuster._landed_step != k:
            return  # (the touchdown is a full tick's)
        stepping = False
        lift = adjuster.liftoff
        t_freeze = math.inf
        plan = ctrl.balance._plan
        support_xy = None
        if plan is None:
            return
        frozen = False
        cap = self._cap
        if swing_side is not None:
            if step is None or lift is None or lift.k != k or adjuster._f_des is None:
                return
            support_xy = step.support_xy
            # The freeze (F_fix and the plan of the expected drift kept, the problem latched)
            # is a full tick's; the ticks after it are quiet again, frozen.
            t_freeze = phase.duration_s - ctrl.config.fix_margin_s
            frozen = t - memo[4] >= t_freeze
            if frozen and adjuster._f_fix is None:
                return
            if adjuster.stepping is not None and 1 <= k <= sched.n_steps - 2:
                if adjuster._tick_kernel is None or (frozen and adjuster._fix_problem is None):
                    return
                stepping = True
                # the stepping tick's inputs (StepAdjuster._stepping_qp's): the support foot;
                # to build the problem, the planned landing, the plan's ΔF₁ and predicted /
                # reference CP at the SSP's end and the lift-off; once latched, its frame
                i = CAP_STEP_INPUTS
                cap[i : i + 2] = step.support_xy
                if frozen:
                    assert adjuster._fix_problem is not None
                    fr = adjuster._fix_problem.frame
                    cap[CAP_FIX_COS], cap[CAP_FIX_SIN] = fr.c, fr.s
                else:
                    (d1x, d1y), (cpx, cpy), (crx, cry) = adjuster._plan_at_ssp_end(
                        plan, sched.t_ssp_end_s(k)
                    )
                    cap[i + 2 : i + 12] = (*sched.landing_xy(k), d1x, d1y, cpx, cpy, crx, cry,
                                           *lift.xy.tolist())  # fmt: skip
                cap[CAP_T_NOM] = adjuster._step0.t_ssp_s
            cap[CAP_LIFTOFF : CAP_LIFTOFF + 3] = (*lift.xy.tolist(), lift.yaw_rad)
            cap[CAP_TARGET_YAW] = sched.landing_yaw_rad(k)
        else:  # (the legs' inputs then hold zeros there, as `WalkingController.tick` gives)
            cap[CAP_LIFTOFF : CAP_LIFTOFF + 3] = 0.0
            cap[CAP_TARGET_YAW] = 0.0
        cap[CAP_SWING] = -1.0 if swing_side is None else 0.0 if swing_side == "l" else 1.0
        cap[CAP_STEP_MODE] = STEP_NONE if not stepping else STEP_LATCHED if frozen else STEP_BUILD
        cap[CAP_SUPPORT] = 0.0 if step is None else 1.0 if step.support == "L" else 2.0
        cap[CAP_T0] = plan.t0_s
        cap[CAP_ZMP_DES : CAP_CP_REF + 4] = plan.first[0] + plan.first[1] + plan.first[2]
        cap[CAP_PHASE_START], cap[CAP_T_SSP] = memo[4], memo[5]
        self._quiet = _Quiet(
            sched.revision,
            plan,
            memo[0],
            memo[1],
            memo[4],
            memo[5],
            k,
            phase.name,
            swing_side,
            stepping,
            t_freeze,
            frozen,
            step,
            lift,
            support_xy,
        )

    def _new_plan(self, meas: Measurement, n: int, q: _Quiet, t_sw: float) -> _Quiet | None:
        """An MPC tick that is otherwise quiet: the estimate's CP and feet
        (`Estimator.cp_preview`, nothing written but the robot's update), the MPC solve
        on them (`Balance._solve`, as `Balance.update` calls it), and the quiet tick captured
        again on the new plan. The solve is said to the controller (``_solved_tick``): if
        this tick still goes to the full path (the capture or the stepping tick refuses), it
        keeps this plan and does not solve again (a second solve would start from the first
        one's warm start)."""
        ctrl = self.ctrl
        robot = ctrl.robot
        robot.update(meas.qpos, meas.qvel)
        feet, _, _, xix, xiy = ctrl.estimator.cp_preview(robot.tick_floats)
        xi = np.array((xix, xiy))
        phase = Phase(q.k, q.phase, t_sw, q.phase_duration_s)
        t = meas.time_s
        bal_stage = ctrl.balance
        bal_stage._plan = bal_stage._solve(
            t, xi, phase, support_frame(q.step, feet), feet, ctrl.adjuster.liftoff
        )
        ctrl._solved_tick = n
        self.solves += 1
        self.capture(t, phase, q.swing_side)
        return self._quiet

    # -- the quiet tick ------------------------------------------------------------------------
    def tick(self, meas: Measurement, n: int) -> Command | None:
        """The whole-body tick ``n`` if it is quiet (its command), else None (nothing
        changed: the full tick runs)."""
        q = self._quiet
        ctrl = self.ctrl
        cfg = ctrl.config
        t = meas.time_s
        if (
            q is None
            or not q.t_from_s <= t < q.t_until_s
            or ctrl.schedule.revision != q.revision
            or ctrl.balance._plan is not q.plan
            or ctrl.adjuster._late_landing is not None
        ):
            return None
        t_sw = t - q.phase_start_s  # (as `locate` forms it)
        frozen = t_sw >= q.t_freeze_s
        if frozen != q.frozen:
            return None  # the freeze: F_fix and the problem latch in a full tick
        if n % cfg.mpc_every_ticks == 0:  # the MPC's tick: a new plan first
            q = self._new_plan(meas, n, q, t_sw)
            if q is None:
                return None
        est_stage, bal_stage, adjuster = ctrl.estimator, ctrl.balance, ctrl.adjuster
        robot = ctrl.robot
        dt = self._dt
        swing_side = q.swing_side
        f_des = adjuster._f_des
        fdx, fdy = f_des.tolist() if swing_side is not None else (0.0, 0.0)  # type: ignore[union-attr]
        legs = ctrl.legs
        refresh = n % cfg.velocity_ff_every_ticks == 0 or swing_side != legs._ff_swing_side
        qd_ref = legs._qd_ref.copy() if refresh else legs._qd_ref
        nj = self._n_joints
        q_ref, tau_ff, tau = np.empty(nj), np.empty(nj), np.empty(nj)
        # The stages in one compiled call (quiet_kernels.quiet_whole_body): the estimate,
        # balance between solves, the stepping tick (the only part that can refuse: a problem
        # the closed form cannot solve goes to the full tick with no stage's state written but
        # the robot's update, which the full tick does again, and on the MPC's tick the plan
        # `_new_plan` solved, which the full tick keeps), the leg targets, the contact
        # feed-forward and the joint servo; their floats into ``res``, the robot's first.
        res = self._res
        ok = self._kernel(
            meas.qpos, meas.qvel, *self._robot_arrays, self._cap, t, *est_stage._v_com_f,
            *bal_stage._c_ref, fdx, fdy, meas.contact_left, meas.contact_right, refresh,
            *self._step_args, *self._step_arrays, adjuster._fix_floats, *self._leg_arrays,
            q_ref, qd_ref, *self._contact_arrays, tau_ff, *self._servo_gains, tau, res,
        )  # fmt: skip
        robot.updated()
        if not ok:
            return None
        r = res.tolist()
        fx, fy, xix, xiy = r[RES_VCOM_F : RES_CP + 2]
        yaw, fc, fs = r[RES_YAW : RES_SIN + 1]
        crx, cry, gx, gy = r[RES_CP_REF : RES_COM_REF + 2]
        frame = SupportFrame.from_parts(yaw, fc, fs)
        # Stage 3's Python: the stepping tick's answer kept, the step re-timed, the DSP
        # scaler's step (StepAdjuster.update, an SSP before its freeze or a double support
        # after its touchdown)
        f_opt = None
        t_ssp_opt = None
        step_found, step_time = True, 0.0
        limits: tuple[str, ...] = ()
        problem = None
        retimed = False
        t_ssp = q.phase_duration_s
        if q.stepping:
            fixed = adjuster._fix_problem
            # the problem as floats, a SteppingProblem only when read (~1.5 µs a tick)
            problem = fixed if frozen else (frame, adjuster._problem_buf.tolist())
            ux, uy, t_opt, _, bits, as_posed, step_time = adjuster._tick_out.tolist()
            t_ssp_opt = t_opt
            f_opt = np.array((ux, uy))
            step_found = as_posed != 0.0
            limits = limit_names(int(bits))
        # The stages' state the kernel did not write.
        est_stage._v_com_f = (fx, fy)
        bal_stage._c_ref = (gx, gy)
        if t >= est_stage._next_zmp_meas_s:  # telemetry only (Estimator.update)
            est_stage._next_zmp_meas_s = t + est_stage.config.zmp_measure_period_s
            est_stage._zmp_meas = measured_zmp(robot, meas)
        if problem is not None:
            if frozen:
                adjuster.last_problem = fixed
            else:
                adjuster._last_problem_floats = problem  # type: ignore[assignment]
                adjuster._last_problem = None
                adjuster._f_des = f_des = f_opt
                revision = ctrl.schedule.revision
                adjuster._retime(q.k, t_opt, t_sw, t_ssp, dt)
                retimed = ctrl.schedule.revision != revision
        if swing_side is not None:
            adjuster._scaler_tick(dt, frozen, f_opt, frame, q.step, t, t_sw)
        else:
            adjuster.scaler.update(dt, False, _ZERO2, _ZERO2)
        legs._ff_swing_side = swing_side
        legs._qd_ref = qd_ref
        ctrl.servo._held = (t, q_ref, qd_ref, tau_ff)
        plan = q.plan
        sol = plan.solution
        all_limits = plan.limits + limits if limits else plan.limits
        ctrl.summary = TickSummary(
            t,
            q.phase,
            math.hypot(xix - crx, xiy - cry),
            all_limits,
            bool(sol.found),
            sol.status,
            sol.solve_time_s,
            f_opt is not None,
            step_found,
            step_time,
        )
        scaler = adjuster.scaler
        if scaler.config.enabled:
            dsp_S, dsp_s = scaler.S, scaler.s  # noqa: N806
        else:  # (S stays zero, s is 0: the scaler's own answers, without its property calls)
            dsp_S, dsp_s = np.zeros(2), 0.0  # noqa: N806
        # One flat record (the compiled estimate's floats as the list read above): the
        # stages' named results are made from it when the telemetry is read (`quiet_parts`).
        ctrl._tel_parts = (
            quiet_parts, t, q, t_sw, frame, all_limits, problem, dsp_S, dsp_s, r,
            est_stage._zmp_meas, f_des, f_opt, t_ssp_opt, step_found, step_time,
            adjuster._f_fix, limits,
        )  # fmt: skip
        ctrl._telemetry = None
        self.ticks += 1
        if retimed:
            self.capture(t, Phase(q.k, q.phase, t_sw, t_ssp), swing_side)
        return Command(torque=tau)


def quiet_parts(
    t: float,
    q: _Quiet,
    t_sw: float,
    frame: SupportFrame,
    limits: tuple[str, ...],
    problem: Any,
    dsp_S: np.ndarray,  # noqa: N803
    dsp_s: float,
    r: list[float],
    zmp_meas: np.ndarray,
    f_des: np.ndarray | None,
    f_opt: np.ndarray | None,
    t_ssp_opt: float | None,
    step_found: bool,
    step_time: float,
    f_fix: np.ndarray | None,
    adj_limits: tuple[str, ...],
) -> tuple[Any, ...]:
    """A quiet tick's record as the full tick's `_tel_parts` (the stages' named results),
    made when its telemetry is read (``r``: `quiet_estimate`'s floats, the robot's first)."""
    (
        cx, cy, _, vx, vy, _,
        lx, ly, yaw_l, rx, ry, yaw_r,
        p0, p1, p2, r00, r01, r02, r10, r11, r12, r20, r21, r22,
        b0, b1, b2, b3, b4, b5,
    ) = r[:TICK_FLOATS]  # fmt: skip
    fx, fy, xix, xiy, mid_yaw = r[RES_VCOM_F : RES_MID_YAW + 1]
    pdx, pdy, zrx, zry, crx, cry, gx, gy, vrx, vry = r[RES_ZMP_DES : RES_VCOM_REF + 2]
    feet = Feet({"l": (lx, ly), "r": (rx, ry)}, {"l": yaw_l, "r": yaw_r}, mid_yaw)
    est = Estimate(
        cx, cy, xix, xiy, np.array((xix, xiy)), fx, fy, vx, vy, feet, (p0, p1, p2),
        ((r00, r01, r02), (r10, r11, r12), (r20, r21, r22)), (b0, b1, b2, b3, b4, b5),
        zmp_meas,
    )  # fmt: skip
    bal = BalanceRef(pdx, pdy, zrx, zry, crx, cry, gx, gy, vrx, vry, q.plan)
    adj = Adjustment(
        q.swing_side, q.liftoff, f_des, f_opt, t_ssp_opt, step_found, step_time, f_fix, dsp_S,
        dsp_s, None, adj_limits,
    )  # fmt: skip
    phase = Phase(q.k, q.phase, t_sw, q.phase_duration_s)
    if type(problem) is tuple:  # (frame, floats) of a problem the tick built (not latched)
        problem = problem_from_floats(*problem)
    in_ssp = q.swing_side is not None
    return (
        t,
        q.k,
        phase,
        est,
        bal,
        adj,
        frame.yaw_rad,
        limits,
        q.support_xy if in_ssp else None,
        problem if in_ssp else None,
    )
