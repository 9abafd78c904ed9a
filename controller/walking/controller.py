"""The walking controller: the paper's Fig. 1 as six stages run in order every tick (on the
quiet ticks, where nothing but the state moves, the same stages in flat floats:
controller/walking/quiet_tick.py)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from controller.footsteps import StepSchedule, VelocityPlanner
from controller.jit import warm_up
from controller.lipm import natural_frequency
from controller.methods import BalanceMpc, MethodSpec, method_spec
from controller.robot import Robot
from controller.stepping import SteppingQp
from controller.telemetry import Telemetry, TickSummary
from controller.types import Command, Measurement
from controller.walking.balance import Balance
from controller.walking.config import WalkingConfig
from controller.walking.contact import ContactFeedforward
from controller.walking.estimate import Estimator, support_frame
from controller.walking.leg_targets import LegTargets
from controller.walking.quiet_tick import QuietTick, quiet_parts
from controller.walking.servo import Servo
from controller.walking.step_adjustment import StepAdjuster


class WalkingController:
    """Walks a `StepSchedule` on the robot, from the state it is built on.

    Who writes the schedule: before this controller is built, whoever plans it (a
    `VelocityPlanner` or `plan_in_place`). From then on only this controller, inside
    `tick`, in this order: (1) with a ``planner``, its `update` every ``mpc_every_ticks``
    ticks re-plans the steps after the next one and keeps its preview ahead (a command given
    through `command_walk` / `stop_walking` takes effect there); (2) the step adjustment
    writes the current step: its SSP duration (stepping QP), at touchdown its landing and the
    next double support (DSP scaler). Everyone else only reads it.

    ``initial``: the measurement the walk starts from; ω comes from the CoM height above the
    ankles in it (the authors' choice) unless ``com_height_m`` is given.
    """

    def __init__(
        self,
        robot: Robot,
        schedule: StepSchedule,
        q_stand: np.ndarray,
        initial: Measurement,
        config: WalkingConfig | None = None,
        *,
        planner: VelocityPlanner | None = None,
        com_height_m: float | None = None,
    ) -> None:
        if planner is not None and planner.schedule is not schedule:
            raise ValueError("planner= must be the planner of schedule= (planner.schedule)")
        # Compile the tick's kernels now, not inside the first ticks (or in a forked child).
        warm_up()
        self.robot = robot
        self.config = cfg = config or WalkingConfig()
        spec = method_spec(cfg.method)
        if cfg.stepping is not None and spec.stepping is not None:
            spec = dataclasses.replace(spec, stepping=cfg.stepping)
        self.spec: MethodSpec = spec
        self.schedule = schedule
        self._planner = planner
        robot.update(initial.qpos, initial.qvel)
        c = robot.com()
        ankle_z = 0.5 * sum(robot.frame_pose(f"{s}_ankle").translation[2] for s in "lr")
        z_c = com_height_m if com_height_m is not None else float(c[2] - ankle_z)
        self.omega = natural_frequency(z_c)
        pelvis_z = float(robot.frame_pose("pelvis").translation[2])
        self.estimator = Estimator(robot, cfg, self.omega)
        self.balance = Balance(spec, cfg, schedule, self.omega, c)
        self.adjuster = StepAdjuster(spec, cfg, schedule, self.omega)
        self.legs = LegTargets(cfg, q_stand, pelvis_z, robot.tick_buffer)
        self.contact = ContactFeedforward(robot, cfg, self.omega)
        self.servo = Servo(robot.joint_names)
        self.ticks = 0  # control ticks run
        # The last whole-body tick, in two forms: `summary` made every whole-body tick (the
        # loops read it on each), `telemetry` built from the stages' outputs (`_tel_parts`,
        # kept as they were: NamedTuples and arrays no stage edits in place) when first read.
        self.summary: TickSummary | None = None
        self._telemetry: Telemetry | None = Telemetry.empty()
        self._tel_parts: tuple[Any, ...] = ()
        # The whole-body ticks where nothing but the state moves, in flat floats
        # (controller/walking/quiet_tick.py); None: every tick the full one (the reference).
        self.quiet: QuietTick | None = QuietTick(self)
        self._solved_tick = -1  # the last tick whose MPC solve the quiet path ran

    # -- what others read ----------------------------------------------------------------------
    @property
    def mpc(self) -> BalanceMpc:
        return self.balance.mpc

    @property
    def stepping(self) -> SteppingQp | None:
        return self.adjuster.stepping

    @property
    def mpc_failure_counts(self) -> dict[str, int]:
        """Failed MPC solves by solver status."""
        return self.balance.failure_counts

    @property
    def landings(self) -> dict[int, np.ndarray]:
        """Where each step's swing foot landed, world xy [m], by step index."""
        return self.adjuster.landings

    @property
    def planner(self) -> VelocityPlanner | None:
        """The velocity planner (read only: command it through this controller)."""
        return self._planner

    @property
    def telemetry(self) -> Telemetry:
        """The last whole-body tick's record (`Telemetry.empty()` before the first), built on
        first read and then the same object until the next whole-body tick."""
        tel = self._telemetry
        if tel is None:
            parts = self._tel_parts
            if parts and parts[0] is quiet_parts:  # a quiet tick's record: the stages' first
                parts = quiet_parts(*parts[1:])
            tel = self._telemetry = self._build_telemetry(*parts)
        return tel

    def _build_telemetry(
        self,
        t: float,
        k: int,
        phase: Any,
        est: Any,
        bal: Any,
        adj: Any,
        support_yaw_rad: float,
        limits: tuple[str, ...],
        support_xy: tuple[float, float] | None,
        problem: Any,
    ) -> Telemetry:
        # The ZMP box lives in the support frame; the telemetry gives its world-axis extent.
        plan = bal.plan
        sol = plan.solution
        hx, hy = plan.zmp_box_world
        zrx, zry = bal.zmp_ref_x, bal.zmp_ref_y
        in_ssp = support_xy is not None
        stepping = self.spec.stepping
        # The 2-vectors as rows of one array: one numpy call instead of seven, on a flat
        # tuple (half the cost of a nested one). One pair a line:
        # fmt: off
        rows = np.array((
            bal.cp_ref_x, bal.cp_ref_y,
            est.com_x, est.com_y,
            bal.com_ref_x, bal.com_ref_y,
            bal.zmp_des_x, bal.zmp_des_y,
            zrx, zry,
            zrx - hx, zry - hy,
            zrx + hx, zry + hy,
        )).reshape(7, 2)
        # fmt: on
        return Telemetry(
            t,
            k,
            phase.name,
            est.cp_xy,
            rows[0],
            rows[1],
            rows[2],
            rows[3],
            rows[4],
            rows[5],
            rows[6],
            est.zmp_meas_xy,
            sol.df_xy,
            adj.f_des,
            adj.f_opt,
            adj.f_fix,
            adj.t_ssp_opt,
            adj.dsp_S,
            adj.dsp_s,
            bool(sol.found),
            sol.solve_time_s,
            adj.step_found,
            adj.step_time_s,
            sol.status,
            support_yaw_rad,
            limits,
            support_foot_xy=support_xy,
            swing_t_s=phase.t_in_phase_s if in_ssp else None,
            t_ssp_range_s=(
                None
                if not in_ssp
                else (phase.duration_s, phase.duration_s)
                if stepping is None
                else (stepping.t_ssp_min_s, stepping.t_ssp_max_s)
            ),
            step_box_local=(
                None if problem is None else (np.array(problem.f_lb), np.array(problem.f_ub))
            ),
            step_box_yaw_rad=0.0 if problem is None else problem.frame.yaw_rad,
        )

    # -- walking commands (applied by the planner's next update, inside a tick) -------------------
    @property
    def walking_stopped(self) -> bool:
        """True when no walk command is taken: no planner (a fixed schedule), or it has
        ended its schedule."""
        return self._planner is None or self._planner.stopped

    def command_walk(self, vx_mps: float, vy_mps: float, yaw_rate_radps: float) -> None:
        """New velocity command (walking frame). ValueError outside the planner's limits;
        RuntimeError without a planner or once it was told to stop."""
        if self._planner is None:
            raise RuntimeError("command_walk needs a planner: this walk is a fixed schedule")
        self._planner.set_command(vx_mps, vy_mps, yaw_rate_radps)

    def stop_walking(self) -> None:
        """Feet together and stand, at the planner's next update (a fixed schedule ends by
        itself: nothing to do)."""
        if self._planner is not None:
            self._planner.stop()

    # -- the tick --------------------------------------------------------------------------------
    # The stages work in plain floats: at 0.5-2 kHz each numpy call on a 2- or 3-vector (~1 µs)
    # counts, and there were ~150 of them. Arrays are made once, for the telemetry.
    def tick(self, meas: Measurement) -> Command:
        """One 0.5 ms control tick: the joint servo always; every ``wholebody_every_ticks``
        ticks first estimate → balance → step adjustment → leg targets → contact
        feed-forward, through the stages' updates (the full tick) or, on a quiet tick, the
        same operations in `QuietTick.tick` (bit for bit, tests/test_quiet_tick.py)."""
        cfg = self.config
        n = self.ticks
        self.ticks = n + 1
        if self._planner is not None and n % cfg.mpc_every_ticks == 0:
            self._planner.update(meas.time_s)
        if n % cfg.wholebody_every_ticks != 0 and self.servo.holding:
            return self.servo.hold(meas)
        quiet = self.quiet
        if quiet is not None:
            cmd_quiet = quiet.tick(meas, n)
            if cmd_quiet is not None:
                return cmd_quiet
        t = meas.time_s
        dt = cfg.dt_s * cfg.wholebody_every_ticks  # the whole-body layer's period
        sched = self.schedule
        est = self.estimator.update(meas)
        phase = sched.locate(t)
        k = phase.k
        step = sched.step(k) if 0 <= k < sched.n_steps else None
        frame = support_frame(step, est.feet)
        bal = self.balance.update(
            t,
            est.cp_xy,
            phase,
            frame,
            est.feet,
            self.adjuster.liftoff,  # as the last tick left it
            # (unless the quiet path solved this tick already and then gave it to this one)
            n % cfg.mpc_every_ticks == 0 and self._solved_tick != n,
            dt,
        )
        adj = self.adjuster.update(meas, est, phase, step, frame, bal, dt)
        target_yaw = sched.landing_yaw_rad(k) if adj.swing_side is not None else 0.0
        legs = self.legs.update(
            meas, est, phase, bal, adj, float(target_yaw), n % cfg.velocity_ff_every_ticks == 0
        )
        tau_ff = self.contact.update(
            est.com_x, est.com_y, bal.zmp_des_x, bal.zmp_des_y, est.feet, adj.swing_side, frame
        )
        cmd = self.servo.track(meas, legs.q_ref, legs.qd_ref, tau_ff)

        sol = bal.plan.solution
        in_ssp = adj.swing_side is not None and step is not None
        limits = bal.plan.limits + adj.limits if adj.limits else bal.plan.limits
        self.summary = TickSummary(
            t,
            phase.name,
            math.hypot(est.cp_x - bal.cp_ref_x, est.cp_y - bal.cp_ref_y),
            limits,
            bool(sol.found),
            sol.status,
            sol.solve_time_s,
            adj.f_opt is not None,
            adj.step_found,
            adj.step_time_s,
        )
        # What the telemetry is built from, as this tick left it (the step's support point
        # and the stepping problem are read now: the schedule and the adjuster move on).
        self._tel_parts = (
            t,
            k,
            phase,
            est,
            bal,
            adj,
            frame.yaw_rad,
            limits,
            step.support_xy if in_ssp and step is not None else None,
            self.adjuster.last_problem if in_ssp else None,
        )
        self._telemetry = None
        if quiet is not None:
            quiet.capture(t, phase, adj.swing_side)
        return cmd
