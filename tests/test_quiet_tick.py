"""The quiet whole-body tick (controller/walking/quiet_tick.py) against the full one.

Two sessions of the same episode run side by side, one with the quiet path (the default), one
with every tick the full one (`walker.quiet = None`, the reference). On every tick: the same
state bytes, the same tick summary and the same telemetry, field for field (solve times
aside: each session times its own solves). Through pushes, falls, turning and walking with
the velocity planner, the DSP scaler, methods with and without the stepping QP, at 2 kHz and
at the 500 Hz whole-body rate. Each case also asserts that most walking ticks were quiet, so
a quiet path that never engages cannot pass."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from app.core.session import Session, SessionConfig, scenario_pushes

TIMES = {"mpc_solve_time_s", "stepping_solve_time_s"}  # each session times its own solves

CASES = {
    "proposed+scaler, Fig. 3(a), 2 kHz": dict(
        scenario="paper-fig3a", method="proposed", dsp_scaler=True, wholebody_hz=2000
    ),
    "proposed, turning walk, 2 kHz": dict(
        scenario="walk", method="proposed", wholebody_hz=2000, vx_mps=0.15, yaw_rate_radps=0.25
    ),
    "zmp-mpc, Fig. 4(a), 2 kHz": dict(scenario="paper-fig4a", method="zmp-mpc", wholebody_hz=2000),
    "fixed (no stepping), Fig. 3(a), 2 kHz": dict(
        scenario="paper-fig3a", method="fixed", wholebody_hz=2000
    ),
    "proposed+scaler, Fig. 3(a), 500 Hz": dict(
        scenario="paper-fig3a", method="proposed", dsp_scaler=True, wholebody_hz=500
    ),
}


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (
            isinstance(a, np.ndarray)
            and isinstance(b, np.ndarray)
            and a.shape == b.shape
            and a.tobytes() == b.tobytes()
        )
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float):  # bit for bit: -0.0 is not 0.0
        return np.float64(a).tobytes() == np.float64(b).tobytes()
    return bool(a == b) and type(a) is type(b)


def _differences(quiet: Session, full: Session) -> list[str]:
    out = []
    for name in ("qpos", "qvel", "ctrl"):
        if getattr(quiet.sim.data, name).tobytes() != getattr(full.sim.data, name).tobytes():
            out.append(name)
    sq, sf = quiet.tick_summary, full.tick_summary
    if (sq is None) != (sf is None):
        out.append("summary")
    elif sq is not None and sf is not None:
        for name in sq._fields:
            if name not in TIMES and not _same(getattr(sq, name), getattr(sf, name)):
                out.append(f"summary.{name}")
    tq, tf = quiet.telemetry, full.telemetry
    assert tq is not None and tf is not None
    for f in dataclasses.fields(tq):
        if f.name not in TIMES and not _same(getattr(tq, f.name), getattr(tf, f.name)):
            out.append(f"telemetry.{f.name}")
    return out


def _quiet_and_full(config: SessionConfig) -> tuple[Session, Session]:
    """Two sessions of ``config`` with its scenario's pushes: the quiet path on in the first,
    every tick the full one in the second (the reference)."""
    quiet, full = Session(config), Session(config)
    for s in (quiet, full):
        for p in scenario_pushes(config.scenario, s.config):
            s.add_push(p)
    assert full.walker is not None and quiet.walker is not None
    full.walker.quiet = None
    return quiet, full


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_quiet_ticks_are_the_full_ticks_bit_for_bit(case: str) -> None:
    config = SessionConfig(**CASES[case])
    quiet, full = _quiet_and_full(config)
    counter = quiet.walker.quiet
    assert counter is not None
    differ: dict[str, int] = {}
    ticks = 0
    # (to 8 s, or half a second into a fall)
    while quiet.time_s < 8.0 and not (
        quiet.sim.fallen and quiet.time_s > quiet.sim.fell_at_s + 0.5
    ):
        quiet.tick()
        full.tick()
        ticks += 1
        for d in _differences(quiet, full):
            differ[d] = differ.get(d, 0) + 1
    assert differ == {}
    wholebody_ticks = ticks // full.walker.config.wholebody_every_ticks
    walking = wholebody_ticks * (quiet.time_s - 2.0) / quiet.time_s  # after the 2 s stand
    assert counter.ticks > 0.6 * walking, (counter.ticks, walking)
    # and the MPC's ticks too, most of them (solved by the quiet path)
    mpc_ticks = ticks * (quiet.time_s - 2.0) / quiet.time_s / full.walker.config.mpc_every_ticks
    assert counter.solves > 0.6 * mpc_ticks, (counter.solves, mpc_ticks)


def test_an_mpc_tick_the_quiet_path_solved_and_gave_up_is_not_solved_again():
    """On an MPC tick the quiet path solves the MPC first and may still hand the tick to the
    full path (the capture on the new plan or the stepping tick refuses); the full tick then
    keeps that plan (`WalkingController._solved_tick`) -- a second solve would start from
    the first one's warm start. Forced here on Fig. 3(a) at 2 kHz with the DSP scaler: on
    every third MPC tick the capture after the solve gives up, on the next one the compiled
    call refuses after running. Still the full-tick session's state, summary and telemetry
    bit for bit, and the MPC solved exactly once per MPC tick in both."""
    from controller.walking.balance import Balance

    config = SessionConfig(
        scenario="paper-fig3a", method="proposed", dsp_scaler=True, wholebody_hz=2000
    )
    quiet, full = _quiet_and_full(config)
    path = quiet.walker.quiet
    assert path is not None
    every = quiet.walker.config.mpc_every_ticks
    forced = {"capture": 0, "kernel": 0}
    new_plan, kernel = path._new_plan, path._kernel

    def new_plan_then_give_up(meas: Any, n: int, q: Any, t_sw: float) -> Any:
        got = new_plan(meas, n, q, t_sw)
        if got is not None and (n // every) % 3 == 0:
            forced["capture"] += 1
            path._quiet = None  # (as a capture that refuses leaves it)
            return None
        return got

    walker = quiet.walker
    # what the call writes after its stepping tick (a refusal there writes none of it) and the
    # stepping tick's answer (untouched by a refusal)
    written = (walker.legs._inputs, walker.legs._hold, walker.contact._state,
               walker.adjuster._tick_out)  # fmt: skip

    def kernel_then_refuse(*args: Any) -> bool:
        n = walker.ticks - 1
        if n % every != 0 or (n // every) % 3 != 1:
            return kernel(*args)
        before = [a.copy() for a in written]
        if kernel(*args):  # (run, then undone: as the stepping tick's refusal leaves it)
            for a, b in zip(written, before, strict=True):
                a[:] = b
            forced["kernel"] += 1
            return False
        return False

    path._new_plan = new_plan_then_give_up  # type: ignore[method-assign]
    path._kernel = kernel_then_refuse
    solves = {id(quiet): 0, id(full): 0}
    for s in (quiet, full):
        balance = s.walker.balance
        solve = Balance._solve.__get__(balance)

        def counted(*args: Any, _solve: Any = solve, _key: int = id(s)) -> Any:
            solves[_key] += 1
            return _solve(*args)

        balance._solve = counted  # type: ignore[method-assign]
    differ: dict[str, int] = {}
    while quiet.time_s < 6.0:
        quiet.tick()
        full.tick()
        for d in _differences(quiet, full):
            differ[d] = differ.get(d, 0) + 1
    assert differ == {}
    assert forced["capture"] > 20 and forced["kernel"] > 20, forced
    assert solves[id(quiet)] == solves[id(full)] == quiet.walker.ticks // every + 1
