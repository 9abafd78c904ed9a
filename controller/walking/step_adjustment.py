"""Stage 3, step adjustment: the stepping QP (eq. 7), its freeze at the fix margin, the DSP
scaler (eq. 8) with its expected-drift reference, and touchdowns.

This stage writes the current step into the schedule: the SSP the QP re-times
(`set_current_ssp`), at touchdown the landing (`set_landing`) and the scaled next double
support (`set_next_dsp`). Which stepping QP and scaler run is the method's
(controller/methods.py).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from controller.dsp_scaler import DspScaler, DspScalerConfig
from controller.footsteps import Phase, Step, StepSchedule
from controller.frames import SupportFrame
from controller.jit import entry_point
from controller.methods import MethodSpec, stepping_bounds, stepping_nominals
from controller.stepping import SteppingQp, SteppingSolution
from controller.types import Measurement
from controller.walking.balance import BalanceRef, MpcPlan, sampled_at
from controller.walking.config import WalkingConfig
from controller.walking.estimate import Estimate, Feet
from controller.walking.landing import Liftoff, reach_interval, swing_anchor
from controller.walking.limits import on_box, on_timing
from controller.walking.stepping_tick import (
    OUT_FLOATS,
    PROBLEM_FLOATS,
    limit_names,
    stepping_tick_compiled,
)

_ZERO2 = np.zeros(2)  # read only
# The problem inputs `stepping_tick` does not read when the problem is latched.
_NO_BUILD = (0.0,) * 13


class SteppingProblem(NamedTuple):
    """Eq. 7's data for one step, in the support ``frame``: nominal step F_nom and CP offset
    b_nom, boxes on U (f_lb, f_ub) and b (b_lb, b_ub), each an (x, y) pair of floats [m]
    (`SteppingQp.solve_xy` takes them as they are)."""

    frame: SupportFrame
    f_nom: tuple[float, float]
    b_nom: tuple[float, float]
    f_lb: tuple[float, float]
    f_ub: tuple[float, float]
    b_lb: tuple[float, float]
    b_ub: tuple[float, float]


def problem_from_floats(frame: SupportFrame, f: list[float]) -> SteppingProblem:
    """A problem from `stepping_tick`'s layout (`_problem_floats`'), in ``frame``."""
    return SteppingProblem(
        frame, (f[0], f[1]), (f[2], f[3]), (f[4], f[5]), (f[6], f[7]), (f[8], f[9]), (f[10], f[11])
    )


def _problem_floats(problem: SteppingProblem) -> tuple[float, ...]:
    """The problem's floats in `stepping_tick`'s layout (F_nom, b_nom, U's box, b's box)."""
    return (*problem.f_nom, *problem.b_nom, *problem.f_lb, *problem.f_ub, *problem.b_lb,
            *problem.b_ub)  # fmt: skip


class Adjustment(NamedTuple):
    """This tick's step adjustment, world xy [m].

    swing_side: 'l' | 'r' in single support, else None; liftoff: where the current (or last)
    swing began; f_des: the swing target (held from the last SSP through a double support);
    f_opt / t_ssp_opt: the stepping QP's step and SSP time this tick (None when it did not
    run), step_found / step_time_s its status and solve time; f_fix: the target frozen at
    the fix margin; dsp_S / dsp_s: the scaler's state and scale; hold: (side, (x, y, yaw))
    when a foot was taken as landed while still in the air: its leg reaches there.
    """

    swing_side: str | None
    liftoff: Liftoff | None
    f_des: np.ndarray | None
    f_opt: np.ndarray | None
    t_ssp_opt: float | None
    step_found: bool
    step_time_s: float
    f_fix: np.ndarray | None
    dsp_S: np.ndarray  # noqa: N815 (the paper's symbol)
    dsp_s: float
    hold: tuple[str, tuple[float, float, float]] | None
    limits: tuple[str, ...] = ()  # the stepping QP's bounds it sits on (walking/limits.py)


# ΔF₁, predicted CP and reference CP, world xy [m] (`StepAdjuster._plan_at_ssp_end`)
_PlanAtSspEnd = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]


def t_dsp_nominal_s(schedule: StepSchedule) -> float:
    """The planned double support: step 0's halves, which the scaler never touches."""
    st = schedule.step(0)
    return st.t_dsp_in_s + st.t_dsp_out_s


