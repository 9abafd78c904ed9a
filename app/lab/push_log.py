"""What became of each push in the live lab: acting, settling, recovered (with the steps it
took, the CP error and how far a landing moved), fell, reset or superseded.

`PushRecord.follow` is fed the loop's 100 Hz telemetry samples; it reads the session and
never changes it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.core.pushes import Push
from controller.footsteps import StepSchedule
from controller.telemetry import Telemetry

# After the push ends, how long the robot has to stay up for the push to count as recovered.
PUSH_SETTLE_S = 2.0
# CP error [m] under which the robot counts as back on its reference (for "steps taken").
CP_RECOVERED_M = 0.03
# Outcomes a push can still leave (a reset or a newer push ends them).
OPEN_OUTCOMES = ("scheduled", "acting", "settling")


@dataclass
class PushRecord:
    id: int
    push: Push
    source: str
    timing: str
    submitted_wall_s: float
    step_index_at_start: int | None = None
    support_at_start: str | None = None
    first_force_wall_s: float | None = None
    outcome: str = "scheduled"  # scheduled|acting|settling|recovered|fell|reset|superseded
    # Landings (a single support ending) from the push's start until, after the push, the CP
    # is back within CP_RECOVERED_M of its reference with both feet down. Not in a single
    # support: a stepping QP that moved the swing foot has the CP near its reference while
    # that foot is still in the air, and the robot has not recovered until it lands. A push
    # in a single support counts its own step's landing; 0: ridden out without a step.
    steps_taken: int = 0
    max_cp_error_m: float = 0.0
    max_step_shift_m: float = 0.0  # largest move of a landing away from its plan [m]
    recovered_at_s: float | None = None
    # The shortest double support of the steps that ended between the push's start and its
    # outcome [s] (the DSP scaler shortens it; the nominal otherwise).
    min_dsp_s: float | None = None
    fell_at_s: float | None = None
    # Where it came in (the loop sets these): the episode, the tick it was applied before,
    # sha256 of the live qpos + qvel then (a replay with the live settings must start from
    # exactly those bytes), its what-if / replay ghosts, and its trace (TRACE_COLUMNS rows at
    # 100 Hz until its outcome) for the plots that overlay a ghost.
    episode: int = 0
    tick: int = 0
    state_sha: str | None = None
    ghost_ids: list[int] = field(default_factory=list)
    trace: list[tuple[float, ...]] = field(default_factory=list, repr=False)
    _last_step: int | None = None
    _last_phase: str | None = None

    def to_dict(self) -> dict[str, Any]:
        latency = (
            None
            if self.first_force_wall_s is None
            else 1e3 * (self.first_force_wall_s - self.submitted_wall_s)
        )
        return {
            "id": self.id,
            "episode": self.episode,  # a replay takes a push of the current episode only
            **self.push.to_dict(),
            "source": self.source,
            "timing": self.timing,
            "outcome": self.outcome,
            "steps_taken": self.steps_taken,
            "max_cp_error_m": self.max_cp_error_m,
            "max_step_shift_m": self.max_step_shift_m,
            "min_dsp_s": self.min_dsp_s,
            "fell_at_s": self.fell_at_s,
            "step_index_at_start": self.step_index_at_start,
            "tick": self.tick,
            "ghosts": list(self.ghost_ids),
            "support_at_start": self.support_at_start,
            "latency_ms": latency,
        }

    def follow(
        self,
        tel: Telemetry,
        *,
        fallen: bool,
        schedule: StepSchedule | None,
        planned_landing: tuple[int, tuple[float, float]] | None,
    ) -> str | None:
        """Advance the outcome with one telemetry sample; returns the event to report when
        the push ends (fell / recovered), else None. `planned_landing`: (step, xy) of the
        landing as planned when that step began, before the stepping QP moved it."""
        t = tel.time_s
        if self.outcome in ("recovered", "fell", "reset") or t < self.push.start_s:
            return None
        if self.outcome == "scheduled":
            self.outcome = "acting"
            self.step_index_at_start = tel.step_index
            self._last_step = tel.step_index
            if schedule is not None and 0 <= tel.step_index < schedule.n_steps:
                self.support_at_start = schedule.step(tel.step_index).support
        if fallen:
            self.outcome = "fell"
            self.fell_at_s = t
            return f"push {self.id}: fell"
        err = float(np.hypot(*(tel.cp_xy - tel.cp_ref_xy)))
        self.max_cp_error_m = max(self.max_cp_error_m, err)
        if self._last_phase == "ssp" and tel.phase != "ssp" and self.recovered_at_s is None:
            self.steps_taken += 1  # a landing (the pushed step's own counts)
        self._last_phase = tel.phase
        if tel.step_index != self._last_step:
            if schedule is not None and self._last_step is not None:
                dsp = _dsp_after_s(schedule, self._last_step)
                if dsp is not None:
                    self.min_dsp_s = dsp if self.min_dsp_s is None else min(self.min_dsp_s, dsp)
            self._last_step = tel.step_index
        if tel.phase == "ssp" and tel.f_des_xy is not None and planned_landing is not None:
            k_planned, xy = planned_landing
            if k_planned == tel.step_index:
                shift = float(np.hypot(*(tel.f_des_xy - np.asarray(xy))))
                self.max_step_shift_m = max(self.max_step_shift_m, shift)
        if t >= self.push.end_s:
            if self.outcome == "acting":
                self.outcome = "settling"
            if self.recovered_at_s is None and err < CP_RECOVERED_M and tel.phase != "ssp":
                self.recovered_at_s = t
            if t >= self.push.end_s + PUSH_SETTLE_S:
                self.outcome = "recovered"
                return f"push {self.id}: recovered, {self.steps_taken} step(s) taken"
        return None


def _dsp_after_s(schedule: StepSchedule, k: int) -> float | None:
    """The double support between step k and k + 1 [s] (its two halves), None off the plan."""
    if not (0 <= k < schedule.n_steps):
        return None
    st = schedule.step(k)
    nxt = schedule.step(k + 1) if k + 1 < schedule.n_steps else None
    return float(st.t_dsp_out_s + (nxt.t_dsp_in_s if nxt is not None else st.t_dsp_out_s))
