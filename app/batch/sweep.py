"""`pushlab sweep`: disturbance polygons by bisection, every search in lockstep over an engine.

Per (controller variant, timing case, direction) the largest endurable impulse is bisected on
the force (impulse = F x push duration). All searches advance together: each round gathers the
one next trial of every unfinished search into a single batch for the engine, so the pool stays
busy instead of idling on one direction's serial chain. When a search converges, a few weaker
pushes (25/50/75 % of the answer by default) are re-run: survival is not always monotonic in
the force, and a fall below the answer flags the direction instead of hiding it.

Every finished trial is appended to `DIR/cache.jsonl`, keyed by a hash of the trial's full
frozen configuration, so a restarted sweep skips what is done. The key covers configuration,
not code: delete the cache after changing the controller. It does not cover how the trial ran:

Every trial of one (variant, case) walks the same ~5.9 s up to its push, so by default each
worker simulates that history once and forks every trial from it (app/batch/fork_at_push.py): ~3.2 s
of simulation per trial instead of ~9 s, with results bit-identical to a full run (tested), so
forked and full trials share one cache. `--no-fork` runs every trial from scratch.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from app.batch.bisection import CAP_N, RoundInfo, Search, search_in_lockstep
from app.batch.engines import Engine
from app.batch.polygons import PolygonError, dp_area_ns2, percent_larger
from app.batch.trials import (
    SURVIVE_AFTER_S,
    PushTrial,
    SweepTrial,
    TrialCache,
    TrialOutcome,
    run_trial,
    run_trial_full,
)
from app.core.pushes import MAX_FORCE_N, PAPER_PUSH_DURATION_S, PushForm
from app.core.robot_bodies import robot_mass_kg
from app.core.session import T_DSP_RANGE_S, SessionConfig
from controller.methods import method_names

log = logging.getLogger(__name__)

DEFAULT_METHODS = ("proposed", "krause", "instant-cp", "zmp-mpc")


class SweepError(ValueError):
    """A sweep setting outside its range; the message names the value and the range."""


# --- configuration ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Variant:
    """One controller setting whose DP is measured: method, DSP scaler, nominal DSP time."""

    method: str
    dsp_scaler: bool
    t_dsp_s: float
    overrides: tuple[tuple[str, Any], ...] = ()
    wholebody_hz: float = SessionConfig.wholebody_hz

    def label(self, config: SweepConfig) -> str:
        out = self.method
        if len(config.dsp_scalers) > 1 or self.dsp_scaler:
            out += " +DSP" if self.dsp_scaler else " -DSP"
        if len(config.t_dsp_s) > 1:
            out += f" Tdsp={self.t_dsp_s:g}s"
        return out

    def base(self) -> SessionConfig:
        return SessionConfig(
            method=self.method,
            dsp_scaler=self.dsp_scaler,
            t_dsp_s=self.t_dsp_s,
            overrides=self.overrides,
            wholebody_hz=self.wholebody_hz,
        )


def case_label(remaining_fraction: float) -> str:
    return f"{100.0 * remaining_fraction:g}% left"


def _in_range(name: str, value: float, lo: float, hi: float) -> None:
    if not (lo <= value <= hi):
        raise SweepError(f"{name}={value} is outside the allowed range [{lo:g}, {hi:g}]")


@dataclass(frozen=True)
class SweepConfig:
    """What to sweep. Defaults are the paper's Fig. 3(b) protocol (directions every 30°)."""

    methods: tuple[str, ...] = DEFAULT_METHODS
    remaining_fractions: tuple[float, ...] = (0.7, 0.5, 0.3)
    n_directions: int = 12
    resolution_ns: float = 1.0
    dsp_scalers: tuple[bool, ...] = (False,)
    t_dsp_s: tuple[float, ...] = (SessionConfig.t_dsp_s,)
    max_force_n: float = CAP_N
    push_duration_s: float = PAPER_PUSH_DURATION_S
    check_fractions: tuple[float, ...] = (0.25, 0.5, 0.75)
    survive_after_s: float = SURVIVE_AFTER_S
    # controller settings changed for every trial (`--set`, app/core/overrides.py)
    overrides: tuple[tuple[str, Any], ...] = ()
    wholebody_hz: float = SessionConfig.wholebody_hz  # the whole-body layer's rate (README)
    # where the pushes land and their profile (--push-body/--push-point/--push-profile)
    push_form: PushForm = PushForm()

    def __post_init__(self) -> None:
        if self.push_form.duration_s(self.push_duration_s) != self.push_duration_s:
            raise SweepError(
                f"push_duration_s={self.push_duration_s} with an impulse profile; allowed: "
                f"{self.push_form.duration_s(self.push_duration_s):g} s"
            )
        valid = method_names()
        for m in self.methods:
            if m not in valid:
                raise SweepError(f"method={m!r} is unknown; valid methods: {', '.join(valid)}")
        lists = {
            "methods": self.methods,
            "remaining_fractions": self.remaining_fractions,
            "dsp_scalers": self.dsp_scalers,
            "t_dsp_s": self.t_dsp_s,
        }
        for name, seq in lists.items():
            if not seq or len(set(seq)) != len(seq):
                raise SweepError(f"{name}={seq!r} must be non-empty without repeats")
        for r in self.remaining_fractions:
            if not (0.0 < r <= 1.0):
                raise SweepError(f"remaining fraction {r} is outside the allowed range (0, 1]")
        for t in self.t_dsp_s:
            _in_range("t_dsp_s", t, *T_DSP_RANGE_S)
        _in_range("n_directions", self.n_directions, 3, 360)
        _in_range("max_force_n", self.max_force_n, 1.0, MAX_FORCE_N)
        _in_range("push_duration_s", self.push_duration_s, 0.01, 2.0)
        _in_range("resolution_ns", self.resolution_ns, 1e-3, self.max_impulse_ns)
        _in_range("survive_after_s", self.survive_after_s, 0.1, 60.0)
        for c in self.check_fractions:
            if not (0.0 < c < 1.0):
                raise SweepError(f"check fraction {c} is outside the allowed range (0, 1)")
        for variant in self.variants():
            variant.base()  # a bad override is refused before any trial runs

    @property
    def ns_per_n(self) -> float:
        """Impulse [N s] of a push per N of its force (its duration; 2/π of it, half-sine)."""
        return self.push_duration_s * self.push_form.impulse_per_ns

    @property
    def max_impulse_ns(self) -> float:
        return self.max_force_n * self.ns_per_n

    @property
    def resolution_n(self) -> float:
        return self.resolution_ns / self.ns_per_n

    def directions_deg(self) -> tuple[float, ...]:
        return tuple(360.0 * k / self.n_directions for k in range(self.n_directions))

    def variants(self) -> tuple[Variant, ...]:
        return tuple(
            Variant(m, s, t, self.overrides, self.wholebody_hz)
            for m, s, t in itertools.product(self.methods, self.dsp_scalers, self.t_dsp_s)
        )


