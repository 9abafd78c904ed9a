"""Footstep schedule: which foot supports when and where (paper Sec. III and VI-B protocol).

Time line of step k (half-open intervals, seconds of simulation time)::

    [t_start_k, +t_dsp_in_k)   'dsp_in'   both feet down, weight moves onto the support foot
    [.., +t_ssp_k)             'ssp'      support foot down, the other foot swings
    [.., +t_dsp_out_k)         'dsp_out'  both feet down, weight moves toward the landed foot

Step k+1 starts where step k ends, so the double support between SSP k and SSP k+1 is
t_dsp_out_k + t_dsp_in_{k+1}. Supports alternate; the swing foot of step k lifts off from the
support position of step k-1 (for k = 0: its initial position) and lands at the support
position of step k+1 (for the last step: at the schedule's ``final_xy``). Before step 0 the
robot stands for ``t_stand_s`` ('stand', k = -1); after the last step it stands ('done', k = n).

Start times are cached and recomputed lazily from the first step whose duration changed, so
``t_start_s(k)`` and ``locate(t)`` stay cheap on long schedules that are edited every tick.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import numpy as np

Foot = Literal["L", "R"]
XY = tuple[float, float]

_DURATIONS = ("t_dsp_in_s", "t_ssp_s", "t_dsp_out_s")


def other_foot(foot: Foot) -> Foot:
    """'L' -> 'R', 'R' -> 'L'."""
    return "R" if foot == "L" else "L"


def check_duration(name: str, value: float) -> float:
    """``value`` as float if finite and > 0 [s], else ValueError naming it."""
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name}={value!r} s is not allowed: need a finite duration > 0 s")
    return v


def check_xy(name: str, value: Any) -> XY:
    """``value`` as an (x, y) tuple of finite floats [m], else ValueError naming it."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}={value!r} is not allowed: need 2 finite numbers (x, y) in m")
    return (float(arr[0]), float(arr[1]))


def _two_sum(a: float, b: float) -> tuple[float, float]:
    """(a + b rounded, its exact rounding error) (Knuth's TwoSum)."""
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


def _check_finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name}={value!r} is not allowed: need a finite number")
    return v


@dataclass
class Step:
    """One step: the support foot's pose and the three phase durations.

    ``support_xy`` is stored as a tuple (not an array) so it cannot be edited in place behind
    the schedule's back. Every assignment is validated; once the step belongs to a
    ``StepSchedule``, changing a duration also refreshes the schedule's cached start times,
    and ``index``/``support`` are frozen (they are fixed by the step's place in the sequence).
    """

    index: int
    support: Foot
    support_xy: XY  # [m] world frame
    support_yaw_rad: float
    t_dsp_in_s: float
    t_ssp_s: float
    t_dsp_out_s: float

    @property
    def duration_s(self) -> float:
        """t_dsp_in + t_ssp + t_dsp_out [s]."""
        return self.t_dsp_in_s + self.t_ssp_s + self.t_dsp_out_s

    @property
    def swing(self) -> Foot:
        """The foot that swings during this step's SSP."""
        return other_foot(self.support)

    def __setattr__(self, name: str, value: Any) -> None:
        owner = self.__dict__.get("_owner")
        if name in _DURATIONS:
            value = check_duration(name, value)
        elif name == "support_xy":
            value = check_xy(name, value)
        elif name == "support_yaw_rad":
            value = _check_finite(name, value)
        elif name in ("index", "support"):
            if owner is not None:
                raise AttributeError(f"Step.{name} is fixed once the step is in a schedule")
            if name == "support" and value not in ("L", "R"):
                raise ValueError(f"support={value!r} is not allowed: need 'L' or 'R'")
            if name == "index" and (int(value) != value or value < 0):
                raise ValueError(f"index={value!r} is not allowed: need an integer >= 0")
            value = value if name == "support" else int(value)
        object.__setattr__(self, name, value)
        if owner is not None:
            owner.revision += 1
            if name in _DURATIONS:
                owner._invalidate_from(self.index)


