"""Largest endurable push by bisection: the measure behind the paper's disturbance polygons.

A trial pushes the pelvis for `duration_s` at a given moment of step 4's SSP and counts as
survived when the robot has not fallen `SURVIVE_AFTER_S` after the push ended. Bisection on
the force assumes every weaker push is survived too; callers that care (the sweep) re-check a
few forces below the answer.

All trials of one bisection share the walk up to the push: with `fork=True` it is simulated
once per process and every trial forked from it (app/batch/fork_at_push.py; same results, ~3x less
simulation). Forking is opt-in here because it needs a process whose other threads hold no
state the child needs (a pool worker, not e.g. a test process running a server thread).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from app.batch.fork_at_push import run_forked
from app.core.episode import EpisodeConfig, run_episode
from app.core.pushes import Push
from app.core.session import SessionConfig, paper_push_start_s

SURVIVE_AFTER_S = 3.0


@dataclass(frozen=True)
class PushTrial:
    """One push on the in-place walk (or, for a 'walk' base, on walking from its velocity
    command): direction θ [deg], force [N], fraction of step 4's SSP left."""

    base: SessionConfig
    direction_deg: float
    remaining_fraction: float
    force_n: float
    duration_s: float = 0.2

    def session(self) -> SessionConfig:
        start = paper_push_start_s(self.base, self.remaining_fraction)
        push = Push(self.force_n, self.direction_deg, start, self.duration_s)
        # Step 4's planned timing is the same walking in place and from a velocity command.
        scenario = "walk" if self.base.scenario == "walk" else "walk-in-place"
        return dataclasses.replace(self.base, scenario=scenario, pushes=(push,))

    def episode(self) -> EpisodeConfig:
        s = self.session()
        return EpisodeConfig(session=s, duration_s=s.pushes[0].end_s + SURVIVE_AFTER_S)


def survives(trial: PushTrial, *, fork: bool = False) -> bool:
    if fork:
        return run_forked(trial.episode()).result.survived
    return run_episode(trial.episode()).survived


@dataclass
class Bisection:
    """Result of a bisection: the largest survived and smallest failed force [N]."""

    survived_n: float
    failed_n: float | None
    trials: list[tuple[float, bool]] = field(default_factory=list)

    @property
    def impulse_ns(self) -> float:
        return self.survived_n * 0.2


def max_endurable_force(
    base: SessionConfig,
    direction_deg: float,
    remaining_fraction: float,
    *,
    lo_n: float = 0.0,
    hi_n: float = 800.0,
    resolution_n: float = 5.0,
    duration_s: float = 0.2,
    fork: bool = False,
) -> Bisection:
    """Bisect the force in [lo_n, hi_n] to `resolution_n` (lo is assumed survived).

    fork: fork every trial from one simulated pre-push history (see the module docstring).
    """
    trials: list[tuple[float, bool]] = []

    def ok(force: float) -> bool:
        trial = PushTrial(base, direction_deg, remaining_fraction, force, duration_s)
        result = survives(trial, fork=fork)
        trials.append((force, result))
        return result

    if ok(hi_n):
        return Bisection(hi_n, None, trials)
    lo, hi = lo_n, hi_n
    while hi - lo > resolution_n:
        mid = 0.5 * (lo + hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return Bisection(lo, hi, trials)