class StepAdjuster:
    """Owns the stepping QP (its warm-started solver), the DSP scaler, the swing's lift-off
    and target, the freeze (F_fix, the latched problem and plan), and the landings."""

    def __init__(
        self, spec: MethodSpec, config: WalkingConfig, schedule: StepSchedule, omega_per_s: float
    ) -> None:
        self.spec = spec
        self.config = cfg = config
        self.schedule = schedule
        self.stepping: SteppingQp | None = None
        if spec.stepping is not None:
            self.stepping = SteppingQp(spec.stepping, omega_per_s=omega_per_s)
        self.scaler = DspScaler(cfg.dsp if cfg.dsp_scaler else DspScalerConfig(enabled=False))
        self.liftoff: Liftoff | None = None
        self._f_des: np.ndarray | None = None  # current swing target [m]
        self._f_fix: np.ndarray | None = None
        self._fix_problem: SteppingProblem | None = None
        # (MPC's predicted CP samples, their t0, the QP's step on it at the freeze)
        self._fix_plan: tuple[np.ndarray, float, np.ndarray | None] | None = None
        self._landed_step = -1
        # (plan, SSP end [s], what eq. 7's nominals read from that plan there): the plan
        # changes every mpc_every_ticks, the SSP end when the QP re-times the step
        self._plan_memo: tuple[MpcPlan, float, _PlanAtSspEnd] | None = None
        # The last stepping problem solved (its boxes feed the capture region's drawing).
        self._last_problem: SteppingProblem | None = None
        # (frame, floats) of a problem the quiet tick solved, made a SteppingProblem on read
        self._last_problem_floats: tuple[SupportFrame, list[float]] | None = None
        self._late_landing: tuple[int, str] | None = None  # (step, side) landed in the air
        self.landings: dict[int, np.ndarray] = {}
        # Step 0 stays in the schedule (a planner keeps at least it): its SSP is the nominal
        # one, which the stepping QP never touches (it adjusts steps 1..n-2).
        self._step0 = schedule.step(0)
        # The compiled single-support path (stepping_tick.py), for the closed form.
        self._tick_kernel = None
        self._problem_buf = np.zeros(PROBLEM_FLOATS)
        self._fix_floats = np.zeros(PROBLEM_FLOATS)  # the latched problem's floats
        self._tick_out = np.zeros(OUT_FLOATS)
        qp = self.stepping
        if qp is not None and qp.backend == "closed_form":
            qc = qp.config
            self._tick_consts = np.array(
                (
                    1.0 if spec.footstep_from_mpc else 0.0,
                    *qc.step_half_width_xy_m,
                    *qc.offset_half_width_xy_m,
                    cfg.max_step_x_m,
                    qp.omega,
                    qp._t_ssp_min_s,
                    qp._t_ssp_max_s,
                    qp._tau_min,
                    qp._tau_max,
                ),
                dtype=float,
            )
            self._tick_weights = qp._weights
            self._tick_kernel = entry_point(
                stepping_tick_compiled,
                True,
                *(0.0,) * 21,
                self._tick_consts,
                self._tick_weights,
                self._problem_buf,
                self._tick_out,
            )

    @property
    def last_problem(self) -> SteppingProblem | None:
        """The last stepping problem solved (its boxes feed the capture region's drawing)."""
        pending = self._last_problem_floats
        if pending is not None:
            self._last_problem = problem_from_floats(*pending)
            self._last_problem_floats = None
        return self._last_problem

    @last_problem.setter
    def last_problem(self, problem: SteppingProblem | None) -> None:
        self._last_problem, self._last_problem_floats = problem, None

    def update(
        self,
        meas: Measurement,
        est: Estimate,
        phase: Phase,
        step: Step | None,
        frame: SupportFrame,
        bal: BalanceRef,
        dt: float,
    ) -> Adjustment:
        """``step``: the current step (phase.k's, None outside the schedule), ``frame`` its
        support frame."""
        cfg = self.config
        sched = self.schedule
        feet = est.feet
        k = phase.k
        t = meas.time_s
        plan = bal.plan
        in_ssp = phase.name == "ssp"
        support = step.support if step is not None else None
        swing_side = None
        f_opt = None
        t_ssp_opt = None
        hold = None
        step_found, step_time = True, 0.0
        limits: tuple[str, ...] = ()
        if in_ssp and step is not None:
            swing_side = "r" if support == "L" else "l"
            if self.liftoff is None or self.liftoff.k != k:  # SSP just began: remember lift-off
                self.liftoff = Liftoff(k, np.array(feet.xy[swing_side]), feet.yaw[swing_side])
                self._f_des = np.asarray(sched.landing_xy(k), dtype=float).copy()
                self._f_fix = None
                self._fix_problem = None
                self._fix_plan = None
                self.last_problem = None
            t_sw = phase.t_in_phase_s
            t_ssp = phase.duration_s
            frozen = t_sw >= t_ssp - cfg.fix_margin_s
            adjustable = 1 <= k <= sched.n_steps - 2
            f_des = self._f_des
            assert f_des is not None
            if self.stepping is not None and adjustable:
                f_opt, t_ssp_opt, step_found, step_time, limits = self._stepping_qp(
                    step, est.cp_xy, t_sw, plan, swing_side, frozen, frame, feet, phase
                )
                if not frozen:
                    f_des = self._f_des = f_opt
                    self._retime(k, t_ssp_opt, t_sw, t_ssp, dt)
            if frozen and self._f_fix is None:
                self._f_fix = f_des.copy()
                # the plan the "expected drift" follows
                self._fix_plan = (plan.solution.cp_pred_xy, plan.t0_s, None)
            self._scaler_tick(dt, frozen, f_opt, frame, step, t, t_sw)
        else:
            self.scaler.update(dt, False, _ZERO2, _ZERO2)
            if phase.name == "dsp_out" and self._landed_step != k and step is not None:
                hold = self._touchdown(meas, step, feet)
        if self._late_landing is not None:
            late_k, side = self._late_landing
            # A late touchdown is reported where the foot came down (once it touches as a
            # stance foot). (The plan keeps the target it was given at the scheduled
            # touchdown, which the held leg reaches for; measured in Fig. 3(a): 1.6 cm apart.)
            if side != swing_side and (meas.contact_left if side == "l" else meas.contact_right):
                self.landings[late_k] = np.array(feet.xy[side])
                self._late_landing = None
        return Adjustment(
            swing_side,
            self.liftoff,
            self._f_des,
            f_opt,
            t_ssp_opt,
            step_found,
            step_time,
            self._f_fix,
            self.scaler.S,
            self.scaler.s,
            hold,
            limits,
        )

    def _retime(self, k: int, t_ssp_opt_s: float, t_sw: float, t_ssp: float, dt: float) -> None:
        """The stepping QP's SSP time for step k, before the freeze."""
        # A step cannot end in the past: at least one more tick of swing.
        t_new = max(t_ssp_opt_s, t_sw + 2 * dt)
        # Re-timing the schedule costs ~20 µs; 0.1 ms changes are below a tick.
        if abs(t_new - t_ssp) > 1e-4:
            self.schedule.set_current_ssp(k, t_new)

    def _scaler_tick(
        self,
        dt: float,
        frozen: bool,
        f_opt: np.ndarray | None,
        frame: SupportFrame,
        step: Step,
        t: float,
        t_sw: float,
    ) -> None:
        """The DSP scaler's step in single support (eq. 8)."""
        # Eq. 8 counts F_opt − F_fix only inside the fix window (after the freeze), in
        # the support frame (its gains and the outward rule are sagittal / lateral).
        if frozen and f_opt is not None and self._f_fix is not None:
            fr = self._fix_problem.frame if self._fix_problem is not None else frame
            f_fix = self._f_fix
            # (the expected drift feeds only the scaler's error: ~20 µs a tick for nothing
            # with the scaler off)
            if self.config.dsp.error_reference == "plan" and self.scaler.config.enabled:
                f_fix = f_fix + self._expected_drift(step, t, t_sw)
            self.scaler.update(
                dt,
                True,
                fr.to_local(*f_opt.tolist()),
                fr.to_local(*f_fix.tolist()),
                fr.to_local(*step.support_xy),
            )
        else:
            self.scaler.update(dt, False, _ZERO2, _ZERO2)

    def _touchdown(
        self, meas: Measurement, step: Step, feet: Feet
    ) -> tuple[str, tuple[float, float, float]] | None:
        """Touchdown: the landing is where the foot is; the next DSP may be scaled. A foot
        still in the air (a long step at the leg's reach lands late) is taken at its target,
        and its leg keeps reaching there (the stance hold, returned)."""
        sched = self.schedule
        hold = None
        k = step.index
        self._landed_step = k
        side = "r" if step.support == "L" else "l"
        touching = meas.contact_left if side == "l" else meas.contact_right
        if touching or self._f_des is None:
            landed = np.array(feet.xy[side])
        else:
            landed = self._f_des.copy()
            x, y = landed.tolist()
            hold = (side, (x, y, float(sched.landing_yaw_rad(k))))
            self._late_landing = (k, side)
        self.landings[k] = landed
        if k + 1 < sched.n_steps:
            sched.set_landing(k, landed)
        if self.config.dsp_scaler:
            sched.set_next_dsp(k, self.scaler.t_dsp_scaled(t_dsp_nominal_s(sched)))
        return hold

    def _stepping_qp(
        self,
        step: Step,
        xi: np.ndarray,
        t_sw: float,
        plan: MpcPlan,
        swing_side: str,
        frozen: bool,
        frame: SupportFrame,
        feet: Feet,
        phase: Phase,
    ) -> tuple[np.ndarray, float, bool, float, tuple[str, ...]]:
        """Eq. 7 for ``step``, built and solved in the support frame; the step in world xy,
        and the bounds the solution sits on. One compiled call
        (controller/walking/stepping_tick.py) when the closed form finds an optimum;
        :meth:`_stepping_qp_reference` otherwise, and with the piqp backend. Its solve time
        is the compiled call's own (the problem, the solve and its bounds, timed inside it;
        the Python one's is `solve_xy`'s alone)."""
        lift = self.liftoff
        latched = frozen and self._fix_problem is not None
        k = step.index
        if (
            self._tick_kernel is None
            or lift is None
            or lift.k != k
            or phase.k != k
            or phase.name != "ssp"
        ):
            return self._stepping_qp_reference(
                step, xi, t_sw, plan, swing_side, frozen, frame, feet, phase
            )
        buf = self._problem_buf
        sx, sy = step.support_xy
        xi_x, xi_y = xi.tolist()
        if latched:
            assert self._fix_problem is not None
            solve_frame = self._fix_problem.frame
            buf[:] = self._fix_floats
            ok = self._tick_kernel(
                False, solve_frame.c, solve_frame.s, sx, sy, *_NO_BUILD,
                xi_x, xi_y, t_sw, self._step0.t_ssp_s, self._tick_consts,
                self._tick_weights, buf, self._tick_out,
            )  # fmt: skip
        else:
            solve_frame = frame
            sched = self.schedule
            (lx, ly) = sched.landing_xy(k)
            (d1x, d1y), (cpx, cpy), (crx, cry) = self._plan_at_ssp_end(plan, sched.t_ssp_end_s(k))
            fx, fy = feet.xy[swing_side]
            ox, oy = lift.xy.tolist()
            ok = self._tick_kernel(
                True, frame.c, frame.s, sx, sy, lx, ly, d1x, d1y, cpx, cpy, crx, cry,
                fx, fy, ox, oy, phase.t_in_phase_s / phase.duration_s,
                xi_x, xi_y, t_sw, self._step0.t_ssp_s, self._tick_consts,
                self._tick_weights, buf, self._tick_out,
            )  # fmt: skip
        if not ok:
            return self._stepping_qp_reference(
                step, xi, t_sw, plan, swing_side, frozen, frame, feet, phase
            )
        if latched:
            assert self._fix_problem is not None
            problem = self._fix_problem
        else:
            problem = problem_from_floats(frame, buf.tolist())
            if frozen:
                self._fix_problem = problem
                self._fix_floats = buf.copy()
        self.last_problem = problem
        ux, uy, t_ssp, _, bits, as_posed, solve_time = self._tick_out.tolist()
        return (
            np.array((ux, uy)),
            t_ssp,
            as_posed != 0.0,
            solve_time,
            limit_names(int(bits)),
        )

    def _stepping_qp_reference(
        self,
        step: Step,
        xi: np.ndarray,
        t_sw: float,
        plan: MpcPlan,
        swing_side: str,
        frozen: bool,
        frame: SupportFrame,
        feet: Feet,
        phase: Phase,
    ) -> tuple[np.ndarray, float, bool, float, tuple[str, ...]]:
        """:meth:`_stepping_qp` in Python (its reference, and its path where the compiled
        one does not go)."""
        assert self.stepping is not None
        if frozen and self._fix_problem is not None:
            problem = self._fix_problem
        else:
            problem = self._stepping_problem(step, plan, swing_side, frame, feet, phase)
            # After the freeze the QP only feeds the DSP scaler (eq. 8): its nominals and
            # boxes are latched at the freeze, so F_opt − F_fix measures how far the CP has
            # drifted since, not the MPC re-planning a step that can no longer move (ΔF₁
            # and the predicted CP change every 20 ms and made F_opt jitter by ~1 cm).
            if frozen:
                self._fix_problem = problem
                self._fix_floats = np.array(_problem_floats(problem))
        self.last_problem = problem
        frame = problem.frame
        xi_l = frame.to_local(*xi.tolist())
        u0 = frame.to_local(*step.support_xy)
        t_nom = self._step0.t_ssp_s  # the nominal SSP
        f_nom, b_nom, f_lb, f_ub, b_lb, b_ub = (
            problem.f_nom,
            problem.b_nom,
            problem.f_lb,
            problem.f_ub,
            problem.b_lb,
            problem.b_ub,
        )
        solve = self.stepping.solve_xy
        sol = solve(xi_l, u0, t_sw, f_nom, t_nom, b_nom, f_lb, f_ub, b_lb, b_ub)
        found, solve_time = sol.found, sol.solve_time_s
        relaxed_b = False
        if not found:
            # Under a large push the nominal offset (from the MPC, which plans ZMP motion the
            # end-of-step model of eq. 3 does not know) can make eq. 7 infeasible. Dropping
            # the box on b keeps the problem feasible (U and τ are still bounded) and still
            # penalises b − b_nom; the failure stays counted in the telemetry.
            bx, by = b_nom
            relaxed = solve(
                xi_l, u0, t_sw, f_nom, t_nom, b_nom, f_lb, f_ub,
                (bx - 10.0, by - 10.0), (bx + 10.0, by + 10.0),
            )  # fmt: skip
            solve_time += relaxed.solve_time_s
            if relaxed.found:
                sol, relaxed_b = relaxed, True
        step_xy = np.array(frame.to_world(*sol.step_xy.tolist()))
        limits = self._limits(sol, problem, u0[0], t_sw, relaxed_b)
        return step_xy, sol.t_ssp_s, found, solve_time, limits

    def _limits(
        self,
        sol: SteppingSolution,
        problem: SteppingProblem,
        u0x: float,
        t_sw: float,
        relaxed_b: bool,
    ) -> tuple[str, ...]:
        """The bounds of eq. 7 this solution sits on (support frame), see walking/limits.py;
        ``u0x``: the support foot's sagittal position in that frame."""
        if not sol.found:
            return ("stepping_failed",)
        assert self.stepping is not None
        qp_cfg = self.stepping.config
        reach = self.config.max_step_x_m
        out = on_box(
            "step",
            tuple(sol.step_xy.tolist()),
            problem.f_lb,
            problem.f_ub,
            (u0x - reach, u0x + reach),
        )
        if relaxed_b:
            out += ("stepping_relaxed",)
        else:
            out += on_box("offset", tuple(sol.offset_xy.tolist()), problem.b_lb, problem.b_ub)
        return out + on_timing(sol.t_ssp_s, t_sw, qp_cfg.t_ssp_min_s, qp_cfg.t_ssp_max_s)

    def _expected_drift(self, step: Step, t: float, t_sw: float) -> np.ndarray:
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
        bx, by = pr.b_nom
        sol = self.stepping.solve_xy(
            fr.to_local(*xi.tolist()),
            fr.to_local(*step.support_xy),
            t_sw,
            pr.f_nom,
            self._step0.t_ssp_s,  # the nominal SSP
            pr.b_nom,
            pr.f_lb,
            pr.f_ub,
            (bx - 10.0, by - 10.0),  # the expected step only needs the equality, not b's box
            (bx + 10.0, by + 10.0),
        )
        expected = np.array(fr.to_world(*sol.step_xy.tolist()))
        if at_freeze is None:
            self._fix_plan = (samples, t0, expected)
            return np.zeros(2)
        return expected - at_freeze

    def _plan_at_ssp_end(self, plan: MpcPlan, t_end_s: float) -> _PlanAtSspEnd:
        """What eq. 7's nominals take from the MPC ``plan`` (world xy [m]): its ΔF₁, and its
        predicted and reference CP at the SSP's end ``t_end_s``. The same for every tick
        until the plan or the step's timing changes (~40 ticks at 2 kHz), so kept: the
        interpolations cost ~2-3 µs a tick in the loop (numpy rows read cold)."""
        memo = self._plan_memo
        if memo is not None and memo[0] is plan and memo[1] == t_end_s:
            return memo[2]
        ts = self.config.mpc_ts_s
        sol = plan.solution
        df1_x, df1_y = sol.df_xy[0].tolist()
        out = (
            (df1_x, df1_y),
            sampled_at(sol.cp_pred_xy, plan.t0_s, ts, t_end_s),
            sampled_at(plan.ref.cp_ref_xy, plan.t0_s, ts, t_end_s),
        )
        self._plan_memo = (plan, t_end_s, out)
        return out

    def _stepping_problem(
        self,
        step: Step,
        plan: MpcPlan,
        swing_side: str,
        frame: SupportFrame,
        feet: Feet,
        phase: Phase,
    ) -> SteppingProblem:
        """Eq. 7's nominals and boxes for ``step`` now, in the support ``frame``."""
        sched = self.schedule
        k = step.index
        t_end = sched.t_ssp_end_s(k)
        u0x, _ = frame.to_local(*step.support_xy)
        df1, cp_pred_end, cp_ref_end = self._plan_at_ssp_end(plan, t_end)
        f_nom, b_nom = stepping_nominals(
            self.spec,
            frame.to_local(*sched.landing_xy(k)),
            frame.to_local(*df1),
            frame.to_local(*cp_pred_end),
            frame.to_local(*cp_ref_end),
        )
        anchor = frame.to_local(*swing_anchor(sched, k, feet.xy[swing_side], phase, self.liftoff))
        (flx, fly), (fux, fuy), b_lb, b_ub = stepping_bounds(self.spec, f_nom, b_nom, anchor)
        # Leg reach: the landing stays within max_step_x_m of the support foot (sagittal).
        reach = self.config.max_step_x_m
        flx, fux = reach_interval(0.5 * (flx + fux), 0.5 * (fux - flx), u0x, reach)
        return SteppingProblem(frame, f_nom, b_nom, (flx, fly), (fux, fuy), b_lb, b_ub)