class Phase(NamedTuple):
    """Where a time falls in the schedule.

    k: step index, -1 while standing before step 0, n_steps once all steps are done.
    name: 'stand' | 'dsp_in' | 'ssp' | 'dsp_out' | 'done'.
    t_in_phase_s: time since the phase began [s]. duration_s: its length [s] (inf for 'done').
    """

    k: int
    name: str
    t_in_phase_s: float
    duration_s: float


class FootPoses(NamedTuple):
    """Planned poses of both feet: xy [m] world frame and yaw [rad]."""

    left_xy: XY
    right_xy: XY
    left_yaw_rad: float
    right_yaw_rad: float

    def xy(self, foot: Foot) -> XY:
        return self.left_xy if foot == "L" else self.right_xy

    def yaw_rad(self, foot: Foot) -> float:
        return self.left_yaw_rad if foot == "L" else self.right_yaw_rad


class StepSchedule:
    """Standing time, the initial feet, the steps and where the last swing foot lands.

    Args:
        t_stand_s: standing time before step 0 [s] (> 0); step 0 starts at t = t_stand_s.
        left_xy, right_xy: initial foot positions [m]; the support foot of step 0 must be
            where it already stands (its ``support_xy`` equals its initial position).
        steps: at least one ``Step``; ``steps[i].index == i`` and supports alternate. The
            schedule takes ownership (a step can belong to one schedule only).
        final_xy: where the swing foot of the last step lands [m].
        left_yaw_rad, right_yaw_rad: initial foot yaws [rad].
        final_yaw_rad: yaw of the last landing [rad]; default: the last support's yaw.

    Change it through the setters (``set_current_ssp``, ``set_landing``, ``set_next_dsp``,
    ``append_step``, ``truncate``) or by assigning Step fields; both are validated. Once a
    ``WalkingController`` walks it, that controller is its only writer (who writes what:
    controller/walking/controller.py); everyone else reads.
    """

    def __init__(
        self,
        t_stand_s: float,
        left_xy: Any,
        right_xy: Any,
        steps: list[Step],
        final_xy: Any,
        *,
        left_yaw_rad: float = 0.0,
        right_yaw_rad: float = 0.0,
        final_yaw_rad: float | None = None,
    ) -> None:
        self._t_stand_s = check_duration("t_stand_s", t_stand_s)
        self._init = FootPoses(
            check_xy("left_xy", left_xy),
            check_xy("right_xy", right_xy),
            _check_finite("left_yaw_rad", left_yaw_rad),
            _check_finite("right_yaw_rad", right_yaw_rad),
        )
        if len(steps) == 0:
            raise ValueError("steps=[] is not allowed: a schedule needs at least 1 step")
        for i, st in enumerate(steps):
            if st.index != i:
                raise ValueError(f"steps[{i}].index={st.index} is not allowed: need {i}")
            if i > 0 and st.support == steps[i - 1].support:
                raise ValueError(
                    f"steps[{i}].support={st.support!r} repeats steps[{i - 1}]: supports alternate"
                )
            if st.__dict__.get("_owner") is not None:
                raise ValueError(f"steps[{i}] already belongs to a schedule: pass a copy")
        s0 = steps[0]
        if np.hypot(*np.subtract(s0.support_xy, self._init.xy(s0.support))) > 1e-9:
            raise ValueError(
                f"steps[0].support_xy={s0.support_xy} must equal the initial "
                f"{s0.support} foot position {self._init.xy(s0.support)}"
            )
        self._steps: list[Step] = []
        self._starts: list[float] = [self._t_stand_s]  # starts[j] valid for j < len; [n] = end
        self._starts_lo: list[float] = [0.0]  # rounding residue of each start [s]
        # (from, until [s], k, phase name, its start [s], its duration [s]) of `locate`
        self._phase_memo: tuple[float, float, int, str, float, float] | None = None
        # Counts every change of the schedule (a step's timing or place, steps added or
        # dropped, the final landing): what was read from it holds while it stays the same.
        self.revision = 0
        for st in steps:
            self._adopt(st)
        self._final_xy = check_xy("final_xy", final_xy)
        yaw = steps[-1].support_yaw_rad if final_yaw_rad is None else final_yaw_rad
        self._final_yaw_rad = _check_finite("final_yaw_rad", yaw)

    # --- internal -------------------------------------------------------------------------
    def _adopt(self, st: Step) -> None:
        object.__setattr__(st, "_owner", self)
        self._steps.append(st)
        self.revision += 1

    def _invalidate_from(self, k: int) -> None:
        """Step k's duration changed: the starts of steps k+1.. are stale (and the phase
        `locate` keeps)."""
        del self._starts[k + 1 :]
        del self._starts_lo[k + 1 :]
        self._phase_memo = None

    def _starts_through(self, j: int) -> list[float]:
        """The start list, valid at least through index j (j <= n_steps)."""
        s, lo = self._starts, self._starts_lo
        for i in range(len(s) - 1, j):
            st = self._steps[i]
            # Double-double running sum: start times are the correctly rounded sums of the
            # durations, so 2.0 + 14 * (0.15 + 0.6 + 0.15) is 14.6, not 14.600000000000003,
            # and simulation ticks that fall on a phase boundary land on the right side.
            hi, err = s[i], lo[i]
            for d in (st.t_dsp_in_s, st.t_ssp_s, st.t_dsp_out_s):
                hi, e = _two_sum(hi, d)
                err += e
            hi, err = _two_sum(hi, err)
            s.append(hi)
            lo.append(err)
        return s

    def _check_k(self, k: int, hi: int | None = None) -> int:
        hi = len(self._steps) - 1 if hi is None else hi
        if type(k) is int and 0 <= k <= hi:  # the tick's case, first (several calls a tick)
            return k
        if int(k) != k or not 0 <= k <= hi:
            raise ValueError(f"step index k={k!r} is out of range: need an integer in [0, {hi}]")
        return int(k)

    # --- read -----------------------------------------------------------------------------
    @property
    def n_steps(self) -> int:
        return len(self._steps)

    @property
    def steps(self) -> tuple[Step, ...]:
        """The steps (a tuple: add or remove steps with ``append_step``/``truncate``)."""
        return tuple(self._steps)

    def step(self, k: int) -> Step:
        return self._steps[self._check_k(k)]

    @property
    def t_stand_s(self) -> float:
        return self._t_stand_s

    @property
    def initial_feet(self) -> FootPoses:
        return self._init

    @property
    def final_xy(self) -> XY:
        return self._final_xy

    @property
    def final_yaw_rad(self) -> float:
        return self._final_yaw_rad

    def t_start_s(self, k: int) -> float:
        """Start of step k (its DSP-in) [s]."""
        return self._starts_through(self._check_k(k))[k]

    def t_ssp_start_s(self, k: int) -> float:
        return self.t_start_s(k) + self._steps[k].t_dsp_in_s

    def t_ssp_end_s(self, k: int) -> float:
        return self.t_ssp_start_s(k) + self._steps[k].t_ssp_s

    def t_end_s(self, k: int) -> float:
        """End of step k = start of step k+1 [s]."""
        return self._starts_through(self._check_k(k) + 1)[k + 1]

    @property
    def t_walk_end_s(self) -> float:
        """End of the last step [s]; the robot stands from then on."""
        return self._starts_through(self.n_steps)[-1]

    def starts_s(self, k_lo: int = 0, k_hi: int | None = None) -> tuple[float, ...]:
        """Start times [s] of steps k_lo..k_hi and the end of step k_hi, length
        k_hi - k_lo + 2; by default all steps, the last entry being the walk's end."""
        k_hi = self.n_steps - 1 if k_hi is None else self._check_k(k_hi)
        k_lo = self._check_k(k_lo, hi=k_hi)
        return tuple(self._starts_through(k_hi + 1)[k_lo : k_hi + 2])

    def locate(self, t_s: float) -> Phase:
        """The step and phase that contain time ``t_s`` [s] (intervals are half-open).

        The last phase found is kept with the times it spans (`_phase_memo`, cleared with
        the start times whenever a duration changes or steps go): the tick asks ~300 times
        per phase, and the search cost ~4 µs a tick in the 2 kHz loop."""
        memo = self._phase_memo
        if memo is not None and memo[0] <= t_s < memo[1]:
            return Phase(memo[2], memo[3], t_s - memo[4], memo[5])
        starts = self._starts_through(self.n_steps)
        if t_s < starts[0]:
            return Phase(-1, "stand", t_s, self._t_stand_s)
        k = bisect.bisect_right(starts, t_s) - 1
        if k >= self.n_steps:
            return Phase(self.n_steps, "done", t_s - starts[-1], math.inf)
        st = self._steps[k]
        t_k, t_next = starts[k], starts[k + 1]  # t_k <= t_s < t_next
        # Compare absolute times (the same sums as t_ssp_start_s/t_ssp_end_s), so a time
        # equal to a boundary reported by those methods falls in the later phase.
        t_ssp0 = t_k + st.t_dsp_in_s
        if t_s < t_ssp0:
            self._phase_memo = (t_k, min(t_ssp0, t_next), k, "dsp_in", t_k, st.t_dsp_in_s)
            return Phase(k, "dsp_in", t_s - t_k, st.t_dsp_in_s)
        t_ssp1 = t_ssp0 + st.t_ssp_s
        if t_s < t_ssp1:
            self._phase_memo = (t_ssp0, min(t_ssp1, t_next), k, "ssp", t_ssp0, st.t_ssp_s)
            return Phase(k, "ssp", t_s - t_ssp0, st.t_ssp_s)
        self._phase_memo = (t_ssp1, t_next, k, "dsp_out", t_ssp1, st.t_dsp_out_s)
        return Phase(k, "dsp_out", t_s - t_ssp1, st.t_dsp_out_s)

    def landing_xy(self, k: int) -> XY:
        """Where step k's swing foot lands = support_xy of step k+1 (or ``final_xy``) [m]."""
        k = self._check_k(k)
        return self._steps[k + 1].support_xy if k + 1 < self.n_steps else self._final_xy

    def landing_yaw_rad(self, k: int) -> float:
        k = self._check_k(k)
        return self._steps[k + 1].support_yaw_rad if k + 1 < self.n_steps else self._final_yaw_rad

    def liftoff_xy(self, k: int) -> XY:
        """Where step k's swing foot stands before it lifts off [m]."""
        return self.foot_positions_at_step_start(k).xy(self._steps[k].swing)

    def foot_positions_at_step_start(self, k: int) -> FootPoses:
        """Planned poses of both feet when step k starts; k = n_steps gives the final stance."""
        k = self._check_k(k, hi=self.n_steps)
        if k == self.n_steps:
            last = self._steps[-1]
            pose_sup = (last.support_xy, last.support_yaw_rad)
            pose_new = (self._final_xy, self._final_yaw_rad)
            sup, new = last.support, last.swing
        else:
            st = self._steps[k]
            sup, new = st.swing, st.support  # "sup": the foot that supported step k-1
            pose_new = (st.support_xy, st.support_yaw_rad)
            if k == 0:
                pose_sup = (self._init.xy(sup), self._init.yaw_rad(sup))
            else:
                prev = self._steps[k - 1]
                pose_sup = (prev.support_xy, prev.support_yaw_rad)
        poses = {sup: pose_sup, new: pose_new}
        return FootPoses(poses["L"][0], poses["R"][0], poses["L"][1], poses["R"][1])

    # --- write ----------------------------------------------------------------------------
    def set_current_ssp(self, k: int, t_ssp_s: float) -> None:
        """Set step k's SSP duration [s]; all later steps shift in time."""
        self._steps[self._check_k(k)].t_ssp_s = t_ssp_s

    def set_landing(self, k: int, xy: Any, yaw_rad: float | None = None) -> None:
        """Move the landing of step k's swing foot (= support of step k+1) to ``xy`` [m]."""
        k = self._check_k(k)
        if k + 1 < self.n_steps:
            nxt = self._steps[k + 1]
            nxt.support_xy = xy
            if yaw_rad is not None:
                nxt.support_yaw_rad = yaw_rad
        else:
            self._final_xy = check_xy("xy", xy)
            if yaw_rad is not None:
                self._final_yaw_rad = _check_finite("yaw_rad", yaw_rad)
            self.revision += 1

    def set_next_dsp(self, k: int, t_dsp_s: float) -> None:
        """Set the double support after SSP k to ``t_dsp_s`` [s], half to t_dsp_out_k and
        half to t_dsp_in_{k+1}. After the last step only t_dsp_out (= t_dsp_s / 2) exists."""
        k = self._check_k(k)
        half = check_duration("t_dsp_s", t_dsp_s) / 2.0
        self._steps[k].t_dsp_out_s = half
        if k + 1 < self.n_steps:
            self._steps[k + 1].t_dsp_in_s = half

    def append_step(
        self,
        landing_xy: Any,
        landing_yaw_rad: float,
        t_dsp_in_s: float,
        t_ssp_s: float,
        t_dsp_out_s: float,
    ) -> Step:
        """Add step n: it stands on the current final landing; its swing lands at
        ``landing_xy`` [m], which becomes the new final landing. Returns the new step."""
        landing = check_xy("landing_xy", landing_xy)
        yaw = _check_finite("landing_yaw_rad", landing_yaw_rad)
        last = self._steps[-1]
        st = Step(
            self.n_steps,
            last.swing,
            self._final_xy,
            self._final_yaw_rad,
            t_dsp_in_s,
            t_ssp_s,
            t_dsp_out_s,
        )
        self._adopt(st)  # the old end time is the new step's start: the cache stays valid
        self._final_xy, self._final_yaw_rad = landing, yaw
        return st

    def truncate(self, n_keep: int, final_xy: Any, final_yaw_rad: float) -> None:
        """Keep steps 0..n_keep-1 and let the last kept step's swing land at ``final_xy``."""
        if int(n_keep) != n_keep or not 1 <= n_keep <= self.n_steps:
            raise ValueError(
                f"n_keep={n_keep!r} is out of range: need an integer in [1, {self.n_steps}]"
            )
        n_keep = int(n_keep)
        final = check_xy("final_xy", final_xy)
        yaw = _check_finite("final_yaw_rad", final_yaw_rad)
        for st in self._steps[n_keep:]:
            object.__setattr__(st, "_owner", None)
        del self._steps[n_keep:]
        del self._starts[n_keep + 1 :]
        del self._starts_lo[n_keep + 1 :]
        self._phase_memo = None
        self._final_xy, self._final_yaw_rad = final, yaw
        self.revision += 1

    def copy(self) -> StepSchedule:
        """An independent deep copy (new Step objects)."""
        init = self._init
        return StepSchedule(
            self._t_stand_s,
            init.left_xy,
            init.right_xy,
            [dataclasses.replace(st) for st in self._steps],
            self._final_xy,
            left_yaw_rad=init.left_yaw_rad,
            right_yaw_rad=init.right_yaw_rad,
            final_yaw_rad=self._final_yaw_rad,
        )


