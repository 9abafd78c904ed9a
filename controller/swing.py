"""Swing-foot trajectory during one SSP (reference-implementation.md, "Swing").

Time ``t_s`` runs from the SSP start (lift-off) to ``t_ssp_s`` (touch-down); outside it the
foot rests: at the lift-off pose for t <= 0, at the target for t >= t_ssp (the clamp).

- xy and yaw: a cubic with zero end velocities from the lift-off pose to the CURRENT target,
  re-evaluated every tick, s(u) = 3u^2 - 2u^3, u = t / T.
- z: a cubic up to ``height_m`` (0.055 m) over the first half of the SSP and a cubic back to 0
  over the second half; zero vertical velocity at lift-off, apex and touch-down.

When the target (or T) moves mid-swing. Evaluated from the lift-off point alone, as the
authors' code does, a target step of d moves the commanded foot by d s(u) within one tick.
Pass ``prev`` (the state returned on the previous tick) to avoid that: the rest of the swing
is then the cubic Hermite from the previous commanded position and velocity to the new
target with zero velocity at T, so position and velocity stay continuous. With the target
fixed this is the same cubic as the stateless one (a cubic is fixed by its four end
conditions). Accelerations grow like d / (T - t)^2, which is why the stepping controller
freezes target and timing 0.1 s before touch-down. z has no state: it depends on t and T only.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from controller.jit import compiled

SWING_HEIGHT_M = 0.055


class SwingState(NamedTuple):
    """Commanded swing-foot state at ``t_s`` [s] since the SSP start.

    pos_xyz (3,) [m]: world xy, z above the ground the foot lifted from; vel_xyz (3,) [m/s];
    yaw_rad [rad] and yaw_rate_radps [rad/s] of the foot about world z.
    """

    t_s: float
    pos_xyz: np.ndarray
    vel_xyz: np.ndarray
    yaw_rad: float
    yaw_rate_radps: float


def _finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name}={value!r} is not allowed: need a finite number")
    return v


def _xy(name: str, value: Any) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}={value!r} is not allowed: need 2 finite numbers (x, y) in m")
    return arr


def _height(t: float, t_ssp: float, h: float) -> tuple[float, float]:
    """(z [m], z_dot [m/s]) of the up-and-down cubic, t within [0, t_ssp]."""
    half = t_ssp / 2.0
    up = t < half
    u = t / half if up else (t - half) / half
    s = u * u * (3.0 - 2.0 * u)
    ds = 6.0 * u * (1.0 - u) / half
    return (h * s, h * ds) if up else (h * (1.0 - s), -h * ds)


def swing_trajectory(
    t_s: float,
    t_ssp_s: float,
    liftoff_xy: Any,
    target_xy: Any,
    *,
    liftoff_yaw_rad: float = 0.0,
    target_yaw_rad: float = 0.0,
    height_m: float = SWING_HEIGHT_M,
    prev: SwingState | None = None,
) -> SwingState:
    """Swing-foot state at ``t_s`` [s] since lift-off for an SSP of ``t_ssp_s`` [s].

    Args:
        liftoff_xy, target_xy: (2,) [m], where the foot lifted off and where it must land now.
        liftoff_yaw_rad, target_yaw_rad: foot yaw at lift-off and landing [rad].
        height_m: apex height [m] (>= 0), reached at t = t_ssp / 2.
        prev: the state returned for the previous tick; used (see module docstring) when
            0 <= prev.t_s < t_s < t_ssp_s, ignored otherwise.
    """
    t = _finite("t_s", t_s)
    t_ssp = _finite("t_ssp_s", t_ssp_s)
    if t_ssp <= 0.0:
        raise ValueError(f"t_ssp_s={t_ssp_s!r} is not allowed: need a duration > 0 s")
    h = _finite("height_m", height_m)
    if h < 0.0:
        raise ValueError(f"height_m={height_m!r} is not allowed: need a height >= 0 m")
    p0 = np.array([*_xy("liftoff_xy", liftoff_xy), _finite("liftoff_yaw_rad", liftoff_yaw_rad)])
    p1 = np.array([*_xy("target_xy", target_xy), _finite("target_yaw_rad", target_yaw_rad)])
    if t <= 0.0 or t >= t_ssp:  # resting before lift-off / landed: the clamp
        rest = p0 if t <= 0.0 else p1
        return SwingState(t, np.array([rest[0], rest[1], 0.0]), np.zeros(3), rest[2], 0.0)
    # q = (x, y, yaw): planar part of the foot pose.
    if prev is not None and 0.0 <= prev.t_s < t:
        r = t_ssp - prev.t_s  # time left from the previous tick to touch-down
        u = (t - prev.t_s) / r
        q_p = np.array([prev.pos_xyz[0], prev.pos_xyz[1], prev.yaw_rad])
        dq_p = np.array([prev.vel_xyz[0], prev.vel_xyz[1], prev.yaw_rate_radps]) * r
        # Cubic Hermite basis: (q_p, dq_p) at u = 0, (p1, 0) at u = 1.
        h00, h10, h01 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2
        d00, d10, d01 = 6 * u**2 - 6 * u, 3 * u**2 - 4 * u + 1, -6 * u**2 + 6 * u
        q = h00 * q_p + h10 * dq_p + h01 * p1
        dq = (d00 * q_p + d10 * dq_p + d01 * p1) / r
    else:
        u = t / t_ssp
        q = p0 + (p1 - p0) * (u * u * (3.0 - 2.0 * u))
        dq = (p1 - p0) * (6.0 * u * (1.0 - u) / t_ssp)
    z, dz = _height(t, t_ssp, h)
    return SwingState(
        t, np.array([q[0], q[1], z]), np.array([dq[0], dq[1], dz]), float(q[2]), float(dq[2])
    )


def swing_position(
    t_s: float,
    t_ssp_s: float,
    liftoff_xy: Any,
    target_xy: Any,
    height_m: float = SWING_HEIGHT_M,
) -> np.ndarray:
    """(3,) swing-foot position [m] of the stateless trajectory (no ``prev``): a shorthand."""
    x, y, z, _ = swing_pose(t_s, t_ssp_s, liftoff_xy, target_xy, 0.0, 0.0, height_m)
    return np.array([x, y, z])


def swing_pose(
    t_s: float,
    t_ssp_s: float,
    liftoff_xy: Any,
    target_xy: Any,
    liftoff_yaw_rad: float,
    target_yaw_rad: float,
    height_m: float = SWING_HEIGHT_M,
) -> tuple[float, float, float, float]:
    """(x, y, z [m], yaw [rad]) of the stateless trajectory, in plain floats.

    The 2 kHz loop's version of :func:`swing_trajectory` (same numbers, tested): no input
    validation and no arrays, ~1.5 µs instead of ~40 µs (compiled: :data:`swing_pose_compiled`).
    """
    return swing_pose_floats(
        float(t_s),
        float(t_ssp_s),
        float(liftoff_xy[0]),
        float(liftoff_xy[1]),
        float(target_xy[0]),
        float(target_xy[1]),
        float(liftoff_yaw_rad),
        float(target_yaw_rad),
        float(height_m),
    )


def swing_pose_floats(
    t_s: float,
    t_ssp_s: float,
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    liftoff_yaw_rad: float,
    target_yaw_rad: float,
    height_m: float,
) -> tuple[float, float, float, float]:
    """:func:`swing_pose` on floats only: lift-off (x0, y0), target (x1, y1) [m] (the
    reference of :data:`swing_pose_compiled`)."""
    t_ssp = t_ssp_s
    t = min(max(t_s, 0.0), t_ssp)
    u = t / t_ssp
    sxy = u * u * (3.0 - 2.0 * u)
    half = t_ssp / 2.0
    v = t / half if t < half else (t - half) / half
    sz = v * v * (3.0 - 2.0 * v)
    z = height_m * (sz if t < half else 1.0 - sz)
    return (
        x0 + (x1 - x0) * sxy,
        y0 + (y1 - y0) * sxy,
        z,
        liftoff_yaw_rad + (target_yaw_rad - liftoff_yaw_rad) * sxy,
    )


swing_pose_compiled = compiled(swing_pose_floats)
