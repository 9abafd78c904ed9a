"""`pushlab bench`'s floor of the 2 kHz loop: what a tick costs in its compiled kernels, the
physics and the 50 Hz MPC alone, i.e. what would be left were all the Python between the
stages gone (the whole-body tick as one compiled call, Python only at events).

Each kernel's machine code (`controller.jit.entry_point`, held by its stage) and `mj_step`
are timed where the loop calls them (CPU time of this thread); the timers' clock reads are
taken out as in `app.bench.ticks.bench_stages`. Kernels run cold in the loop (the physics
evicts their data), so their costs here are ~2x their warm micro-benchmarks.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import mujoco

# (label, owner in the session, attribute holding the compiled call)
KERNELS = (
    # a quiet tick's one call (controller/walking/quiet_kernels.py); the rows below it are
    # the same kernels called by the full ticks
    ("quiet tick (robot update to servo, one call)", "quiet", "_kernel"),
    ("kinematics + tick floats (Robot.update)", "robot", "_update_kernel"),
    ("leg targets", "legs", "_kernel"),
    ("contact feed-forward", "contact", "_kernel"),
    ("joint servo", "servo", "_torque"),
    ("stepping QP, SSP tick", "adjuster", "_tick_kernel"),
    ("measurement read-out", "sim", "_read_state"),
    ("contact flags", "sim", "_contact_kernel"),
)
MPC = "CP-MPC set-up and solve (50 Hz)"
PHYSICS = "mj_step inside the loop"


def _timed_call(
    fn: Callable[..., Any], totals: dict[str, float], calls: dict[str, int], key: str
) -> Callable[..., Any]:
    clock = time.thread_time

    def wrapper(*args: Any) -> Any:
        t0 = clock()
        out = fn(*args)
        totals[key] += clock() - t0
        calls[key] += 1
        return out

    return wrapper


def bench_kernel_floor(seconds: float) -> tuple[dict[str, float], float, float]:
    """Per 2 kHz tick [s]: each compiled kernel's CPU time, the MPC's (`Balance._solve`,
    whole) and mj_step's inside the walking loop (proposed, in place, after the 2 s stand);
    the whole tick; the bare mj_step of a second, standing model stepped after each tick."""
    from app.bench.ticks import timed_ticks, timer_read_s, walking_after_stand

    session = walking_after_stand(2000.0)
    walker = session.walker
    assert walker is not None
    owners = {
        "robot": walker.robot,
        "legs": walker.legs,
        "contact": walker.contact,
        "servo": walker.servo,
        "adjuster": walker.adjuster,
        "sim": session.sim,
        "quiet": walker.quiet,
    }
    totals: dict[str, float] = {}
    calls: dict[str, int] = {}
    for label, owner, attr in (*KERNELS, (MPC, "balance", "_solve")):
        obj = walker.balance if owner == "balance" else owners[owner]
        fn = getattr(obj, attr)
        if fn is None:  # (a stepping QP without the compiled closed form)
            continue
        totals[label], calls[label] = 0.0, 0
        setattr(obj, attr, _timed_call(fn, totals, calls, label))
    totals[PHYSICS], calls[PHYSICS] = 0.0, 0
    import app.core.sim as sim_module

    # Sim.step calls mujoco.mj_step through its module: time it there, for this run only.
    sim_module.mujoco = _MujocoWithTimedStep(totals, calls)  # type: ignore[assignment]
    try:
        whole, phys, n = timed_ticks(session, seconds)
    finally:
        sim_module.mujoco = mujoco  # type: ignore[assignment]
    read_s = timer_read_s()
    # one of each timed call's two clock reads lands inside what it times
    per_tick = {k: (v - calls[k] * read_s) / n for k, v in totals.items()}
    timers = 2 * sum(calls.values()) * read_s / n
    return per_tick, (whole - timers * n) / n, phys / n


class _MujocoWithTimedStep:
    """The `mujoco` module as `app.core.sim` sees it during the floor's run: `mj_step` timed."""

    def __init__(self, totals: dict[str, float], calls: dict[str, int]) -> None:
        self._step = _timed_call(mujoco.mj_step, totals, calls, PHYSICS)

    def __getattr__(self, name: str) -> Any:
        return self._step if name == "mj_step" else getattr(mujoco, name)


def floor_lines(parts: dict[str, float], whole: float, bare: float) -> list[str]:
    """The floor table: each part [us] and / the bare mj_step; the Python left over; what the
    loop's ratio would be without it."""
    lines = [
        "the 2 kHz loop's floor: its compiled kernels, the physics and the MPC, timed where the "
        "loop calls them (mean; x: / the bare mj_step after each tick):",
        f"{'  part':<44}{'[us]':>8}{'x':>7}",
    ]
    kernels = 0.0
    for label, _, _ in KERNELS:
        if label in parts:
            kernels += parts[label]
            lines.append(f"{'  ' + label:<44}{parts[label] * 1e6:>8.2f}{parts[label] / bare:>7.2f}")
    floor = kernels + parts[MPC] + parts[PHYSICS]
    glue = whole - floor
    lines += [
        f"{'  compiled kernels together':<44}{kernels * 1e6:>8.2f}{kernels / bare:>7.2f}",
        f"{'  ' + MPC:<44}{parts[MPC] * 1e6:>8.2f}{parts[MPC] / bare:>7.2f}",
        f"{'  ' + PHYSICS:<44}{parts[PHYSICS] * 1e6:>8.2f}{parts[PHYSICS] / bare:>7.2f}",
        f"{'  the Python between them':<44}{glue * 1e6:>8.2f}{glue / bare:>7.2f}",
        f"{'  whole tick (timers taken out)':<44}{whole * 1e6:>8.2f}{whole / bare:>7.2f}",
        f"  ratio with no Python between the kernels (kernels + MPC + physics / bare mj_step): "
        f"{floor / bare:.2f}",
    ]
    return lines
