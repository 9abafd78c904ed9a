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

import argparse
import csv
import dataclasses
import hashlib
import itertools
import json
import logging
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.batch.engines import ENGINES, Engine, EngineError, make_engine
from app.batch.fork_at_push import EpisodeOutput, run_forked, run_full
from app.batch.polygons import PolygonError, dp_area_ns2, percent_larger, plot_polygons
from app.batch.thresholds import SURVIVE_AFTER_S, PushTrial
from app.core.episode import EpisodeConfig
from app.core.overrides import OverrideError, add_set_argument, parse_overrides
from app.core.pushes import MAX_FORCE_N, PushError
from app.core.session import ScenarioError, SessionConfig
from controller.methods import method_names

log = logging.getLogger(__name__)

DEFAULT_METHODS = ("proposed", "krause", "instant-cp", "zmp-mpc")


class SweepError(ValueError):
    """A sweep setting outside its range; the message names the value and the range."""


# --- one trial -------------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepTrial:
    """A PushTrial plus how long the robot must stay up after the push [s] to count as survived.

    The window defaults to thresholds.SURVIVE_AFTER_S (the paper-protocol value); a shorter one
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


def _outcome(out: EpisodeOutput, t0: float) -> TrialOutcome:
    r = out.result
    wall = time.perf_counter() - t0
    return TrialOutcome(
        r.survived, r.fell_at_s, wall, out.state_sha256(), out.forked, out.history_built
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
    """Append-only JSON lines of finished trials; a torn last line (killed run) is skipped."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.known: dict[str, TrialOutcome] = {}
        if path.exists():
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
                    )
                except (json.JSONDecodeError, KeyError, TypeError):
                    log.warning("%s:%d: unreadable cache line skipped", path, n)

    def add(self, trial: SweepTrial, outcome: TrialOutcome) -> None:
        key = trial.key()
        self.known[key] = outcome
        rec = {"key": key, **dataclasses.asdict(outcome), "trial": repr(trial)}
        with self.path.open("a") as f:
            f.write(json.dumps(rec) + "\n")


# --- configuration ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Variant:
    """One controller setting whose DP is measured: method, DSP scaler, nominal DSP time."""

    method: str
    dsp_scaler: bool
    t_dsp_s: float
    overrides: tuple[tuple[str, Any], ...] = ()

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
    t_dsp_s: tuple[float, ...] = (0.3,)
    max_force_n: float = 800.0
    push_duration_s: float = 0.2
    check_fractions: tuple[float, ...] = (0.25, 0.5, 0.75)
    survive_after_s: float = SURVIVE_AFTER_S
    # controller settings changed for every trial (`--set`, app/core/overrides.py)
    overrides: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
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
            _in_range("t_dsp_s", t, 0.05, 0.6)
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
    def max_impulse_ns(self) -> float:
        return self.max_force_n * self.push_duration_s

    @property
    def resolution_n(self) -> float:
        return self.resolution_ns / self.push_duration_s

    def directions_deg(self) -> tuple[float, ...]:
        return tuple(360.0 * k / self.n_directions for k in range(self.n_directions))

    def variants(self) -> tuple[Variant, ...]:
        return tuple(
            Variant(m, s, t, self.overrides)
            for m, s, t in itertools.product(self.methods, self.dsp_scalers, self.t_dsp_s)
        )


# --- the lockstep search ---------------------------------------------------------------------


@dataclass(frozen=True)
class Cell:
    variant: Variant
    remaining_fraction: float
    direction_deg: float


