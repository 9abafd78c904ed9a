"""The largest endurable push, by bisection on the force: the search behind the paper's
disturbance polygons (`pushlab sweep`) and its single-point comparison (`pushlab compare`).

One `Search` per point (controller variant, timing case, direction) is a small state machine:
probe the cap (survived: the answer is the cap); else bisect [0, cap] (0 N assumed survived)
until the bracket is at most `resolution_n` wide, the answer its survived end; then re-run a
few weaker pushes (`check_fractions` of the answer): survival is not always monotonic in the
force, and a fall below the answer flags the point instead of hiding it.

`search_in_lockstep` advances every search together: each round gathers the one next trial
of every unfinished search into a single batch for the engine, so the pool stays busy instead
of idling on one point's serial chain. Trials the cache already knows are not run again.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass, field
from typing import Generic, TypeVar

from app.batch.engines import Engine
from app.batch.trials import SweepTrial, TrialCache, TrialOutcome
from app.core.pushes import PAPER_PUSH_DURATION_S

# The default upper end of every search [N]: 160 N s over the paper's 0.2 s, above every
# threshold measured (the largest, ~100 N s); a search that survives it reports "at cap".
CAP_N = 800.0
K = TypeVar("K", bound=Hashable)  # what names one search point


@dataclass
class Bisection:
    """Result of a bisection: the largest survived and smallest failed force [N] (None: the
    cap was survived), the trials (force, survived) in the order run, the push duration [s]."""

    survived_n: float
    failed_n: float | None
    trials: list[tuple[float, bool]] = field(default_factory=list)
    duration_s: float = PAPER_PUSH_DURATION_S

    @property
    def impulse_ns(self) -> float:
        return self.survived_n * self.duration_s


@dataclass
class Search:
    """Bisection of one point, as a state machine the round loop drives.

    probe: try the cap `max_force_n` (survived → answer at the cap); bisect: lo survived (0 N
    assumed), hi fell; check: re-run weaker pushes below the answer; done.
    """

    max_force_n: float
    resolution_n: float
    check_fractions: tuple[float, ...] = ()
    lo_n: float = 0.0
    hi_n: float = 0.0
    phase: str = "probe"
    answer_n: float = 0.0
    # (force, survived) of the probe and the bisection, in order (not the checks)
    trials: list[tuple[float, bool]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.hi_n = self.max_force_n

    def wanted_n(self) -> list[float]:
        if self.phase == "probe":
            return [self.hi_n]
        if self.phase == "bisect":
            return [0.5 * (self.lo_n + self.hi_n)]
        if self.phase == "check":
            return sorted({c * self.answer_n for c in self.check_fractions if self.answer_n > 0})
        return []

    def feed(self, survived: dict[float, bool]) -> None:
        if self.phase == "probe":
            self.trials.append((self.hi_n, survived[self.hi_n]))
            if survived[self.hi_n]:
                self._converge(self.hi_n)
            else:
                self.phase = "bisect"
                self._maybe_converge()
        elif self.phase == "bisect":
            mid = 0.5 * (self.lo_n + self.hi_n)
            self.trials.append((mid, survived[mid]))
            if survived[mid]:
                self.lo_n = mid
            else:
                self.hi_n = mid
            self._maybe_converge()
        elif self.phase == "check":
            self.phase = "done"

    def _maybe_converge(self) -> None:
        if (self.hi_n - self.lo_n) <= self.resolution_n:
            self._converge(self.lo_n)

    def _converge(self, answer_n: float) -> None:
        self.answer_n = answer_n
        self.phase = "check"

    def remaining_upper_bound(self) -> int:
        """Trials this search may still need (for the progress bar's ETA)."""
        checks = len(self.check_fractions)
        if self.phase == "done":
            return 0
        if self.phase == "check":
            return checks
        width, n = self.hi_n - self.lo_n, 0
        while width > self.resolution_n:
            width, n = 0.5 * width, n + 1
        return n + checks + (self.phase == "probe")

    def bisection(self, duration_s: float = PAPER_PUSH_DURATION_S) -> Bisection:
        """The bracket found (once past the bisection): survived answer, failed end."""
        failed = None if self.answer_n >= self.max_force_n else self.hi_n
        return Bisection(self.answer_n, failed, list(self.trials), duration_s)


@dataclass(frozen=True)
class RoundInfo:
    round_index: int
    new_trials: int
    remaining_upper_bound: int


@dataclass
class Lockstep(Generic[K]):
    """What `search_in_lockstep` did: every (point, force) it used with its trial's key (run
    or cached), the rounds and the trials run."""

    used: dict[tuple[K, float], str]
    rounds: int
    trials_run: int


def search_in_lockstep(
    searches: Mapping[K, Search],
    trial_for: Callable[[K, float], SweepTrial],
    engine: Engine,
    cache: TrialCache,
    run: Callable[[SweepTrial], TrialOutcome],
    *,
    on_round: Callable[[RoundInfo], None] | None = None,
    on_trial: Callable[[TrialOutcome], None] | None = None,
) -> Lockstep[K]:
    """Drive every search to its end: `trial_for(point, force)` makes a point's trial, `run`
    is what the engine maps over them (module level, so workers import it by name); each
    finished trial goes into `cache` before `on_trial` hears of it."""
    used: dict[tuple[K, float], str] = {}
    known = cache.known
    n_run, rounds = 0, 0
    while True:
        batch: dict[str, SweepTrial] = {}
        for point, search in searches.items():
            # Advance through anything the cache already answers, up to the first unknown trial.
            while forces := search.wanted_n():
                keys = {f: trial_for(point, f).key() for f in forces}
                used.update({(point, f): k for f, k in keys.items()})
                missing = [f for f, k in keys.items() if k not in known]
                if missing:
                    for f in missing:
                        batch.setdefault(keys[f], trial_for(point, f))
                    break
                search.feed({f: known[k].survived for f, k in keys.items()})
        if not batch:
            break
        rounds += 1
        items = list(batch.values())
        if on_round is not None:
            rest = sum(s.remaining_upper_bound() for s in searches.values()) - len(items)
            on_round(RoundInfo(rounds, len(items), len(items) + max(rest, 0)))

        def done(i: int, outcome: TrialOutcome, items: list[SweepTrial] = items) -> None:
            cache.add(items[i], outcome)
            if on_trial is not None:
                on_trial(outcome)

        engine.map(run, items, done)
        n_run += len(items)
    return Lockstep(used, rounds, n_run)
