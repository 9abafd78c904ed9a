"""The quiet whole-body tick: the walking tick's stages in flat floats, for the ticks where
nothing but the state moves.

Most whole-body ticks at 2 kHz change nothing but numbers: the same phase of the same step,
the same MPC plan (it is re-solved every 40 ticks), a schedule no one re-timed, no touchdown,
no freeze. On those ticks `WalkingController.tick` spends ~60 µs of Python between the
compiled kernels on the stages' named results (the estimate, the balance references, the
adjustment, the phase, the support frame, ...) that the next stage unpacks again. A quiet
tick does the same operations, in the same order, on plain floats straight into the kernels,
and makes the named results only if someone reads the telemetry.

What makes a tick quiet is kept by the last full tick (`QuietTick.capture`): the phase's time
interval, the schedule's revision and the MPC plan it ran on, and what it read from them (the
step's support and landing, the lift-off, the landing yaw, the plan at the SSP's end). Any
change of those, an MPC / planner tick, the freeze window (the stepping problem latches, the
DSP scaler's error runs), a touchdown, a late landing: a full tick. The full tick stays the
reference: tests/test_quiet_tick.py runs walks both ways and compares every tick's state,
summary and telemetry bit for bit.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from controller.frames import SupportFrame, mean_yaw
from controller.telemetry import TickSummary
from controller.types import Command, Measurement
from controller.walking.balance import BalanceRef, MpcPlan
from controller.walking.estimate import Estimate, Feet, measured_zmp
from controller.walking.step_adjustment import (
    _NO_BUILD,
    _ZERO2,
    Adjustment,
    problem_from_floats,
)
from controller.walking.stepping_tick import limit_names

if TYPE_CHECKING:
    from controller.walking.controller import WalkingController


class _Quiet(NamedTuple):
    """What a full tick left for the quiet ticks after it (`QuietTick.capture`)."""

    revision: int  # the schedule's
    plan: MpcPlan  # the MPC plan (identity)
    t_from_s: float  # the phase's interval [from, until) [s]
    t_until_s: float
    phase_start_s: float
    phase_duration_s: float
    k: int
    phase: str
    support_left: bool | None  # None: no current step (the feet's mean heading)
    swing_side: str | None
    stepping: bool  # the compiled stepping tick runs (an adjustable SSP)
    t_freeze_s: float  # time in the SSP from which the problem latches [s]
    frozen: bool  # captured after the freeze: the quiet ticks are the frozen ones
    step: Any  # the current Step (None outside the schedule)
    # the stepping tick's per-step inputs: support xy, landing xy, ΔF₁, predicted / reference
    # CP at the SSP's end, the lift-off xy
    step_inputs: tuple[float, ...]
    liftoff: Any  # Liftoff | None
    liftoff_yaw_rad: float
    target_yaw_rad: float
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
        step_inputs: tuple[float, ...] = ()
        lift = adjuster.liftoff
        t_freeze = math.inf
        plan = ctrl.balance._plan
        support_xy = None
        if plan is None:
            return
        frozen = False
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
                (d1x, d1y), (cpx, cpy), (crx, cry) = adjuster._plan_at_ssp_end(
                    plan, sched.t_ssp_end_s(k)
                )
                sx, sy = step.support_xy
                lx, ly = sched.landing_xy(k)
                ox, oy = lift.xy.tolist()
                step_inputs = (sx, sy, lx, ly, d1x, d1y, cpx, cpy, crx, cry, ox, oy)
        self._quiet = _Quiet(
            sched.revision,
            plan,
            memo[0],
            memo[1],
            memo[4],
            memo[5],
            k,
            phase.name,
            None if step is None else step.support == "L",
            swing_side,
            stepping,
            t_freeze,
            frozen,
            step,
            step_inputs,
            lift,
            0.0 if lift is None else lift.yaw_rad,
            float(sched.landing_yaw_rad(k)) if swing_side is not None else 0.0,
            support_xy,
        )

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
            or n % cfg.mpc_every_ticks == 0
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
        est_stage, bal_stage, adjuster = ctrl.estimator, ctrl.balance, ctrl.adjuster
        robot = ctrl.robot
        dt = self._dt
        # Stage 1, the estimate (Estimator.update)
        robot.update(meas.qpos, meas.qvel)
        (
            cx, cy, _, vx, vy, _,
            lx, ly, yaw_l, rx, ry, yaw_r,
            p0, p1, p2, r00, r01, r02, r10, r11, r12, r20, r21, r22,
            b0, b1, b2, b3, b4, b5,
        ) = robot.tick_floats  # fmt: skip
        mid_yaw = mean_yaw(yaw_l, yaw_r)
        a = est_stage._alpha_lpf
        fx, fy = est_stage._v_com_f
        fx += a * (vx - fx)
        fy += a * (vy - fy)
        omega = est_stage.omega
        xix, xiy = cx + fx / omega, cy + fy / omega
        # the support frame (support_frame)
        frame = SupportFrame(
            mid_yaw if q.support_left is None else yaw_l if q.support_left else yaw_r
        )
        # Stage 2, balance between solves (Balance.update)
        plan = q.plan
        frac = min(1.0, max(0.0, (t - plan.t0_s) / bal_stage.config.mpc_ts_s))
        (p0x, p0y, p1x, p1y), (z0x, z0y, z1x, z1y), (c0x, c0y, c1x, c1y) = plan.first
        pdx, pdy = p0x + frac * (p1x - p0x), p0y + frac * (p1y - p0y)
        zrx, zry = z0x + frac * (z1x - z0x), z0y + frac * (z1y - z0y)
        crx, cry = c0x + frac * (c1x - c0x), c0y + frac * (c1y - c0y)
        w = bal_stage.omega
        gx, gy = bal_stage._c_ref
        gx += dt * w * (crx - gx)
        gy += dt * w * (cry - gy)
        vrx, vry = w * (crx - gx), w * (cry - gy)
        # Stage 3, step adjustment (StepAdjuster.update, an SSP before its freeze or a double
        # support after its touchdown): the stepping tick first, as the only part that can
        # refuse (a problem the closed form cannot solve goes to the full tick, with nothing
        # written yet)
        swing_side = q.swing_side
        f_opt = None
        t_ssp_opt = None
        step_found, step_time = True, 0.0
        limits: tuple[str, ...] = ()
        problem = None
        retimed = False
        t_ssp = q.phase_duration_s
        kernel = adjuster._tick_kernel
        if q.stepping and kernel is not None:
            sx, sy, llx, lly, d1x, d1y, cpx, cpy, cfx, cfy, ox, oy = q.step_inputs
            swx, swy = (lx, ly) if swing_side == "l" else (rx, ry)
            buf, out = adjuster._problem_buf, adjuster._tick_out
            fixed = adjuster._fix_problem
            if frozen:  # the latched problem, in its frame (StepAdjuster._stepping_qp)
                assert fixed is not None
                fr = fixed.frame
                buf[:] = adjuster._fix_floats
                t0 = time.perf_counter()
                ok = kernel(
                    False, fr.c, fr.s, sx, sy, *_NO_BUILD, xix, xiy, t_sw,
                    adjuster._step0.t_ssp_s, adjuster._tick_consts, adjuster._tick_weights,
                    buf, out,
                )  # fmt: skip
            else:
                t0 = time.perf_counter()
                ok = kernel(
                    True, frame.c, frame.s, sx, sy, llx, lly, d1x, d1y, cpx, cpy, cfx, cfy,
                    swx, swy, ox, oy, t_sw / t_ssp,
                    xix, xiy, t_sw, adjuster._step0.t_ssp_s, adjuster._tick_consts,
                    adjuster._tick_weights, buf, out,
                )  # fmt: skip
            step_time = time.perf_counter() - t0
            if not ok:
                return None
            # the problem as floats, a SteppingProblem only when read (~1.5 µs a tick)
            problem = fixed if frozen else (frame, buf.tolist())
            ux, uy, t_opt, _, bits, as_posed = out.tolist()
            t_ssp_opt = t_opt
            f_opt = np.array((ux, uy))
            step_found = as_posed != 0.0
            limits = limit_names(int(bits))
        # From here the tick is the quiet one: the stages' state is written.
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
            if not frozen:
                adjuster._f_des = f_opt
                revision = ctrl.schedule.revision
                adjuster._retime(q.k, t_opt, t_sw, t_ssp, dt)
                retimed = ctrl.schedule.revision != revision
        if swing_side is not None:
            adjuster._scaler_tick(dt, frozen, f_opt, frame, q.step, t, t_sw)
        else:
            adjuster.scaler.update(dt, False, _ZERO2, _ZERO2)
        f_des = adjuster._f_des
        # Stage 4, leg targets (LegTargets.update, no stance hold to take)
        if swing_side is not None:
            assert f_des is not None
            (ox, oy), oyaw = q.liftoff.xy.tolist(), q.liftoff_yaw_rad
            fdx, fdy = f_des.tolist()
            leg_t_sw, leg_t_ssp = t_sw, t_ssp
        else:
            ox = oy = oyaw = fdx = fdy = leg_t_sw = 0.0
            leg_t_ssp = 1.0
        legs = ctrl.legs
        q_ref, qd_ref = legs.update_floats(
            meas, swing_side, n % cfg.velocity_ff_every_ticks == 0,
            mid_yaw, gx, gy, vrx, vry, fx, fy, ox, oy, oyaw, fdx, fdy, leg_t_sw, leg_t_ssp,
            q.target_yaw_rad,
        )  # fmt: skip
        # Stage 5, contact feed-forward; stage 6, the joint servo
        tau_ff = ctrl.contact.update_floats(
            cx, cy, pdx, pdy, lx, ly, rx, ry, swing_side, frame, mid_yaw
        )
        cmd = ctrl.servo.track(meas, q_ref, qd_ref, tau_ff)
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
        # One flat record (the robot's floats as the list it made): the stages' named
        # results are made from it when the telemetry is read (`quiet_parts`).
        ctrl._tel_parts = (
            quiet_parts, t, q, t_sw, frame, all_limits, problem, dsp_S, dsp_s,
            robot.tick_floats, xix, xiy, fx, fy, mid_yaw, est_stage._zmp_meas,
            pdx, pdy, zrx, zry, crx, cry, gx, gy, vrx, vry,
            f_des, f_opt, t_ssp_opt, step_found, step_time, adjuster._f_fix, limits,
        )  # fmt: skip
        ctrl._telemetry = None
        self.ticks += 1
        if retimed:
            from controller.footsteps import Phase

            self.capture(t, Phase(q.k, q.phase, t_sw, t_ssp), swing_side)
        return cmd


def quiet_parts(
    t: float,
    q: _Quiet,
    t_sw: float,
    frame: SupportFrame,
    limits: tuple[str, ...],
    problem: Any,
    dsp_S: np.ndarray,  # noqa: N803
    dsp_s: float,
    tf: list[float],
    xix: float,
    xiy: float,
    fx: float,
    fy: float,
    mid_yaw: float,
    zmp_meas: np.ndarray,
    *rest: Any,
) -> tuple[Any, ...]:
    """A quiet tick's record as the full tick's `_tel_parts` (the stages' named results),
    made when its telemetry is read."""
    from controller.footsteps import Phase

    (
        cx, cy, _, vx, vy, _,
        lx, ly, yaw_l, rx, ry, yaw_r,
        p0, p1, p2, r00, r01, r02, r10, r11, r12, r20, r21, r22,
        b0, b1, b2, b3, b4, b5,
    ) = tf  # fmt: skip
    pdx, pdy, zrx, zry, crx, cry, gx, gy, vrx, vry = rest[:10]
    f_des, f_opt, t_ssp_opt, step_found, step_time, f_fix, adj_limits = rest[10:]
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