@dataclass
class _Search:
    """Bisection of one cell, as a state machine the round loop drives.

    probe: try max force (survived → answer at the cap); bisect: lo survived (0 N assumed),
    hi fell; check: re-run weaker pushes below the answer; done.
    """

    cfg: SweepConfig
    lo_n: float = 0.0
    hi_n: float = 0.0
    phase: str = "probe"
    answer_n: float = 0.0

    def __post_init__(self) -> None:
        self.hi_n = self.cfg.max_force_n

    def wanted_n(self) -> list[float]:
        if self.phase == "probe":
            return [self.hi_n]
        if self.phase == "bisect":
            return [0.5 * (self.lo_n + self.hi_n)]
        if self.phase == "check":
            return sorted(
                {c * self.answer_n for c in self.cfg.check_fractions if self.answer_n > 0}
            )
        return []

    def feed(self, survived: dict[float, bool]) -> None:
        if self.phase == "probe":
            if survived[self.hi_n]:
                self._converge(self.hi_n)
            else:
                self.phase = "bisect"
                self._maybe_converge()
        elif self.phase == "bisect":
            mid = 0.5 * (self.lo_n + self.hi_n)
            if survived[mid]:
                self.lo_n = mid
            else:
                self.hi_n = mid
            self._maybe_converge()
        elif self.phase == "check":
            self.phase = "done"

    def _maybe_converge(self) -> None:
        if (self.hi_n - self.lo_n) <= self.cfg.resolution_n:
            self._converge(self.lo_n)

    def _converge(self, answer_n: float) -> None:
        self.answer_n = answer_n
        self.phase = "check"

    def remaining_upper_bound(self) -> int:
        """Trials this search may still need (for the progress bar's ETA)."""
        checks = len(self.cfg.check_fractions)
        if self.phase == "done":
            return 0
        if self.phase == "check":
            return checks
        width, n = self.hi_n - self.lo_n, 0
        while width > self.cfg.resolution_n:
            width, n = 0.5 * width, n + 1
        return n + checks + (self.phase == "probe")


@dataclass(frozen=True)
class RoundInfo:
    round_index: int
    new_trials: int
    remaining_upper_bound: int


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
    return cells * _Search(cfg).remaining_upper_bound()