# --- the lockstep search ---------------------------------------------------------------------


@dataclass(frozen=True)
class Cell:
    variant: Variant
    remaining_fraction: float
    direction_deg: float


@dataclass
class SweepResult:
    config: SweepConfig
    episodes: list[dict[str, Any]]
    directions: list[dict[str, Any]]
    areas: list[dict[str, Any]]
    comparisons: list[dict[str, Any]]
    run: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Everything but `run` depends only on the configuration (engine-independent)."""
        return {
            "config": dataclasses.asdict(self.config),
            "areas": self.areas,
            "comparisons": self.comparisons,
            "directions": self.directions,
            "episodes": self.episodes,
            "run": self.run,
        }


def max_trials(cfg: SweepConfig) -> int:
    """Upper bound on the episodes a fresh sweep runs (probe + bisection + re-checks per cell)."""
    cells = len(cfg.variants()) * len(cfg.remaining_fractions) * cfg.n_directions
    return cells * _search(cfg).remaining_upper_bound()


def _search(cfg: SweepConfig) -> Search:
    return Search(cfg.max_force_n, cfg.resolution_n, cfg.check_fractions)


def _trial(cfg: SweepConfig, cell: Cell, force_n: float) -> SweepTrial:
    push = PushTrial(
        cell.variant.base(),
        cell.direction_deg,
        cell.remaining_fraction,
        force_n,
        cfg.push_duration_s,
        cfg.push_form,
    )
    return SweepTrial(push, cfg.survive_after_s)


def run_sweep(
    cfg: SweepConfig,
    engine: Engine,
    cache: TrialCache,
    *,
    on_round: Callable[[RoundInfo], None] | None = None,
    on_trial: Callable[[TrialOutcome], None] | None = None,
    fork: bool = True,
) -> SweepResult:
    """Bisect every cell in lockstep; return episodes, per-direction answers, areas, comparisons.

    fork: run each trial forked from its worker's kept pre-push history (same results, ~3x
    fewer simulated seconds) instead of from scratch.
    """
    cells = [
        Cell(v, r, d)
        for v in cfg.variants()
        for r in cfg.remaining_fractions
        for d in cfg.directions_deg()
    ]
    searches = {c: _search(cfg) for c in cells}
    t0 = time.perf_counter()
    cached_at_start = len(cache.known)
    busy_s, histories_built = 0.0, 0

    def done(outcome: TrialOutcome) -> None:
        nonlocal busy_s, histories_built
        busy_s += outcome.wall_s
        histories_built += outcome.history_built
        if on_trial is not None:
            on_trial(outcome)

    lockstep = search_in_lockstep(
        searches,
        lambda cell, force: _trial(cfg, cell, force),
        engine,
        cache,
        run_trial if fork else run_trial_full,
        on_round=on_round,
        on_trial=done,
    )
    used, n_run, rounds = lockstep.used, lockstep.trials_run, lockstep.rounds
    wall = time.perf_counter() - t0
    result = _assemble(cfg, cells, searches, used, cache.known)
    result.run = {
        "engine": engine.name,
        "workers": engine.workers,
        "rounds": rounds,
        "trials_run": n_run,
        "trials_cached": len(used) - n_run,
        "cache_entries_at_start": cached_at_start,
        "wall_s": wall,
        "trials_per_s": n_run / wall if wall > 0 else 0.0,
        "forked": fork,
        # Each worker simulates every history it forks from once: up to workers x (variants x
        # cases) of these, their cost is inside the trials' wall times.
        "histories_simulated": histories_built,
        "trial_wall_s_total": busy_s,
        # Share of the workers' time spent in trials: round tails and scheduling idle the rest.
        "worker_utilization": busy_s / (engine.workers * wall) if wall > 0 else 0.0,
        # The machine may be shared: the load says how much of it the sweep really had.
        "load_avg_1min_at_end": os.getloadavg()[0],
    }
    return result


def _assemble(
    cfg: SweepConfig,
    cells: list[Cell],
    searches: dict[Cell, Search],
    used: dict[tuple[Cell, float], str],
    known: dict[str, TrialOutcome],
) -> SweepResult:
    labels = {v: v.label(cfg) for v in cfg.variants()}
    mass_kg = robot_mass_kg()
    episodes: list[dict[str, Any]] = []
    by_cell: dict[Cell, list[tuple[float, bool]]] = {c: [] for c in cells}
    order = {c: i for i, c in enumerate(cells)}
    for (cell, force), key in sorted(used.items(), key=lambda kv: (order[kv[0][0]], kv[0][1])):
        out = known[key]
        by_cell[cell].append((force, out.survived))
        episodes.append(
            {
                "method": cell.variant.method,
                "dsp_scaler": cell.variant.dsp_scaler,
                "t_dsp_s": cell.variant.t_dsp_s,
                "variant": labels[cell.variant],
                "case": case_label(cell.remaining_fraction),
                "remaining_fraction": cell.remaining_fraction,
                "direction_deg": cell.direction_deg,
                "force_n": force,
                "impulse_ns": force * cfg.ns_per_n,
                "delta_v_mps": force * cfg.ns_per_n / mass_kg,
                "survived": out.survived,
                "fell_at_s": out.fell_at_s,
                # which bounds the solutions sat on after the push, for how long [s]
                "limits_bound_s": out.limits_bound_s,
                # the same over the pushed step: from the push to its first landing
                "limits_bound_pushed_step_s": out.limits_bound_pushed_step_s,
            }
        )
    directions = []
    for cell in cells:
        answer = searches[cell].answer_n
        tried = by_cell[cell]
        fell_below = sorted(f for f, ok in tried if not ok and f < answer)
        first_fall = min((f for f, ok in tried if not ok), default=math.inf)
        safe = max((f for f, ok in tried if ok and f < first_fall), default=0.0)
        # The two trials that bracket the answer: what bound in the strongest push endured
        # and in the weakest one that felled the robot (docs/fidelity.md reads these).
        fall_above = min((f for f, ok in tried if not ok and f > answer), default=None)
        limits_at = {f: known[used[(cell, f)]].limits_bound_s for f, _ in tried}
        step_limits_at = {f: known[used[(cell, f)]].limits_bound_pushed_step_s for f, _ in tried}
        directions.append(
            {
                "variant": labels[cell.variant],
                "case": case_label(cell.remaining_fraction),
                "direction_deg": cell.direction_deg,
                "force_n": answer,
                "impulse_ns": answer * cfg.ns_per_n,
                # Δv = impulse / the robot's mass: the field's unit (IHMC's tests)
                "delta_v_mps": answer * cfg.ns_per_n / mass_kg,
                "push_body": cfg.push_form.body,
                "push_profile": cfg.push_form.profile,
                "at_cap": answer >= cfg.max_force_n,
                "non_monotonic": bool(fell_below),
                "fell_below_answer_n": fell_below,
                # Largest survived push weaker than every fall seen: the cautious reading.
                "monotone_impulse_ns": safe * cfg.ns_per_n,
                "limits_bound_s_at_answer": limits_at.get(answer, {}),
                "limits_bound_s_first_fall_above": (
                    None if fall_above is None else limits_at[fall_above]
                ),
                "limits_bound_pushed_step_s_at_answer": step_limits_at.get(answer, {}),
                "limits_bound_pushed_step_s_first_fall_above": (
                    None if fall_above is None else step_limits_at[fall_above]
                ),
            }
        )
    areas, comparisons = _areas(cfg, labels, directions)
    return SweepResult(cfg, episodes, directions, areas, comparisons)


def _areas(
    cfg: SweepConfig, labels: dict[Variant, str], directions: list[dict[str, Any]]
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    areas, comparisons = [], []
    for r in cfg.remaining_fractions:
        case = case_label(r)
        per: dict[str, float] = {}
        for v in cfg.variants():
            rows = [d for d in directions if d["variant"] == labels[v] and d["case"] == case]
            area = dp_area_ns2([d["direction_deg"] for d in rows], [d["impulse_ns"] for d in rows])
            per[labels[v]] = area
            areas.append(
                {
                    "variant": labels[v],
                    "case": case,
                    "area_ns2": area,
                    "non_monotonic_directions": [
                        d["direction_deg"] for d in rows if d["non_monotonic"]
                    ],
                    "at_cap_directions": [d["direction_deg"] for d in rows if d["at_cap"]],
                }
            )
        ref, *others = per
        for other in others:
            try:
                pct: float | None = percent_larger(per[ref], per[other])
            except PolygonError:
                pct = None
            comparisons.append({"case": case, "a": ref, "b": other, "percent_larger": pct})
    return areas, comparisons
