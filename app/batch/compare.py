"""`pushlab compare`: the largest endurable impulse of each method for one push direction and
timing, as a table (the paper's method comparison at a single point of its polygons).

Built on the sweep's search (app/batch/bisection.py): one bisection per method, all advanced
in lockstep over a local pool, with no re-checks below the answer (`pushlab sweep` does
those) and an in-memory trial cache.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from app.batch.bisection import Bisection, Search, search_in_lockstep
from app.batch.engines import LocalPoolEngine
from app.batch.trials import (
    SURVIVE_AFTER_S,
    PushTrial,
    SweepTrial,
    TrialCache,
    run_trial,
    run_trial_full,
)
from app.core.pushes import PAPER_PUSH_DURATION_S, PushForm
from app.core.robot_bodies import robot_mass_kg
from app.core.session import SessionConfig

PUSH_DURATION_S = PAPER_PUSH_DURATION_S
PAPER_ORDER = "proposed > krause > zmp-mpc; fixed (no stepping) lowest"


@dataclass(frozen=True)
class CompareJob:
    """One method's bisection: push toward θ = direction_deg at remaining_fraction of step
    4's SSP left, on [0, max_force_n] to resolution_n [N]."""

    method: str
    dsp_scaler: bool
    t_dsp_s: float
    direction_deg: float
    remaining_fraction: float
    max_force_n: float
    resolution_n: float
    scenario: str = "walk-in-place"  # or 'walk' from the velocity command below
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    yaw_rate_radps: float = 0.0
    overrides: tuple[tuple[str, Any], ...] = ()  # --set (app/core/overrides.py)
    wholebody_hz: float = SessionConfig.wholebody_hz
    form: PushForm = PushForm()  # --push-body / --push-point / --push-profile

    @property
    def duration_s(self) -> float:
        return self.form.duration_s(PUSH_DURATION_S)

    @property
    def ns_per_n(self) -> float:
        """Impulse [N s] per N of force (the duration; 2/π of it for a half-sine)."""
        return self.duration_s * self.form.impulse_per_ns

    def base(self) -> SessionConfig:
        return SessionConfig(
            scenario=self.scenario,
            method=self.method,
            dsp_scaler=self.dsp_scaler,
            t_dsp_s=self.t_dsp_s,
            vx_mps=self.vx_mps,
            vy_mps=self.vy_mps,
            yaw_rate_radps=self.yaw_rate_radps,
            overrides=self.overrides,
            wholebody_hz=self.wholebody_hz,
        )

    def trial(self, force_n: float) -> SweepTrial:
        push = PushTrial(
            self.base(),
            self.direction_deg,
            self.remaining_fraction,
            force_n,
            self.duration_s,
            self.form,
        )
        return SweepTrial(push, SURVIVE_AFTER_S)


def run_compare(
    jobs: list[CompareJob], workers: int, *, fork: bool = True
) -> list[tuple[CompareJob, Bisection]]:
    """Every job's bisection, in lockstep over a local pool of `workers` processes; results
    in the order of `jobs`. fork: trials forked from each worker's pre-push history of their
    method (the same results as from t = 0, ~3x faster)."""
    searches = {job: Search(job.max_force_n, job.resolution_n) for job in jobs}
    engine = LocalPoolEngine(workers)
    try:
        search_in_lockstep(
            searches,
            lambda job, force: job.trial(force),
            engine,
            TrialCache(None),
            run_trial if fork else run_trial_full,
        )
    finally:
        engine.close()
    return [(job, searches[job].bisection(job.duration_s)) for job in jobs]


def format_table(rows: list[tuple[CompareJob, Bisection]]) -> str:
    """Endured and first-failed push per method, as impulse [N s] and Δv = impulse / mass."""
    m = robot_mass_kg()
    lines = [
        f"{'method':<14}{'DSP scaler':>11}{'endured [N s]':>15}{'Δv [m/s]':>10}"
        f"{'fell at [N s]':>15}{'Δv [m/s]':>10}{'trials':>8}",
    ]
    for job, b in sorted(rows, key=lambda r: -r[1].survived_n):
        k = job.ns_per_n
        failed = "-" if b.failed_n is None else f"{b.failed_n * k:.1f}"
        failed_dv = "-" if b.failed_n is None else f"{b.failed_n * k / m:.3f}"
        lines.append(
            f"{job.method:<14}{'on' if job.dsp_scaler else 'off':>11}"
            f"{b.survived_n * k:>15.1f}{b.survived_n * k / m:>10.3f}{failed:>15}{failed_dv:>10}"
            f"{len(b.trials):>8}"
        )
    lines.append(f"paper's ordering: {PAPER_ORDER}")
    lines.append(
        "note: bisection assumes every weaker push is survived; `pushlab sweep` re-checks that"
    )
    return "\n".join(lines)
