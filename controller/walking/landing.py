"""Where a swing foot may land: the leg reach, and where the foot is headed on its plan.

Shared by the balance MPC's ΔF bounds (balance.py) and the stepping QP's boxes
(step_adjustment.py), which both bound a landing around the same anchor.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from controller.footsteps import Phase, StepSchedule

# Narrowest box handed to a QP [m]: piqp's interior point reports a zero-width box (lower ==
# upper) as PIQP_PRIMAL_INFEASIBLE, so a bound pinched by the leg reach keeps this width.
MIN_BOX_WIDTH_M = 0.002


class Liftoff(NamedTuple):
    """Where the swing foot of step ``k`` left the floor: sole centre xy [m] world (2,) and
    its measured yaw [rad]."""

    k: int
    xy: np.ndarray
    yaw_rad: float


def reach_interval(
    anchor_m: float, half_m: float, centre_m: float, reach_m: float
) -> tuple[float, float]:
    """[anchor ± half] ∩ [centre ± reach] along one axis, lower < upper by construction.

    When the two do not overlap by MIN_BOX_WIDTH_M the reach wins (a leg cannot go further):
    a box of that width at the reach's edge on the anchor's side.
    """
    lo = max(anchor_m - half_m, centre_m - reach_m)
    hi = min(anchor_m + half_m, centre_m + reach_m)
    if hi - lo >= MIN_BOX_WIDTH_M:
        return lo, hi
    w = 0.5 * MIN_BOX_WIDTH_M
    mid = min(max(0.5 * (lo + hi), centre_m - reach_m + w), centre_m + reach_m - w)
    return mid - w, mid + w


def swing_anchor(
    schedule: StepSchedule,
    k: int,
    foot_xy: tuple[float, float],
    phase: Phase,
    liftoff: Liftoff | None,
) -> tuple[float, float]:
    """Where step k's swing foot (now at ``foot_xy``) is headed on its plan, in world xy [m]:
    its position now plus the part of its planned travel still ahead, (1 − σ)(F_plan −
    lift-off), σ the swing's progress (0 before lift-off, 1 after touchdown).

    The authors bound the landing around the swing foot's *current* x. Walking in place
    (F_plan = lift-off) that is exactly this; walking forward, their rule would forbid
    every planned stride at lift-off (the foot is a stride behind its landing), this one
    centres the box on the plan and moves it with any adjustment the foot has made.
    """
    fx, fy = schedule.landing_xy(k)
    nx, ny = foot_xy
    if phase.k != k or phase.name == "dsp_out":
        return nx, ny
    if phase.name == "ssp" and liftoff is not None and liftoff.k == k:
        u = min(max(phase.t_in_phase_s / phase.duration_s, 0.0), 1.0)
        ahead = 1.0 - u * u * (3.0 - 2.0 * u)  # the swing's cubic (controller/swing.py)
        lx, ly = liftoff.xy.tolist()
    else:  # before lift-off the foot stands where it lifts off
        ahead, lx, ly = 1.0, nx, ny
    return nx + ahead * (fx - lx), ny + ahead * (fy - ly)
