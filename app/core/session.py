"""One simulated robot with its controller: the unit both the live lab and batch runs tick.

`Session.tick()` advances one 0.5 ms control tick: measure → controller → physics. Nothing in
here sleeps or looks at the wall clock; pacing belongs to the caller.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.core.overrides import walking_config
from app.core.pushes import Push
from app.core.sim import Sim, SimConfig
from controller.assets import CONTROL_DT_S
from controller.dsp_scaler import DspScalerConfig
from controller.footsteps import StepSchedule, VelocityPlanner, plan_in_place
from controller.methods import method_spec
from controller.robot import Robot
from controller.standing import StandingController
from controller.telemetry import Telemetry, TickSummary
from controller.walking import WalkingConfig, WalkingController

SCENARIOS = ("stand", "walk-in-place", "paper-fig3a", "paper-fig4a", "walk")
PUSH_STEP_INDEX = 4  # the paper's 5th step, left support
PAPER_PUSH_N = 225.0
CONTROL_HZ = 1.0 / CONTROL_DT_S  # 2 kHz: the model's timestep (controller/assets.py)
WHOLEBODY_HZ = (2000.0, 1000.0, 500.0)
# The nominal double support time a session (and so the lab, the sweep, the CLI) accepts [s].
T_DSP_RANGE_S = (0.05, 0.6)


class ScenarioError(ValueError):
    """An unknown scenario or bad session setting; the message lists what is allowed."""


@dataclass(frozen=True)
class SessionConfig:
    """Everything that defines an episode (frozen, picklable: batch workers get a copy)."""

    scenario: str = "walk-in-place"
    method: str = "proposed"
    dsp_scaler: bool = False
    dsp: DspScalerConfig = field(default_factory=DspScalerConfig)
    t_dsp_s: float = 0.3
    t_ssp_s: float = 0.6
    # Rate of the walking controller's whole-body layer (controller/walking/); the joint
    # servo always runs at the 2 kHz control rate.
    wholebody_hz: float = 500.0
    n_steps: int = 14
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    yaw_rate_radps: float = 0.0
    pushes: tuple[Push, ...] = ()
    sim: SimConfig = field(default_factory=SimConfig)
    # ("section.field", value) pairs on the controller's configs (app/core/overrides.py, --set)
    overrides: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if self.scenario not in SCENARIOS:
            raise ScenarioError(
                f"scenario={self.scenario!r} is unknown; valid scenarios: {', '.join(SCENARIOS)}"
            )
        method_spec(self.method)  # raises with the list of valid names
        if self.wholebody_hz not in WHOLEBODY_HZ:
            raise ScenarioError(
                f"wholebody_hz={self.wholebody_hz} is not allowed; valid rates: "
                f"{', '.join(f'{hz:g}' for hz in WHOLEBODY_HZ)} Hz"
            )
        lo, hi = T_DSP_RANGE_S
        if not (lo <= self.t_dsp_s <= hi):
            raise ScenarioError(
                f"t_dsp_s={self.t_dsp_s} is outside the allowed range [{lo}, {hi}] s"
            )
        if not (1 <= self.n_steps <= 200):
            raise ScenarioError(f"n_steps={self.n_steps} is outside the allowed range [1, 200]")
        self.walking_config()  # an override that cannot apply is refused here, by name

    def walking_config(self) -> WalkingConfig:
        """The walking controller's config: method, scaler, rate and the overrides."""
        return walking_config(
            self.method,
            self.dsp_scaler,
            self.dsp,
            round(CONTROL_HZ / self.wholebody_hz),
            self.overrides,
        )


def paper_push_start_s(config: SessionConfig, remaining_fraction: float) -> float:
    """Start of a push when `remaining_fraction` of step 4's SSP is left (planned timing)."""
    if not (0.0 < remaining_fraction <= 1.0):
        raise ScenarioError(
            f"remaining_fraction={remaining_fraction} is outside the allowed range (0, 1]"
        )
    sched = plan_in_place(config.n_steps, t_dsp_s=config.t_dsp_s, t_ssp_s=config.t_ssp_s)
    t0 = sched.t_ssp_start_s(PUSH_STEP_INDEX)
    return t0 + (1.0 - remaining_fraction) * config.t_ssp_s


def scenario_pushes(scenario: str, config: SessionConfig) -> tuple[Push, ...]:
    """The paper's pushes: 225 N for 0.2 s toward −x at 70 % (Fig. 3a) / 30 % (Fig. 4a) left."""
    if scenario == "paper-fig3a":
        return (Push(PAPER_PUSH_N, 270.0, paper_push_start_s(config, 0.7), 0.2),)
    if scenario == "paper-fig4a":
        return (Push(PAPER_PUSH_N, 270.0, paper_push_start_s(config, 0.3), 0.2),)
    return ()


