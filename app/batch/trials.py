"""One trial of a batch experiment: a push on the walk, run to "survived or fell".

A trial pushes the pelvis for `duration_s` at a given moment of step 4's SSP and counts as
survived when the robot has not fallen `SURVIVE_AFTER_S` (or the trial's own window) after the
push ended. Every trial of one (controller variant, timing case) walks the same ~5.9 s before
its push, so by default it is forked from its worker's kept pre-push history
(app/batch/fork_at_push.py): the same results bit for bit as a run from t = 0, ~3x less
simulation. Forking needs a process whose other threads hold no state the child needs (a
pool worker, not e.g. a test process running a server thread), so `survives` leaves it off
unless asked.

Finished trials are kept in a `TrialCache` keyed by a hash of the trial's frozen
configuration: on disk for the sweep (a restarted sweep skips what is done), in memory for
`pushlab compare`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

from app.batch.fork_at_push import EpisodeOutput, run_forked, run_full
from app.core.episode import EpisodeConfig, run_episode
from app.core.pushes import PAPER_PUSH_DURATION_S, PushForm
from app.core.session import SessionConfig, paper_push_start_s

log = logging.getLogger(__name__)

SURVIVE_AFTER_S = 3.0


@dataclass(frozen=True, repr=False)
class PushTrial:
    """One push on the in-place walk (or, for a 'walk' base, on walking from its velocity
    command): direction θ [deg], force [N], fraction of step 4's SSP left; `form`: body,
    point and profile (the paper's pelvis push by default)."""

    base: SessionConfig
    direction_deg: float
    remaining_fraction: float
    force_n: float
    duration_s: float = PAPER_PUSH_DURATION_S
    form: PushForm = PushForm()

    def __repr__(self) -> str:
        # The sweep's cache keys are hashes of this text: the paper's push keeps the text
        # (and so the keys of every cache) it had before pushes had a form.
        text = (
            f"PushTrial(base={self.base!r}, direction_deg={self.direction_deg!r}, "
            f"remaining_fraction={self.remaining_fraction!r}, force_n={self.force_n!r}, "
            f"duration_s={self.duration_s!r}"
        )
        return text + ("" if self.form.is_paper else f", form={self.form!r}") + ")"

    def session(self) -> SessionConfig:
        start = paper_push_start_s(self.base, self.remaining_fraction)
        push = self.form.push(self.force_n, self.direction_deg, start, self.duration_s)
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


@dataclass(frozen=True)
class SweepTrial:
    """A PushTrial plus how long the robot must stay up after the push [s] to count as survived.

    The window defaults to SURVIVE_AFTER_S (the paper-protocol value); a shorter one
    gives a shorter, still real, episode (tests use it).
    """

    push: PushTrial
    survive_after_s: float = SURVIVE_AFTER_S

    def episode(self) -> EpisodeConfig:
        s = self.push.session()
        return EpisodeConfig(session=s, duration_s=s.pushes[0].end_s + self.survive_after_s)

    def key(self) -> str:
        """Stable across processes and runs: frozen dataclass reprs of plain values only."""
        return hashlib.sha256(repr(self).encode()).hexdigest()


@dataclass(frozen=True)
class TrialOutcome:
    """What the sweep keeps of a trial. state_sha256: hash of the final qpos/qvel bytes (equal
    for a forked and a full run of the same trial); forked / history_built: how it ran ("" and
    False in cache lines written before forking existed)."""

    survived: bool
    fell_at_s: float | None
    wall_s: float
    state_sha256: str = ""
    forked: bool = False
    history_built: bool = False
    # sim time [s] each limit bound from the push on (EpisodeResult.limits_bound_s; {} in
    # cache lines written before it was logged)
    limits_bound_s: dict[str, float] = dataclasses.field(default_factory=dict)
    # the same over the pushed step (EpisodeResult.limits_bound_pushed_step_s; {} in cache
    # lines written before it)
    limits_bound_pushed_step_s: dict[str, float] = dataclasses.field(default_factory=dict)


def _outcome(out: EpisodeOutput, t0: float) -> TrialOutcome:
    r = out.result
    wall = time.perf_counter() - t0
    return TrialOutcome(
        r.survived,
        r.fell_at_s,
        wall,
        out.state_sha256(),
        out.forked,
        out.history_built,
        dict(r.limits_bound_s),
        dict(r.limits_bound_pushed_step_s),
    )


def run_trial(trial: SweepTrial) -> TrialOutcome:
    """The function the engines map (module level, so workers import it by name): forked from
    this worker's kept pre-push history, which the first trial of it simulates."""
    t0 = time.perf_counter()
    return _outcome(run_forked(trial.episode()), t0)


def run_trial_full(trial: SweepTrial) -> TrialOutcome:
    """The same trial simulated from t = 0 (`--no-fork`, and the reference in tests)."""
    t0 = time.perf_counter()
    return _outcome(run_full(trial.episode()), t0)


class TrialCache:
    """Finished trials by key: append-only JSON lines at `path` (a torn last line, from a
    killed run, is skipped), or in memory only with `path=None`."""

    def __init__(self, path: Path | None) -> None:
        self.path = path
        self.known: dict[str, TrialOutcome] = {}
        if path is not None and path.exists():
            for n, line in enumerate(path.read_text().splitlines(), 1):
                try:
                    rec = json.loads(line)
                    self.known[rec["key"]] = TrialOutcome(
                        rec["survived"],
                        rec["fell_at_s"],
                        rec["wall_s"],
                        rec.get("state_sha256", ""),
                        rec.get("forked", False),
                        rec.get("history_built", False),
                        dict(rec.get("limits_bound_s") or {}),
                        dict(rec.get("limits_bound_pushed_step_s") or {}),
                    )
                except (json.JSONDecodeError, KeyError, TypeError):
                    log.warning("%s:%d: unreadable cache line skipped", path, n)

    def add(self, trial: SweepTrial, outcome: TrialOutcome) -> None:
        key = trial.key()
        self.known[key] = outcome
        if self.path is None:
            return
        rec = {"key": key, **dataclasses.asdict(outcome), "trial": repr(trial)}
        with self.path.open("a") as f:
            f.write(json.dumps(rec) + "\n")
