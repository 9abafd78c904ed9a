"""A live episode's inputs, tick-stamped, and their replay: what makes a what-if reproducible.

A live lab episode is a pure function of its start (a push-free `SessionConfig`) and of what
came in while it ran: walking commands and pushes, each applied between two ticks. The loop
(app/lab/loop.py) logs them as `WalkInput`/`PushInput` with `tick` = the number of ticks run
when it applied them. Replaying the same inputs at the same ticks on the same config gives
the live run bit for bit; on another config (another method, the DSP scaler flipped, a
`--set` override) it gives *this episode had it been run by that controller* — the ghost of
a what-if (app/lab/whatif.py). Everything else a user does (speed, pause, single steps, the
camera) never reaches the simulation, so it is not an input.

`History` is one such replay, advanced in pieces (the what-if worker keeps it level with the
live loop); it is an `EpisodeRun`, so its report is the one a headless run of the same
config and pushes gives (tests/test_whatif.py checks that against `pushlab run`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from app.core.episode import EpisodeConfig, EpisodeRun
from app.core.pushes import Push
from app.core.session import ScenarioError, Session, SessionConfig

# A history follows a live episode for as long as it lasts: the longest EpisodeConfig allows.
HISTORY_DURATION_S = 3600.0
TIMING_KEEP = 20_000  # per-tick timing samples a history keeps (10 s at 2 kHz)


@dataclass(frozen=True)
class WalkInput:
    """A walking command applied live (not one that restarted the episode)."""

    tick: int
    mode: Literal["in_place", "velocity", "stop"]
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)  # vx [m/s], vy [m/s], yaw [rad/s]


@dataclass(frozen=True)
class PushInput:
    tick: int
    push: Push
    push_id: int  # the lab's push id (app/lab/push_log.py)


Input = WalkInput | PushInput


def apply_input(run: EpisodeRun, inp: Input) -> None:
    """Apply one input to `run`, as the live loop did (app/lab/loop.py `_apply_push`,
    `_apply_walk` without its restarts, which begin a new episode and are never logged)."""
    if isinstance(inp, PushInput):
        run.add_push(inp.push)
        return
    # The controller is the schedule's one writer: walking commands go through it.
    walker = run.session.walker
    if walker is None or walker.planner is None:
        if inp.mode == "stop":  # without a planner (a paper episode) the live lab ignores it
            return
        raise ScenarioError(f"walking input {inp!r} needs a 'walk' episode (velocity planner)")
    if inp.mode == "stop":
        walker.stop_walking()
        return
    walker.command_walk(*(inp.velocity if inp.mode == "velocity" else (0.0, 0.0, 0.0)))


class History:
    """`config` replayed with `inputs` (tick-ordered), advanced on demand.

    `inputs` may grow while the history runs (the live episode goes on); `advance_to(tick)`
    never passes an input it has not seen, because the caller only asks for ticks the live
    loop has reached, and the loop logs every input before it ticks on."""

    def __init__(self, config: SessionConfig, inputs: Sequence[Input] = ()) -> None:
        self.config = config
        self.inputs: list[Input] = list(inputs)
        episode = EpisodeConfig(session=config, duration_s=HISTORY_DURATION_S)
        self.run = EpisodeRun(episode, Session(config))
        self._next = 0  # index of the first input not applied yet

    @property
    def ticks(self) -> int:
        return self.run.ticks_run

    @property
    def fallen(self) -> bool:
        return self.run.session.sim.fallen

    def extend(self, inputs: Sequence[Input]) -> None:
        """More inputs of the live episode, in tick order, none before the history's tick."""
        for inp in inputs:
            if (self.inputs and inp.tick < self.inputs[-1].tick) or inp.tick < self.ticks:
                raise ScenarioError(
                    f"input {inp!r} is out of order: the history is at tick {self.ticks}"
                )
            self.inputs.append(inp)

    def apply_due(self, skip_push_id: int | None = None) -> None:
        """Apply every input stamped with the tick the history stands at (but the push
        `skip_push_id`: a replay puts a push of its own in its place)."""
        while self._next < len(self.inputs) and self.inputs[self._next].tick <= self.ticks:
            inp = self.inputs[self._next]
            if inp.tick < self.ticks:
                raise ScenarioError(
                    f"input {inp!r} was missed: the history is already at tick {self.ticks}"
                )
            if not (isinstance(inp, PushInput) and inp.push_id == skip_push_id):
                apply_input(self.run, inp)
            self._next += 1

    def advance_to(self, tick: int, max_ticks: int | None = None) -> None:
        """Run up to `tick` ticks in all (at most `max_ticks` now), applying the inputs on
        their ticks; the inputs stamped `tick` itself are left for the next call (or
        `apply_due`). Stops early on a fall."""
        budget_end = tick if max_ticks is None else min(tick, self.ticks + max_ticks)
        while self.ticks < budget_end and not self.run.finished:
            self.apply_due()
            nxt = self.inputs[self._next].tick if self._next < len(self.inputs) else budget_end
            self.run.advance(until_tick=min(budget_end, max(nxt, self.ticks + 1)))
        self._trim_timing()

    def _trim_timing(self) -> None:
        """Keep the last TIMING_KEEP entries of the run's per-tick timing lists: a history
        follows a live episode that may last hours (2 kHz: 7.2 million ticks an hour, ~0.2
        GB as Python floats), and they only feed the report's `timing` (wall-clock) fields."""
        run = self.run
        for name in ("tick_s", "mpc_times_s", "step_times_s"):
            values = getattr(run, name)
            if len(values) > 2 * TIMING_KEEP:
                del values[:-TIMING_KEEP]
