"""`pushlab bench`: per-tick costs measured in one run, reported with their ratios.

The machine is shared and noisy, so absolute numbers drift between runs; ratios of things
measured back to back (full tick / bare physics) are what to compare.
"""

from __future__ import annotations

import time
from typing import Any

import mujoco
import numpy as np

from app.core.sim import Sim, SimConfig
from controller.assets import CONTROL_DT_S
from controller.robot import Robot
from controller.standing import StandingController


def _percentiles_us(samples_s: np.ndarray) -> tuple[float, float]:
    return float(np.percentile(samples_s, 50) * 1e6), float(np.percentile(samples_s, 99) * 1e6)


def bench_physics(seconds: float, noslip_iterations: int = 0) -> np.ndarray:
    """Bare `mj_step` with a fixed torque (the stand pose's gravity compensation)."""
    sim = Sim(SimConfig(noslip_iterations=noslip_iterations))
    robot = Robot()
    ctrl = StandingController(robot, sim.data.qpos[7:].copy())
    torque = ctrl.tick(sim.measure()).torque
    n = int(seconds / sim.dt_s)
    out = np.empty(n)
    sim.data.ctrl[:] = torque
    for i in range(n):
        t0 = time.perf_counter()
        mujoco.mj_step(sim.model, sim.data)
        out[i] = time.perf_counter() - t0
    return out


def bench_standing_tick(seconds: float) -> np.ndarray:
    sim = Sim()
    robot = Robot()
    ctrl = StandingController(robot, sim.data.qpos[7:].copy())
    n = int(seconds / sim.dt_s)
    out = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        sim.step(ctrl.tick(sim.measure()).torque)
        out[i] = time.perf_counter() - t0
    return out


def _reference_physics() -> tuple[Sim, np.ndarray, int]:
    """A second, standing model whose bare mj_step is timed after each walking tick (physics
    at the same moments as the loop): the sim, its standing torque, and how often [ticks] it
    is reset so it never drifts from standing."""
    ref = Sim()
    torque = StandingController(Robot(), ref.data.qpos[7:].copy()).tick(ref.measure()).torque
    return ref, torque, int(round(1.0 / ref.dt_s))


def walking_after_stand(wholebody_hz: float) -> Any:
    """A `Session` walking in place (proposed) at ``wholebody_hz``, past its 2 s stand."""
    from app.core.session import Session, SessionConfig

    session = Session(
        SessionConfig(scenario="walk-in-place", method="proposed", wholebody_hz=wholebody_hz)
    )
    while session.time_s < 2.0:
        session.tick()
    return session


def timed_ticks(session: Any, seconds: float) -> tuple[float, float, int]:
    """``seconds`` of ``session``'s ticks, each followed by a bare `mj_step` of a standing
    reference model (`_reference_physics`): CPU time of all the ticks, of all the reference
    steps, and the ticks run."""
    ref, ref_torque, ref_every = _reference_physics()
    n = int(seconds / session.sim.dt_s)
    clock, mj_step = time.thread_time, mujoco.mj_step
    whole = phys = 0.0
    for i in range(n):
        if i % ref_every == 0:
            ref.reset()
            ref.data.ctrl[:] = ref_torque
        t0 = clock()
        session.tick()
        t1 = clock()
        mj_step(ref.model, ref.data)
        t2 = clock()
        whole += t1 - t0
        phys += t2 - t1
    return whole, phys, n


def bench_walking(seconds: float, wholebody_hz: float) -> dict[str, np.ndarray]:
    """The full walking loop (proposed method), in place, from the 2 s stand into walking.

    Each tick is followed by one bare `mj_step` of a second, standing model (fixed torques,
    reset every second), timed apart: "physics" measured on the same core at the same moments
    as the loop, so the ratio of the two holds on a shared machine whose speed drifts. CPU
    times (`time.thread_time`, this thread's) over the whole run are kept for the same
    reason: they leave out the time other processes held the core."""
    from app.core.session import Session, SessionConfig

    session = Session(
        SessionConfig(scenario="walk-in-place", method="proposed", wholebody_hz=wholebody_hz)
    )
    # Skip the stand; time walking ticks (SSP and DSP alike).
    while session.time_s < 2.0:
        session.tick()
    ref, ref_torque, ref_every = _reference_physics()
    n = int(seconds / session.sim.dt_s)
    mpc_every = session.mpc_every_ticks
    tick = np.empty(n)
    phys = np.empty(n)
    mpc: list[float] = []
    mpc_status: list[str] = []  # which solver answered each MPC solve
    stepping: list[float] = []
    last = None
    clock, cpu_clock, mj_step = time.perf_counter, time.thread_time, mujoco.mj_step
    cpu_tick = cpu_phys = 0.0
    for i in range(n):
        if i % ref_every == 0:
            ref.reset()
            ref.data.ctrl[:] = ref_torque
        c0 = cpu_clock()
        t0 = clock()
        session.tick()
        t1 = clock()
        c1 = cpu_clock()
        mj_step(ref.model, ref.data)
        t2 = clock()
        c2 = cpu_clock()
        tick[i], phys[i] = t1 - t0, t2 - t1
        cpu_tick += c1 - c0
        cpu_phys += c2 - c1
        summary = session.tick_summary
        assert summary is not None
        if summary is last:  # a joint-servo tick between whole-body ticks
            continue
        last = summary
        if (session.ticks - 1) % mpc_every == 0:
            mpc.append(summary.mpc_solve_time_s)
            mpc_status.append(summary.mpc_status)
        if summary.stepping_ran:
            stepping.append(summary.stepping_solve_time_s)
    return {
        "tick": tick,
        "physics": phys,
        "mpc": np.array(mpc),
        "mpc_status": np.array(mpc_status),
        "stepping": np.array(stepping),
        "cpu_tick": np.array(cpu_tick / n),
        "cpu_physics": np.array(cpu_phys / n),
    }