def _trial(cfg: SweepConfig, cell: Cell, force_n: float) -> SweepTrial:
    push = PushTrial(
        cell.variant.base(),
        cell.direction_deg,
        cell.remaining_fraction,
        force_n,
        cfg.push_duration_s,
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
    searches = {c: _Search(cfg) for c in cells}
    used: dict[tuple[Cell, float], str] = {}  # (cell, force) -> trial key, every episode we used
    known = cache.known
    t0 = time.perf_counter()
    cached_at_start = len(known)
    n_run, rounds = 0, 0
    fn = run_trial if fork else run_trial_full
    busy_s, histories_built = 0.0, 0
    while True:
        batch: dict[str, SweepTrial] = {}
        for cell, search in searches.items():
            # Advance through anything the cache already answers, up to the first unknown trial.
            while forces := search.wanted_n():
                keys = {f: _trial(cfg, cell, f).key() for f in forces}
                used.update({(cell, f): k for f, k in keys.items()})
                missing = [f for f, k in keys.items() if k not in known]
                if missing:
                    for f in missing:
                        batch.setdefault(keys[f], _trial(cfg, cell, f))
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
            nonlocal busy_s, histories_built
            cache.add(items[i], outcome)
            busy_s += outcome.wall_s
            histories_built += outcome.history_built
            if on_trial is not None:
                on_trial(outcome)

        engine.map(fn, items, done)
        n_run += len(items)
    wall = time.perf_counter() - t0
    result = _assemble(cfg, cells, searches, used, known)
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
    searches: dict[Cell, _Search],
    used: dict[tuple[Cell, float], str],
    known: dict[str, TrialOutcome],
) -> SweepResult:
    labels = {v: v.label(cfg) for v in cfg.variants()}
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
                "impulse_ns": force * cfg.push_duration_s,
                "survived": out.survived,
                "fell_at_s": out.fell_at_s,
            }
        )
    directions = []
    for cell in cells:
        answer = searches[cell].answer_n
        tried = by_cell[cell]
        fell_below = sorted(f for f, ok in tried if not ok and f < answer)
        first_fall = min((f for f, ok in tried if not ok), default=math.inf)
        safe = max((f for f, ok in tried if ok and f < first_fall), default=0.0)
        directions.append(
            {
                "variant": labels[cell.variant],
                "case": case_label(cell.remaining_fraction),
                "direction_deg": cell.direction_deg,
                "force_n": answer,
                "impulse_ns": answer * cfg.push_duration_s,
                "at_cap": answer >= cfg.max_force_n,
                "non_monotonic": bool(fell_below),
                "fell_below_answer_n": fell_below,
                # Largest survived push weaker than every fall seen: the cautious reading.
                "monotone_impulse_ns": safe * cfg.push_duration_s,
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


# --- outputs ---------------------------------------------------------------------------------


def write_outputs(result: SweepResult, out_dir: Path) -> list[Path]:
    """results.json, results.csv (every episode) and one polar DP figure per timing case."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / "results.json", out_dir / "results.csv"]
    paths[0].write_text(json.dumps(result.to_dict(), indent=1) + "\n")
    with paths[1].open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(result.episodes[0]) if result.episodes else [])
        writer.writeheader()
        writer.writerows(result.episodes)
    for r in result.config.remaining_fractions:
        case = case_label(r)
        polys: dict[str, tuple[list[float], list[float]]] = {}
        flagged: dict[str, list[float]] = {}
        for d in result.directions:
            if d["case"] != case:
                continue
            dirs, imps = polys.setdefault(d["variant"], ([], []))
            dirs.append(d["direction_deg"])
            imps.append(d["impulse_ns"])
            if d["non_monotonic"]:
                flagged.setdefault(d["variant"], []).append(d["direction_deg"])
        stem = out_dir / f"dp_{round(100 * r)}pct_left"
        paths += plot_polygons(f"Disturbance polygons, {case}", polys, flagged, stem)
    return paths


def format_table(result: SweepResult) -> str:
    lines = [f"{'case':<10} {'controller':<28} {'DP area [(N s)^2]':>18}  flagged θ [deg]"]
    for a in result.areas:
        flags = ", ".join(f"{d:g}" for d in a["non_monotonic_directions"]) or "-"
        cap = f"  (at cap: {', '.join(f'{d:g}' for d in a['at_cap_directions'])})"
        lines.append(
            f"{a['case']:<10} {a['variant']:<28} {a['area_ns2']:>18.1f}  {flags}"
            + (cap if a["at_cap_directions"] else "")
        )
    for c in result.comparisons:
        pct = "n/a (zero area)" if c["percent_larger"] is None else f"{c['percent_larger']:+.1f} %"
        lines.append(f"{c['case']}: {c['a']} vs {c['b']}: {pct}")
    run = result.run
    if run:
        lines.append(
            f"{run['trials_run']} trials run, {run['trials_cached']} from cache, "
            f"{run['rounds']} rounds, {run['wall_s']:.0f} s on {run['engine']} x{run['workers']} "
            f"({run['trials_per_s']:.3f} trials = episodes per s)"
        )
        how = (
            f"forked from {run['histories_simulated']} simulated pre-push histories"
            if run["forked"]
            else "each simulated from t = 0 (--no-fork)"
        )
        lines.append(
            f"trials {how}; workers busy {100 * run['worker_utilization']:.0f} % of the time"
            f" (load average {run['load_avg_1min_at_end']:.1f})"
        )
    return "\n".join(lines)


# --- CLI -------------------------------------------------------------------------------------


def _list(kind: Callable[[str], Any]) -> Callable[[str], tuple[Any, ...]]:
    def parse(text: str) -> tuple[Any, ...]:
        return tuple(kind(v.strip()) for v in text.split(",") if v.strip())

    return parse


def _method(name: str) -> str:
    valid = method_names()
    if name not in valid:
        raise argparse.ArgumentTypeError(
            f"unknown method {name!r}; valid methods: {', '.join(valid)}"
        )
    return name


def _on_off(value: str) -> bool:
    if value not in ("on", "off"):
        raise argparse.ArgumentTypeError(f"{value!r} is not 'on' or 'off'")
    return value == "on"


def add_sweep_parser(subparsers: Any) -> None:
    """Register `pushlab sweep` (the CLI adds this one call)."""
    p = subparsers.add_parser(
        "sweep",
        help="disturbance polygons: max endurable impulse per direction, by bisection",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument(
        "--methods",
        type=_list(_method),
        default=DEFAULT_METHODS,
        help=f"comma list from: {', '.join(method_names())}",
    )
    p.add_argument(
        "--remaining",
        type=_list(float),
        default=(0.7, 0.5, 0.3),
        help="fractions of step 4's SSP left at the push (timing cases)",
    )
    p.add_argument("--directions", type=int, default=12, help="evenly spaced directions")
    p.add_argument("--resolution-ns", type=float, default=1.0, help="impulse resolution [N s]")
    p.add_argument("--dsp-scaler", type=_list(_on_off), default=(False,), help="on, off or on,off")
    p.add_argument("--t-dsp", type=_list(float), default=(0.3,), help="nominal DSP time(s) [s]")
    p.add_argument("--max-force-n", type=float, default=800.0, help="bisection upper bound [N]")
    p.add_argument(
        "--checks",
        type=_list(float),
        default=(0.25, 0.5, 0.75),
        help="fractions of the answer re-run to detect non-monotonic survival",
    )
    p.add_argument(
        "--survive-s",
        type=float,
        default=SURVIVE_AFTER_S,
        help="seconds upright after the push that count as survived",
    )
    p.add_argument("--out", type=Path, required=True, help="output directory (holds the cache)")
    p.add_argument("--engine", choices=ENGINES, help="local (default) or dask")
    p.add_argument("--address", help="Dask scheduler, e.g. tcp://host:8786 (implies dask)")
    p.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument(
        "--no-fork",
        action="store_true",
        help="simulate every trial from t = 0 instead of forking it from the shared pre-push "
        "history (same results, ~3x slower)",
    )
    add_set_argument(p)
    p.set_defaults(func=cmd_sweep)


def config_from_args(args: argparse.Namespace) -> SweepConfig:
    return SweepConfig(
        methods=tuple(args.methods),
        remaining_fractions=tuple(args.remaining),
        n_directions=args.directions,
        resolution_ns=args.resolution_ns,
        dsp_scalers=tuple(args.dsp_scaler),
        t_dsp_s=tuple(args.t_dsp),
        max_force_n=args.max_force_n,
        check_fractions=tuple(args.checks),
        survive_after_s=args.survive_s,
        overrides=parse_overrides(args.overrides),
    )


def cmd_sweep(args: argparse.Namespace) -> int:
    try:
        cfg = config_from_args(args)
        engine_name = args.engine or ("dask" if args.address else "local")
        # Dask narrates every worker start and client connect at INFO: keep the table readable.
        logging.getLogger("distributed").setLevel(logging.WARNING)
        engine = make_engine(engine_name, address=args.address, workers=args.workers)
    except (SweepError, EngineError, ScenarioError, PushError, OverrideError) as exc:
        print(f"pushlab sweep: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    cache = TrialCache(args.out / "cache.jsonl")
    print(
        f"pushlab sweep: {len(cfg.variants())} controllers x {len(cfg.remaining_fractions)} "
        f"cases x {cfg.n_directions} directions: at most {max_trials(cfg)} trials "
        f"({len(cache.known)} in the cache) on {engine.name} x{engine.workers}",
        file=sys.stderr,
    )
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=0, unit="trial", file=sys.stderr, dynamic_ncols=True)

    def on_round(info: RoundInfo) -> None:
        if bar is not None:
            bar.total = bar.n + info.remaining_upper_bound
            bar.set_description(f"round {info.round_index} ({info.new_trials} trials)")
            bar.refresh()

    def on_trial(outcome: TrialOutcome) -> None:
        if bar is not None:
            bar.update(1)

    try:
        result = run_sweep(
            cfg, engine, cache, on_round=on_round, on_trial=on_trial, fork=not args.no_fork
        )
    finally:
        engine.close()
        if bar is not None:
            bar.close()
    paths = write_outputs(result, args.out)
    print(format_table(result))
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0
