"""`pushlab bench`'s floor table (app/bench/kernel_floor.py): every compiled kernel of the 2 kHz
walk is found and timed where the loop calls it, the parts fit inside the whole tick, and the
timed mj_step is taken out of `app.core.sim` again afterwards."""

from __future__ import annotations

import mujoco

import app.core.sim as sim_module
from app.bench.kernel_floor import KERNELS, MPC, PHYSICS, bench_kernel_floor, floor_lines


def test_the_floor_times_each_kernel_inside_the_whole_tick_and_restores_mj_step() -> None:
    # 3000 ticks of walking in place: step 0 (never adjusted) and step 1 (its SSP re-timed)
    parts, whole_s, bare_s = bench_kernel_floor(1.5)
    assert sim_module.mujoco is mujoco
    assert set(parts) == {label for label, _, _ in KERNELS} | {MPC, PHYSICS}
    kernels = sum(parts[label] for label, _, _ in KERNELS)
    # each kernel ran (its CPU time after the timer reads are taken out is positive); the MPC
    # solved (every 40 ticks); physics inside the loop costs at least a bare step's half
    assert all(parts[label] > 0.0 for label, _, _ in KERNELS)
    assert parts[MPC] > 0.0 and parts[PHYSICS] > 0.5 * bare_s
    assert kernels + parts[MPC] + parts[PHYSICS] < whole_s
    lines = floor_lines(parts, whole_s, bare_s)
    ratio = float(lines[-1].rsplit(":", 1)[1])
    assert ratio == round((kernels + parts[MPC] + parts[PHYSICS]) / bare_s, 2)
