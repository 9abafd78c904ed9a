"""A trial forked from the kept pre-push history is the full run, bit for bit (real runs).

The pool test runs each trial twice on two real worker processes, once from t = 0 and once
forked: a survived and a fallen push for the proposed method and for the two baselines on
other MPC classes (krause: CP-MPC without footstep variables; zmp-mpc: the ZMP-MPC), with a
1 s survive window (~7 s of simulation per full run, ~1.2 s per forked one).
"""

from __future__ import annotations

import dataclasses

import pytest

from app.batch.engines import LocalPoolEngine
from app.batch.fork_at_push import (
    HISTORIES,
    EpisodeOutput,
    HistoryCache,
    history_key,
    run_forked,
    run_full,
)
from app.batch.trials import PushTrial, SweepTrial
from app.core.episode import EpisodeConfig
from app.core.pushes import Push
from app.core.session import ScenarioError, SessionConfig

# (method, force [N]) at 70 % of step 4's SSP left, toward -x, and whether it is survived.
CASES = [
    ("proposed", 100.0, True),
    ("proposed", 800.0, False),
    ("krause", 100.0, True),
    ("krause", 800.0, False),
    ("zmp-mpc", 100.0, True),
    ("zmp-mpc", 800.0, False),
]


def _trial_config(method: str, force_n: float) -> EpisodeConfig:
    push = PushTrial(SessionConfig(method=method), 270.0, 0.7, force_n)
    return SweepTrial(push, survive_after_s=1.0).episode()


def _report(out: EpisodeOutput) -> dict:
    """Everything the episode reports except wall-clock timing."""
    return {k: v for k, v in out.result.to_dict().items() if k != "timing"}


def _assert_same_run(full: EpisodeOutput, forked: EpisodeOutput) -> None:
    assert not full.forked and forked.forked
    assert (forked.result.survived, forked.result.fell_at_s) == (
        full.result.survived,
        full.result.fell_at_s,
    )
    assert forked.qpos == full.qpos
    assert forked.qvel == full.qvel
    assert _report(forked) == _report(full)


@pytest.mark.slow
def test_forked_trials_on_pool_workers_are_the_full_runs_bit_for_bit() -> None:
    configs = [_trial_config(m, f) for m, f, _ in CASES]
    engine = LocalPoolEngine(workers=2)
    try:
        full = engine.map(run_full, configs)
        forked = engine.map(run_forked, configs)
    finally:
        engine.close()
    for (method, force, survived), a, b in zip(CASES, full, forked, strict=True):
        assert a.result.survived is survived, (method, force, a.result.fell_at_s)
        _assert_same_run(a, b)
    # Every method's history was simulated once per worker that forked from it, at most.
    assert sum(b.history_built for b in forked) <= 2 * len({m for m, _, _ in CASES})


def _early_push(force_n: float, duration_s: float = 0.4) -> EpisodeConfig:
    """A push 0.1 s into the walk: a 200-tick history, so these in-process runs are cheap."""
    session = SessionConfig(method="proposed", pushes=(Push(force_n, 90.0, 0.1, 0.1),))
    return EpisodeConfig(session=session, duration_s=duration_s)


def test_in_process_fork_reuses_the_history_and_leaves_it_untouched() -> None:
    HISTORIES.clear()
    weak, strong = _early_push(20.0), _early_push(600.0)
    first = run_forked(weak)
    second = run_forked(strong)
    again = run_forked(weak)
    assert first.history_built and not second.history_built and not again.history_built
    assert len(HISTORIES) == 1
    # The kept history did not move: forking the same trial again gives the same bytes.
    assert (again.qpos, again.qvel) == (first.qpos, first.qvel)
    assert second.qvel != first.qvel  # ...and the push did act
    _assert_same_run(run_full(strong), second)


def test_history_key_ignores_the_push_but_not_its_start() -> None:
    a, b = _early_push(20.0), _early_push(600.0)
    assert history_key(a) == history_key(b)
    later = dataclasses.replace(
        a.session, pushes=(dataclasses.replace(a.session.pushes[0], start_s=0.2),)
    )
    assert history_key(dataclasses.replace(a, session=later)) != history_key(a)
    other = dataclasses.replace(a, session=dataclasses.replace(a.session, method="krause"))
    assert history_key(other) != history_key(a)


def test_unforkable_configs_are_refused_with_the_reason() -> None:
    with pytest.raises(ScenarioError, match="needs a push"):
        history_key(EpisodeConfig(session=SessionConfig(), duration_s=1.0))
    with pytest.raises(ScenarioError, match="cannot be recorded"):
        history_key(dataclasses.replace(_early_push(20.0), rrd_path="x.rrd"))
    pushes = (Push(10.0, 0.0, 0.3, 0.1), Push(10.0, 0.0, 0.1, 0.1))
    with pytest.raises(ScenarioError, match="first push to be the earliest"):
        history_key(EpisodeConfig(session=SessionConfig(pushes=pushes), duration_s=1.0))
    with pytest.raises(ValueError, match=r"max_entries=0 .*\[1, inf\)"):
        HistoryCache(0)


def test_an_error_in_the_forked_child_reaches_the_caller() -> None:
    # An episode ending before its push cannot come from a history that reached the push.
    with pytest.raises(ScenarioError, match="shorter than the 200 already run") as exc:
        run_forked(_early_push(20.0, duration_s=0.05))
    assert any("raised in the forked trial" in note for note in exc.value.__notes__)