def plan_in_place(
    n_steps: int = 14,
    t_stand_s: float = 2.0,
    t_dsp_s: float = 0.3,
    t_ssp_s: float = 0.6,
    *,
    y_init_m: float = 0.1025,
    y_first_m: float = 0.1125,
    y_step_m: float = 0.1225,
    x_m: float = 0.0,
) -> StepSchedule:
    """The paper's in-place walking protocol (Sec. VI-B; reference-implementation.md).

    Stand ``t_stand_s``, then ``n_steps`` steps of t_dsp_s/2 + t_ssp_s + t_dsp_s/2 (the first
    DSP-in and the last DSP-out are t_dsp_s/2 too). The right foot swings first (step 0 has
    left support, even steps left). Feet start at y = +-y_init_m; step 0's swing lands at
    y = -y_first_m, all later landings at +-y_step_m; x = x_m throughout, yaw 0.
    """
    if int(n_steps) != n_steps or n_steps < 1:
        raise ValueError(f"n_steps={n_steps!r} is not allowed: need an integer >= 1")
    half = check_duration("t_dsp_s", t_dsp_s) / 2.0
    check_duration("t_ssp_s", t_ssp_s)
    for name, y in (("y_init_m", y_init_m), ("y_first_m", y_first_m), ("y_step_m", y_step_m)):
        if not (math.isfinite(y) and y > 0.0):
            raise ValueError(f"{name}={y!r} is not allowed: need a finite lateral offset > 0 m")

    def landing_y(k: int) -> float:  # y where step k's swing foot lands
        sign = -1.0 if k % 2 == 0 else 1.0  # even steps: left support, right swings
        return sign * (y_first_m if k == 0 else y_step_m)

    steps = []
    for k in range(int(n_steps)):
        y = y_init_m if k == 0 else landing_y(k - 1)
        steps.append(Step(k, "L" if k % 2 == 0 else "R", (x_m, y), 0.0, half, t_ssp_s, half))
    return StepSchedule(
        t_stand_s,
        (x_m, y_init_m),
        (x_m, -y_init_m),
        steps,
        (x_m, landing_y(int(n_steps) - 1)),
    )