# The walking tick's stages (controller/walking/controller.py), each timed where the tick calls
# it, plus the session's measurement read-out and physics step around it.
STAGES = (
    ("measurement read-out (Sim.measure)", "sim", "measure"),
    ("estimate", "estimator", "update"),
    ("MPC set-up and solve (Balance._solve, 50 Hz)", "balance", "_solve"),
    ("balance between solves", "balance", "update"),
    ("step adjustment (incl. stepping QP)", "adjuster", "update"),
    ("leg targets (swing, pelvis servo, IK)", "legs", "update"),
    ("contact feed-forward", "contact", "update"),
    ("joint servo, whole-body tick", "servo", "track"),
    ("joint servo, held reference", "servo", "hold"),
    # the whole-body ticks where nothing but the state moves run the stages above in one
    # compiled call (controller/walking/quiet_tick.py): not through their rows, but this one
    # (its MPC solves, on the MPC's ticks, are in the MPC's row)
    ("quiet whole-body tick (estimate to servo)", "quiet", "tick"),
    ("physics (Sim.step: mj_step + contacts)", "sim", "step"),
)


TIMERS = "stage timers (their clock reads)"


def _timed(
    owner: object,
    method: str,
    totals: dict[str, float],
    key: str,
    calls: dict[str, int],
    inside: list[float],
) -> None:
    """Replace ``owner.method`` (on the instance) by a wrapper that adds its CPU time and
    counts its calls; the time of timed calls made inside it is left to their own rows
    (``inside``: the wrappers' shared stack of their children's time)."""
    inner = getattr(owner, method)
    clock = time.thread_time

    def wrapper(*args: object, **kwargs: object) -> object:
        inside.append(0.0)
        t0 = clock()
        out = inner(*args, **kwargs)
        elapsed = clock() - t0
        totals[key] += elapsed - inside.pop()
        inside[-1] += elapsed
        calls[key] += 1
        return out

    setattr(owner, method, wrapper)


def timer_read_s(n: int = 20_000) -> float:
    """What one `time.thread_time` read costs here and now [s] (a system call: 0.35-1.2 µs
    on this kind of machine, so the stage timers' two reads a stage a tick are not small)."""
    clock = time.thread_time
    t0 = time.perf_counter()
    for _ in range(n):
        clock()
    return (time.perf_counter() - t0) / n


def bench_stages(seconds: float, wholebody_hz: float) -> tuple[dict[str, float], float, float]:
    """CPU time of each stage per 2 kHz tick [s] (its total / ticks run), of the whole tick,
    and of a bare `mj_step` of a second, standing model stepped after each tick (as in
    `bench_walking`); walking in place after the 2 s stand. CPU time (`time.thread_time`,
    this thread's) leaves out the time other processes held the core. The timers' own clock
    reads (`timer_read_s`, measured in the same run: 0.35-1.2 µs each, two per stage call)
    are taken out of the stages and shown as a row of their own; the wrappers' Python (~0.3
    µs a call) stays in "the rest"."""
    session = walking_after_stand(wholebody_hz)
    walker = session.walker
    assert walker is not None
    owners = {
        "sim": session.sim,
        "estimator": walker.estimator,
        "balance": walker.balance,
        "adjuster": walker.adjuster,
        "legs": walker.legs,
        "contact": walker.contact,
        "servo": walker.servo,
        "quiet": walker.quiet,
    }
    totals = dict.fromkeys((label for label, _, _ in STAGES), 0.0)
    calls = dict.fromkeys(totals, 0)
    inside = [0.0]
    for label, owner, method in STAGES:
        _timed(owners[owner], method, totals, label, calls, inside)
    whole, phys, n = timed_ticks(session, seconds)
    # Each timed call reads the clock twice; about one read's cost lands inside the stage it
    # times, the other outside it: both are taken out of their places and shown apart.
    read_s = timer_read_s()
    per_tick = {k: (v - calls[k] * read_s) / n for k, v in totals.items()}
    per_tick[TIMERS] = 2 * sum(calls.values()) * read_s / n
    return per_tick, whole / n, phys / n


