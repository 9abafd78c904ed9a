"""`pushlab compare` and the bisection behind it, on real trials.

The case is the paper's Fig. 3(a) push direction and timing (θ = 270°, 70 % of step 4's SSP
left), bisected on [0, 800] N to 40 N (8 N s): the cap, then 5 halvings. What is checked:
- the trial sequence is a bisection (replayed here from the trials alone) and the answer is
  the bracket it ends on, at most one resolution wide;
- the bracket is true: the survived force is survived and the failed one is not, re-run from
  t = 0 without forking (a separate code path from the forked trials the bisection used);
- it agrees with the finer measurement of tests/test_methods_separate.py (2 N s resolution,
  2026-12-17 after the in-air stance foot fix: fixed 56.2 / 57.5 N s, proposed 80.0 / 81.2
  N s): a regression pin, beside the independent re-run above;
- the CLI prints those numbers as a table, best first, impulse = force x 0.2 s.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from app.batch.bisection import Bisection
from app.batch.compare import PUSH_DURATION_S, CompareJob, format_table, run_compare
from app.batch.trials import PushTrial, survives
from app.cli import main
from app.core.robot_bodies import robot_mass_kg
from app.core.session import SessionConfig
from tests.helpers import ROOT

DIRECTION, REMAINING, CAP_N, RESOLUTION_N = 270.0, 0.7, 800.0, 40.0
# (survived, failed) impulses [N s] measured at 2 N s resolution (see the module docstring).
MEASURED_NS = {"fixed": (56.2, 57.5), "proposed": (80.0, 81.2)}


def _job(method: str) -> CompareJob:
    return CompareJob(method, False, 0.3, DIRECTION, REMAINING, CAP_N, RESOLUTION_N)


@pytest.fixture(scope="module")
def bisections() -> dict[str, Bisection]:
    """run_compare as `pushlab compare` runs it: the sweep's search, in lockstep over a pool
    of 2 workers, trials forked."""
    jobs = [_job("fixed"), _job("proposed")]
    return {job.method: b for job, b in run_compare(jobs, 2)}


@pytest.mark.slow
@pytest.mark.parametrize("method", ["fixed", "proposed"])
def test_the_trials_are_a_bisection_ending_on_a_bracket_one_resolution_wide(
    bisections, method
) -> None:
    b = bisections[method]
    assert b.trials[0] == (CAP_N, False)  # the cap is tried first, and falls
    lo, hi = 0.0, CAP_N
    for force, survived in b.trials[1:]:
        assert force == (lo + hi) / 2.0
        lo, hi = (force, hi) if survived else (lo, force)
    assert (b.survived_n, b.failed_n) == (lo, hi)
    assert 0.0 < hi - lo <= RESOLUTION_N
    assert len(b.trials) == 1 + 5  # 800 N halved to 25 N <= 40 N
    assert b.impulse_ns == pytest.approx(b.survived_n * PUSH_DURATION_S)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["fixed", "proposed"])
def test_the_bracket_contains_the_pinned_finer_measurement(bisections, method) -> None:
    """Regression pin (2 N s measurement): the 8 N s bracket contains its threshold."""
    b = bisections[method]
    survived_ns, failed_ns = MEASURED_NS[method]
    assert b.failed_n is not None
    assert b.survived_n * 0.2 <= survived_ns and failed_ns <= b.failed_n * 0.2


@pytest.mark.slow
def test_the_bracket_is_true_when_re_run_from_t0_without_forking(bisections) -> None:
    b = bisections["fixed"]
    assert b.failed_n is not None
    base = SessionConfig(method="fixed")
    assert survives(PushTrial(base, DIRECTION, REMAINING, b.survived_n), fork=False)
    assert not survives(PushTrial(base, DIRECTION, REMAINING, b.failed_n), fork=False)


@pytest.mark.slow
def test_stepping_endures_more_than_no_stepping(bisections) -> None:
    assert bisections["proposed"].survived_n > bisections["fixed"].failed_n  # type: ignore[operator]


@pytest.mark.slow
def test_the_cli_prints_the_bisections_as_a_table_best_first(bisections) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "app.cli", "compare", "--methods", "fixed,proposed"]
        + ["--direction", "270", "--remaining", "0.7", "--resolution-ns", "8"]
        + ["--max-force-n", "800", "--workers", "2"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert "θ = 270 deg" in lines[0] and "70% of step 4's SSP left" in lines[0]
    rows = [ln.split() for ln in lines if ln.split()[:1] in (["fixed"], ["proposed"])]
    assert [r[0] for r in rows] == ["proposed", "fixed"]  # best first
    for name, scaler, endured, endured_dv, fell, fell_dv, trials in rows:
        b = bisections[name]  # forked trials give the same results in any process
        assert scaler == "off"
        assert float(endured) == pytest.approx(b.survived_n * 0.2, abs=0.05)
        assert float(fell) == pytest.approx(b.failed_n * 0.2, abs=0.05)  # type: ignore[operator]
        # Δv = impulse / the robot's mass (95.62 kg), beside each impulse
        assert float(endured_dv) == pytest.approx(b.survived_n * 0.2 / robot_mass_kg(), abs=5e-4)
        assert float(fell_dv) == pytest.approx(b.failed_n * 0.2 / robot_mass_kg(), abs=5e-4)  # type: ignore[operator]
        assert int(trials) == len(b.trials)


def test_format_table_sorts_by_endured_impulse_and_marks_a_push_never_failed() -> None:
    rows = [
        (_job("fixed"), Bisection(275.0, 300.0, [(800.0, False)] * 6)),
        (_job("krause"), Bisection(800.0, None, [(800.0, True)])),
        (_job("proposed"), Bisection(400.0, 412.5, [(800.0, False)] * 7)),
    ]
    lines = format_table(rows).splitlines()
    body = [ln.split() for ln in lines[1:4]]
    assert body == [
        ["krause", "off", "160.0", "1.673", "-", "-", "1"],
        ["proposed", "off", "80.0", "0.837", "82.5", "0.863", "7"],
        ["fixed", "off", "55.0", "0.575", "60.0", "0.627", "6"],
    ]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--methods", "proposed,bogus"], "'bogus' is unknown"),
        (["--remaining", "1.5"], r"--remaining=1.5 is outside the allowed range (0, 1]"),
        (["--resolution-ns", "0"], "--resolution-ns=0.0 is outside (0, 50] N s"),
        (["--scenario", "run"], "--scenario='run' is not allowed"),
        (["--scenario", "walk", "--vx", "0.5"], "vx_mps=0.5 is outside the allowed range"),
    ],
)
def test_bad_input_is_refused_before_any_trial(capsys, args, message) -> None:
    assert main(["compare", *args]) == 2
    assert message in capsys.readouterr().err