@dataclass(frozen=True)
class StepLimits:
    """Per-step clamps and command ranges of ``VelocityPlanner``.

    Displacements are those of the walking frame (the mid-point between the feet, heading =
    support yaw) from one support to the next, in the new heading's axes:
    ``max_dx_m`` forward/backward advance per step; ``max_dy_m`` extra lateral move on a step
    of the foot on the side of motion (the other foot's step adds none, so the feet never get
    closer than the nominal width); ``max_dyaw_rad`` heading change per step. A command within
    the ``max_*`` ranges but beyond what a step allows saturates at the step clamp; commands
    outside the ranges are refused.

    These are the ranges the CLI, the API and the UI accept, proven by ``pushlab envelope``
    (every method, the DSP scaler on and off, 60 s each; README "Walking envelope"): at the
    nominal 0.9 s step, forward 0.2 m/s (0.18 m strides: the stepping QP's ±5 cm box still
    fits inside the 0.25 m leg reach, ``WalkingConfig.max_step_x_m``), backward 0.1 m/s,
    sideways 0.06 m/s (0.11 m extra width on the outward step: wider, the outer leg nears
    full stretch and the method without stepping falls), any yaw rate up to 0.8 rad/s
    (0.3 rad a step, 0.33 rad/s). Beyond them walking falls unpushed (measured; README).
    """

    max_dx_m: float = 0.2
    max_dy_m: float = 0.11
    max_dyaw_rad: float = 0.3
    max_vx_mps: float = 0.2
    min_vx_mps: float = -0.1
    max_vy_mps: float = 0.06
    max_yaw_rate_radps: float = 0.8

    def check(self, vx_mps: float, vy_mps: float, yaw_rate_radps: float) -> None:
        """ValueError naming the first command outside its range, and the range."""
        for name, v, lo, hi in (
            ("vx_mps", vx_mps, self.min_vx_mps, self.max_vx_mps),
            ("vy_mps", vy_mps, -self.max_vy_mps, self.max_vy_mps),
            ("yaw_rate_radps", yaw_rate_radps, -self.max_yaw_rate_radps, self.max_yaw_rate_radps),
        ):
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{name}={v!r} is outside the allowed range [{lo}, {hi}]")