def _stage_lines(label: str, stages: dict[str, float], whole: float, physics: float) -> list[str]:
    lines = [
        f"per-stage CPU time per 2 kHz tick, {label} (mean; x: / the bare mj_step after each "
        "tick):",
        f"{'  stage':<44}{'[us]':>8}{'x':>7}",
    ]
    rest = whole
    for name, cost in stages.items():
        rest -= cost
        lines.append(f"{'  ' + name:<44}{cost * 1e6:>8.2f}{cost / physics:>7.2f}")
    lines += [
        f"{'  the rest (planner, telemetry, session)':<44}{rest * 1e6:>8.2f}{rest / physics:>7.2f}",
        f"{'  whole tick':<44}{whole * 1e6:>8.2f}{whole / physics:>7.2f}",
        f"{'  bare mj_step after each tick':<44}{physics * 1e6:>8.2f}{1.0:>7.2f}",
    ]
    return lines


def _status_counts(statuses: np.ndarray) -> str:
    names, counts = np.unique(statuses, return_counts=True)
    return ", ".join(f"{name} {count}" for name, count in zip(names, counts, strict=True))


def _walking_lines(label: str, run: dict[str, np.ndarray], physics: np.ndarray) -> list[str]:
    p50_walk, p99_walk = _percentiles_us(run["tick"])
    p50_mpc, p99_mpc = _percentiles_us(run["mpc"])
    p50_step, p99_step = _percentiles_us(run["stepping"])
    p50_phys, p99_phys = _percentiles_us(run["physics"])
    cpu_tick, cpu_phys = float(run["cpu_tick"]), float(run["cpu_physics"])
    return [
        f"walking, proposed, {label}:",
        f"{'  control tick, full loop':<34}{p50_walk:>10.1f}{p99_walk:>10.1f}",
        f"{'  CP-MPC solve (50 Hz, both axes)':<34}{p50_mpc:>10.1f}{p99_mpc:>10.1f}",
        "  CP-MPC solves by the solver that answered: " + _status_counts(run["mpc_status"]),
        f"{'  stepping QP solve':<34}{p50_step:>10.1f}{p99_step:>10.1f}",
        f"{'  bare mj_step after each tick':<34}{p50_phys:>10.1f}{p99_phys:>10.1f}",
        f"  ratio full loop / physics step per tick (mean): "
        f"{run['tick'].mean() / physics.mean():.2f}",
        f"  real-time factor on one core (mean): {CONTROL_DT_S / run['tick'].mean():.2f}",
        # The wall-clock means above take every other process's time slice with them; the
        # CPU times do not (a preempted bare step can read 20 ms and sink a mean ratio).
        f"  ratio full loop / the bare mj_step after each tick, in CPU time (mean): "
        f"{cpu_tick / cpu_phys:.2f}, real-time factor {CONTROL_DT_S / cpu_tick:.2f}; "
        f"in wall time (p50): {p50_walk / p50_phys:.2f}",
    ]


def run_bench(seconds: float = 2.0) -> str:
    from app.core.session import SessionConfig

    default_hz = SessionConfig().wholebody_hz
    walk_s = max(seconds, 2.0)
    walking = {hz: bench_walking(walk_s, hz) for hz in (default_hz, 2000.0)}
    physics = bench_physics(seconds)
    physics_noslip = bench_physics(seconds, noslip_iterations=30)
    standing = bench_standing_tick(seconds)
    p50_phys, p99_phys = _percentiles_us(physics)
    p50_stand, p99_stand = _percentiles_us(standing)
    p50_ns, p99_ns = _percentiles_us(physics_noslip)
    lines = [
        f"{'item':<34}{'p50 [us]':>10}{'p99 [us]':>10}",
        f"{'physics step (mj_step)':<34}{p50_phys:>10.1f}{p99_phys:>10.1f}",
        f"{'physics step, noslip 30':<34}{p50_ns:>10.1f}{p99_ns:>10.1f}",
        f"{'standing tick (measure+ctrl+step)':<34}{p50_stand:>10.1f}{p99_stand:>10.1f}",
        f"ratio noslip 30 / no noslip (p50): {p50_ns / p50_phys:.2f}",
        f"ratio standing tick / physics step (p50): {p50_stand / p50_phys:.2f}",
        f"standing real-time factor at 2 kHz (mean): {CONTROL_DT_S / standing.mean():.2f}",
    ]
    lines += _walking_lines(
        f"whole-body layer at {default_hz:g} Hz (the default), servo and physics at 2 kHz",
        walking[default_hz],
        physics,
    )
    lines += _walking_lines("everything at 2 kHz (--wholebody-hz 2000)", walking[2000.0], physics)
    speedup = walking[2000.0]["tick"].mean() / walking[default_hz]["tick"].mean()
    lines.append(f"ratio 2 kHz loop / default loop (mean tick): {speedup:.2f}")
    for hz in (default_hz, 2000.0):
        stages, whole, bare = bench_stages(walk_s, hz)
        lines += _stage_lines(f"whole-body layer at {hz:g} Hz", stages, whole, bare)
    from app.bench.kernel_floor import bench_kernel_floor, floor_lines

    lines += floor_lines(*bench_kernel_floor(walk_s))
    return "\n".join(lines)