class Session:
    """Sim + controller for one episode. Owned by one thread."""

    def __init__(self, config: SessionConfig) -> None:
        self.config = config
        self.sim = Sim(config.sim)
        self.robot = Robot()
        self.q_stand = self.sim.data.qpos[7:].copy()
        self.walker: WalkingController | None = None
        self.stander: StandingController | None = None
        self.ticks = 0
        # The balance MPC solves on every mpc_every_ticks-th tick (50 Hz); the planner with it.
        self.mpc_every_ticks = config.walking_config().mpc_every_ticks
        # Sim time at the start of the last tick [s]: a push starting later has not acted yet.
        self.last_tick_start_s = -math.inf
        if config.scenario == "stand":
            self.stander = StandingController(self.robot, self.q_stand)
        else:
            self.schedule, planner = self._make_schedule()
            self.planned = self.schedule.copy()
            self.walker = WalkingController(
                self.robot,
                self.schedule,
                self.q_stand,
                self.sim.measure(),
                config.walking_config(),
                planner=planner,
            )
        for push in config.pushes:
            self.sim.add_push(push)

    def _feet_xy(self) -> tuple[np.ndarray, np.ndarray]:
        left = self.sim.data.site_xpos[self.sim.model.site("l_sole_site").id][:2].copy()
        right = self.sim.data.site_xpos[self.sim.model.site("r_sole_site").id][:2].copy()
        return left, right

    def _make_schedule(self) -> tuple[StepSchedule, VelocityPlanner | None]:
        cfg = self.config
        left, right = self._feet_xy()
        if cfg.scenario == "walk":
            planner = VelocityPlanner(left, right, 0.0, t_dsp_s=cfg.t_dsp_s, t_ssp_s=cfg.t_ssp_s)
            planner.set_command(cfg.vx_mps, cfg.vy_mps, cfg.yaw_rate_radps)
            return planner.update(0.0), planner
        return plan_in_place(
            cfg.n_steps,
            t_dsp_s=cfg.t_dsp_s,
            t_ssp_s=cfg.t_ssp_s,
            y_init_m=float(left[1]),
            x_m=float(0.5 * (left[0] + right[0])),
        ), None

    @property
    def time_s(self) -> float:
        return self.sim.time_s

    @property
    def telemetry(self) -> Telemetry | None:
        """The walker's last whole-body tick, built when read (None while standing)."""
        return self.walker.telemetry if self.walker is not None else None

    @property
    def tick_summary(self) -> TickSummary | None:
        """The walker's last whole-body tick in brief (what a loop reads on every tick: a new
        object each whole-body tick); None while standing."""
        return self.walker.summary if self.walker is not None else None

    def add_push(self, push: Push) -> None:
        self.sim.add_push(push)

    def adopt(self, config: SessionConfig) -> None:
        """Become the session of `config`: this push-free session's config plus its pushes.

        For a history simulated without pushes and continued as a pushed trial
        (app/batch/fork_at_push.py). Refused unless the configs differ only in the pushes and
        no push would have acted on a tick already run; then the session is what a fresh one
        of `config` would be now.
        """
        if self.config.pushes or self.sim.pushes:
            raise ScenarioError("adopt applies to a push-free session; this one has pushes")
        if dataclasses.replace(config, pushes=()) != self.config:
            raise ScenarioError(
                f"config {config!r} differs from this session's {self.config!r} beyond pushes"
            )
        for push in config.pushes:
            if push.start_s <= self.last_tick_start_s:
                raise ScenarioError(
                    f"push start_s={push.start_s} s would have acted on the tick at "
                    f"{self.last_tick_start_s} s already run; allowed: after it"
                )
        self.config = config
        for push in config.pushes:
            self.sim.add_push(push)

    def tick(self) -> None:
        meas = self.sim.measure()
        self.last_tick_start_s = meas.time_s
        if self.walker is not None:
            cmd = self.walker.tick(meas)
        else:
            assert self.stander is not None
            cmd = self.stander.tick(meas)
        self.sim.step(cmd.torque)
        self.ticks += 1

    def walk_end_s(self) -> float:
        """When the planned walk ends (inf for continuous walking)."""
        if self.walker is None or self.walker.planner is not None:
            return math.inf
        return self.schedule.t_walk_end_s

    def steps_report(self) -> list[dict[str, Any]]:
        """Per step: support, timing and planned vs. landed positions of its swing foot."""
        if self.walker is None:
            return []
        out = []
        sched = self.schedule
        for k in range(sched.n_steps):
            st = sched.step(k)
            if sched.t_start_s(k) > self.sim.time_s:
                break
            nxt = sched.step(k + 1) if k + 1 < sched.n_steps else None
            t_dsp = st.t_dsp_out_s + (nxt.t_dsp_in_s if nxt is not None else st.t_dsp_out_s)
            planned = (
                self.planned.landing_xy(k) if k < self.planned.n_steps else sched.landing_xy(k)
            )
            landed = self.walker.landings.get(k)
            out.append(
                {
                    "index": k,
                    "support": st.support,
                    "start_s": sched.t_start_s(k),
                    "t_ssp_s": st.t_ssp_s,
                    "t_dsp_s": t_dsp,
                    "planned_xy": [float(v) for v in planned],
                    "landed_xy": None if landed is None else [float(v) for v in landed],
                }
            )
        return out