class VelocityPlanner:
    """Continuous walking from a velocity command, until ``stop()``.

    Each call of ``update(t_s)`` (at the pattern-generator rate) keeps at least ``n_preview``
    steps planned beyond the current one. A new landing follows the command integrated over
    one nominal step duration T = t_dsp + t_ssp: the walking frame (mid-point of the feet,
    heading = the support yaw) advances by R(yaw') (clip(vx T), dy) with yaw' = yaw +
    clip(yaw_rate T) and dy = clip(2 vy T) on steps of the foot on the side of motion (0 on the
    others), and the foot lands at the frame + R(yaw') (0, +-step_width/2). Landings are
    derived from the support they follow, so landings moved by the stepping controller carry
    forward. Zero command = walking in place at the nominal width.

    A walk's planner belongs to its ``WalkingController``: the controller calls ``update``
    (every ``mpc_every_ticks`` ticks, inside its tick) and passes ``set_command``/``stop`` on
    (``command_walk``/``stop_walking``), so the schedule has one writer at a time.

    ``set_command`` and ``stop`` take effect at the next ``update``: the current step k and
    step k+1 (its support is the current swing's landing) are kept, everything after is
    re-planned. After ``stop`` the swing foot of step k+1 lands beside its support at the
    nominal width and the schedule ends (the robot stands).
    """

    def __init__(
        self,
        left_xy: Any = (0.0, 0.1025),
        right_xy: Any = (0.0, -0.1025),
        yaw_rad: float = 0.0,
        *,
        t_stand_s: float = 2.0,
        t_dsp_s: float = 0.3,
        t_ssp_s: float = 0.6,
        step_width_m: float = 0.245,
        n_preview: int = 6,
        first_swing: Foot = "R",
        limits: StepLimits | None = None,
    ) -> None:
        if int(n_preview) != n_preview or n_preview < 1:
            raise ValueError(f"n_preview={n_preview!r} is not allowed: need an integer >= 1")
        if not (math.isfinite(step_width_m) and step_width_m > 0.0):
            raise ValueError(f"step_width_m={step_width_m!r} is not allowed: need a width > 0 m")
        if first_swing not in ("L", "R"):
            raise ValueError(f"first_swing={first_swing!r} is not allowed: need 'L' or 'R'")
        self._half_dsp_s = check_duration("t_dsp_s", t_dsp_s) / 2.0
        self._t_ssp_s = check_duration("t_ssp_s", t_ssp_s)
        self._width_m = float(step_width_m)
        self._n_preview = int(n_preview)
        self._limits = limits or StepLimits()
        self._cmd = (0.0, 0.0, 0.0)
        self._replan = False
        self._stop_requested = False
        self._stopped = False
        left, right = check_xy("left_xy", left_xy), check_xy("right_xy", right_xy)
        yaw = _check_finite("yaw_rad", yaw_rad)
        self._frame0 = ((left[0] + right[0]) / 2.0, (left[1] + right[1]) / 2.0, yaw)
        sup = other_foot(first_swing)
        h = self._half_dsp_s
        landing0 = self._landing(self._frame0, first_swing, stopping=False)
        step0 = Step(0, sup, left if sup == "L" else right, yaw, h, self._t_ssp_s, h)
        self._sched = StepSchedule(
            t_stand_s,
            left,
            right,
            [step0],
            landing0[0],
            left_yaw_rad=yaw,
            right_yaw_rad=yaw,
            final_yaw_rad=landing0[1],
        )
        self.update(-math.inf)

    @property
    def schedule(self) -> StepSchedule:
        """The live schedule (the same object on every call; edited in place)."""
        return self._sched

    @property
    def command(self) -> tuple[float, float, float]:
        """(vx [m/s], vy [m/s], yaw rate [rad/s]) in the walking frame."""
        return self._cmd

    @property
    def stopped(self) -> bool:
        """True once the stop has been planned (the schedule no longer grows)."""
        return self._stopped

    def set_command(self, vx_mps: float, vy_mps: float, yaw_rate_radps: float) -> None:
        """New velocity command in the walking frame (x forward, y left, yaw counter-clockwise).

        Refused (ValueError) outside +-limits.max_vx_mps, max_vy_mps, max_yaw_rate_radps, and
        (RuntimeError) after ``stop``.
        """
        self._limits.check(vx_mps, vy_mps, yaw_rate_radps)
        if self._stopped or self._stop_requested:
            raise RuntimeError("set_command after stop(): the planner has ended its schedule")
        self._cmd = (float(vx_mps), float(vy_mps), float(yaw_rate_radps))
        self._replan = True

    def stop(self) -> None:
        """Bring the feet together side by side and end the schedule (at the next update)."""
        self._stop_requested = True

    def update(self, t_s: float) -> StepSchedule:
        """Apply a pending command or stop and keep ``n_preview`` steps ahead of time ``t_s``."""
        sched = self._sched
        k = max(sched.locate(t_s).k, -1)
        if self._stopped:
            return sched
        if self._stop_requested or self._replan:
            n_keep = min(k + 2, sched.n_steps)  # steps k and k+1 are committed
            n_keep = max(n_keep, 1)
            last = n_keep - 1
            st = sched.step(last)
            final = self._landing(self._frame_of(last), st.swing, stopping=self._stop_requested)
            sched.truncate(n_keep, *final)
            self._replan = False
            if self._stop_requested:
                self._stopped = True
                return sched
        while sched.n_steps - 1 - k < self._n_preview:
            # The new step stands on the current final landing; plan where its swing lands.
            foot = sched.step(sched.n_steps - 1).support  # the new step's swing foot
            frame = self._frame_from_support(other_foot(foot), sched.final_xy, sched.final_yaw_rad)
            landing = self._landing(frame, foot, stopping=False)
            h = self._half_dsp_s
            sched.append_step(*landing, h, self._t_ssp_s, h)
        return sched

    # --- geometry -------------------------------------------------------------------------
    def _frame_from_support(self, foot: Foot, xy: XY, yaw: float) -> tuple[float, float, float]:
        side = 1.0 if foot == "L" else -1.0
        half = side * self._width_m / 2.0
        return (xy[0] + math.sin(yaw) * half, xy[1] - math.cos(yaw) * half, yaw)

    def _frame_of(self, k: int) -> tuple[float, float, float]:
        """Walking frame (x, y, yaw) of the stance once step k's support has landed."""
        if k == 0:  # the initial stance may be narrower than the nominal width
            return self._frame0
        st = self._sched.step(k)
        return self._frame_from_support(st.support, st.support_xy, st.support_yaw_rad)

    def _landing(
        self, frame: tuple[float, float, float], foot: Foot, *, stopping: bool
    ) -> tuple[XY, float]:
        """Landing (xy [m], yaw [rad]) of ``foot`` from the walking ``frame``."""
        cx, cy, yaw = frame
        side = 1.0 if foot == "L" else -1.0
        dx = dy = dyaw = 0.0
        if not stopping:
            lim = self._limits
            vx, vy, wz = self._cmd
            t_step_s = 2.0 * self._half_dsp_s + self._t_ssp_s
            dx = float(np.clip(vx * t_step_s, -lim.max_dx_m, lim.max_dx_m))
            if vy * side > 0.0:  # only the foot on the side of motion steps sideways
                dy = float(np.clip(2.0 * vy * t_step_s, -lim.max_dy_m, lim.max_dy_m))
            dyaw = float(np.clip(wz * t_step_s, -lim.max_dyaw_rad, lim.max_dyaw_rad))
        yaw_n = yaw + dyaw
        c, s = math.cos(yaw_n), math.sin(yaw_n)
        ox, oy = dx, dy + side * self._width_m / 2.0
        return (cx + c * ox - s * oy, cy + s * ox + c * oy), yaw_n
