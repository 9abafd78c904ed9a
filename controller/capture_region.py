"""The one-step capture region of the LIPM: where the swing foot may land so the robot can stop.

Why a region and not just the stepping QP's answer: the QP (eq. 7) picks one landing inside
its step box; the region shows every landing that would do, so a user sees whether a push
left any capturable landing within reach at all (survivable) or not.

Model (the LIPM of eq. 1-3): with the ZMP held at a constant point p of the support polygon
P, the capture point diverges as

    xi(t) = p + (xi_0 - p) e^{omega t}.

The swing foot touches down after t in [t_lo, t_hi] (what is left of the swing, from the
stepping QP's T_ssp bounds). At touchdown the CP must lie in the new sole for the robot to be
capturable without another step (0-step capturable, Koolen et al. 2012). So:

- the touchdown CP set is C = { xi_0 + s (xi_0 - p) : p in P, s in [s_lo, s_hi] } with
  s = e^{omega t} - 1. For each s it is P scaled about xi_0; the union over an interval of s
  of the scaled copies of a convex set is convex, so C is the convex hull of the images of
  P's vertices at s_lo and s_hi (exact, no sampling);
- a landing F (sole centre, sole rotated by `yaw_rad`) captures iff xi(t) - F lies in the
  sole, i.e. F in C (+) (-sole) = C (+) sole (the sole box is symmetric): the Minkowski sum,
  again the hull of vertex sums.

Pure numpy: the walking controller, the live lab's scene and the recorder all use it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from controller.assets import SOLE_HALF_XY_M
from controller.telemetry import Telemetry

FloatArray = np.ndarray


class CaptureRegion(NamedTuple):
    """touchdown_cp_xy: (K, 2) hull of the CPs reachable at touchdown [m]; region_xy: (M, 2)
    hull of the capturing landings (sole centres) [m]; both counter-clockwise, world xy;
    reachable_xy: (R, 2) the region clipped to the step box (R = 0: no capturing landing in
    reach); t_range_s: the touchdown times used (t_lo, t_hi) [s]."""

    touchdown_cp_xy: FloatArray
    region_xy: FloatArray
    reachable_xy: FloatArray
    t_range_s: tuple[float, float]

    @property
    def capturable_in_reach(self) -> bool:
        """Is there a landing in the step box that captures the robot in one step?"""
        return len(self.reachable_xy) >= 3


def convex_hull_xy(points: FloatArray) -> FloatArray:
    """Counter-clockwise convex hull (Andrew's monotone chain) of (N, 2) points; collinear
    points dropped. Fewer than three distinct points come back as they are (sorted)."""
    pts = sorted({(float(x), float(y)) for x, y in np.asarray(points, dtype=float).reshape(-1, 2)})
    if len(pts) <= 2:
        return np.array(pts, dtype=float).reshape(-1, 2)

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def box_corners_xy(
    center_xy: FloatArray, half_xy: tuple[float, float], yaw_rad: float
) -> FloatArray:
    """(4, 2) corners, counter-clockwise, of a box of half sizes `half_xy` rotated by yaw."""
    hx, hy = half_xy
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    rot = np.array([[c, -s], [s, c]])
    return np.asarray(center_xy, dtype=float).reshape(2) + local @ rot.T


def lipm_cp_xy(
    cp0_xy: FloatArray, zmp_xy: FloatArray, omega_per_s: float, t_s: float
) -> FloatArray:
    """The LIPM's closed form: the CP after `t_s` with the ZMP held at `zmp_xy` [m]."""
    p = np.asarray(zmp_xy, dtype=float)
    return p + (np.asarray(cp0_xy, dtype=float) - p) * math.exp(omega_per_s * t_s)


def touchdown_time_range_s(
    t_in_swing_s: float, t_ssp_min_s: float, t_ssp_max_s: float
) -> tuple[float, float]:
    """What is left of the swing [s]: the SSP may end between its bounds, never in the past."""
    return max(t_ssp_min_s - t_in_swing_s, 0.0), max(t_ssp_max_s - t_in_swing_s, 0.0)


def clip_to_box(poly_xy: FloatArray, lb_xy: FloatArray, ub_xy: FloatArray) -> FloatArray:
    """A convex polygon (K, 2) clipped to the axis-aligned box [lb, ub] (Sutherland-Hodgman
    in plain floats: ~4x faster than numpy for a dozen vertices); (0, 2) when they do not
    meet."""
    pts = [(float(x), float(y)) for x, y in np.asarray(poly_xy, dtype=float).reshape(-1, 2)]
    lx, ly = float(lb_xy[0]), float(lb_xy[1])
    ux, uy = float(ub_xy[0]), float(ub_xy[1])
    # (axis, bound, sign): keep points with sign * (p[axis] - bound) >= 0
    for axis, bound, sign in ((0, lx, 1.0), (0, ux, -1.0), (1, ly, 1.0), (1, uy, -1.0)):
        if not pts:
            break
        src, pts = pts, []
        prev = src[-1]
        prev_in = sign * (prev[axis] - bound) >= 0.0
        for cur in src:
            cur_in = sign * (cur[axis] - bound) >= 0.0
            if cur_in != prev_in:
                f = (bound - prev[axis]) / (cur[axis] - prev[axis])
                pts.append((prev[0] + f * (cur[0] - prev[0]), prev[1] + f * (cur[1] - prev[1])))
            if cur_in:
                pts.append(cur)
            prev, prev_in = cur, cur_in
    return np.array(pts, dtype=float).reshape(-1, 2)


def minkowski_sum_convex(a_xy: FloatArray, b_xy: FloatArray) -> FloatArray:
    """Minkowski sum of two counter-clockwise convex polygons, counter-clockwise, without
    collinear vertices: their edges merged by angle (O(n + m), plain floats: ~8x faster than
    the hull of all vertex sums). Polygons of fewer than three vertices take the hull."""
    a = np.asarray(a_xy, dtype=float).reshape(-1, 2)
    b = np.asarray(b_xy, dtype=float).reshape(-1, 2)
    if len(a) < 3 or len(b) < 3:
        return convex_hull_xy((a[:, None, :] + b[None, :, :]).reshape(-1, 2))
    start_x = start_y = 0.0
    edges: list[tuple[float, float, float]] = []  # (angle in [0, 2π), dx, dy)
    for poly in (a.tolist(), b.tolist()):
        # Start at the lowest (then leftmost) vertex: edge angles then rise in [0, 2π).
        i0 = min(range(len(poly)), key=lambda i: (poly[i][1], poly[i][0]))
        start_x += poly[i0][0]
        start_y += poly[i0][1]
        n = len(poly)
        for k in range(n):
            p, q = poly[(i0 + k) % n], poly[(i0 + k + 1) % n]
            dx, dy = q[0] - p[0], q[1] - p[1]
            if dx * dx + dy * dy > 1e-30:
                edges.append((math.atan2(dy, dx) % (2.0 * math.pi), dx, dy))
    edges.sort(key=lambda e: e[0])
    out: list[tuple[float, float]] = []
    x, y = start_x, start_y
    m = len(edges)
    for k in range(m):
        _, dx, dy = edges[k]
        _, px, py = edges[k - 1]
        # A vertex between two parallel edges (same direction) is not a corner.
        if abs(px * dy - py * dx) > 1e-12 * math.hypot(px, py) * math.hypot(dx, dy):
            out.append((x, y))
        x += dx
        y += dy
    return np.array(out, dtype=float).reshape(-1, 2)


def capture_region(
    cp_xy: FloatArray,
    support_xy: FloatArray,
    omega_per_s: float,
    t_range_s: tuple[float, float],
    sole_half_xy: tuple[float, float],
    landing_yaw_rad: float = 0.0,
    step_box_xy: tuple[FloatArray, FloatArray] | None = None,
    step_box_yaw_rad: float = 0.0,
) -> CaptureRegion:
    """The one-step capture region (module docstring) in world xy.

    cp_xy: (2,) measured CP [m]; support_xy: (K, 2) the support polygon the ZMP may use
    (a single point: the ZMP held there, as eq. 3 assumes); t_range_s: (t_lo, t_hi) time
    left until touchdown [s]; sole_half_xy: the landing sole's half sizes [m], rotated by
    `landing_yaw_rad`; step_box_xy: (lb, ub) world-axis box the step must stay in (the
    stepping QP's bounds) in a frame rotated by `step_box_yaw_rad` (the support frame), None:
    no clipping (reachable = the region)."""
    t_lo, t_hi = float(t_range_s[0]), float(t_range_s[1])
    if not (0.0 <= t_lo <= t_hi and math.isfinite(t_hi)):
        raise ValueError(f"t_range_s={t_range_s!r} must satisfy 0 <= t_lo <= t_hi < inf")
    if not omega_per_s > 0.0:
        raise ValueError(f"omega_per_s={omega_per_s!r} must be > 0 1/s")
    xi0 = np.asarray(cp_xy, dtype=float).reshape(2)
    poly = np.asarray(support_xy, dtype=float).reshape(-1, 2)
    if len(poly) == 0:
        raise ValueError("support_xy is empty: no ZMP can act (the robot is in the air)")
    images = [xi0 + (math.exp(omega_per_s * t) - 1.0) * (xi0 - poly) for t in (t_lo, t_hi)]
    cp_hull = convex_hull_xy(np.vstack(images))
    sole = box_corners_xy(np.zeros(2), sole_half_xy, landing_yaw_rad)
    region = minkowski_sum_convex(cp_hull, sole)
    if step_box_xy is None:
        reachable = region
    else:
        lb, ub = (np.asarray(v, dtype=float).reshape(2) for v in step_box_xy)
        c, s = math.cos(step_box_yaw_rad), math.sin(step_box_yaw_rad)
        to_local = np.array([[c, -s], [s, c]])  # row vectors: v_local = v @ R
        reachable = clip_to_box(region @ to_local, lb, ub) @ to_local.T
    return CaptureRegion(cp_hull, region, reachable, (t_lo, t_hi))


def point_in_convex(poly_xy: FloatArray, point_xy: FloatArray, tol_m: float = 1e-9) -> bool:
    """Is `point_xy` inside (or within `tol_m` of) the counter-clockwise convex polygon?"""
    poly = np.asarray(poly_xy, dtype=float).reshape(-1, 2)
    p = np.asarray(point_xy, dtype=float).reshape(2)
    if len(poly) < 3:
        return False
    a, b = poly, np.roll(poly, -1, axis=0)
    edge = b - a
    length = np.hypot(edge[:, 0], edge[:, 1])
    cross = edge[:, 0] * (p[1] - a[:, 1]) - edge[:, 1] * (p[0] - a[:, 0])
    return bool(np.all(cross >= -tol_m * length))


def step_box_corners_xy(lb_xy: FloatArray, ub_xy: FloatArray, yaw_rad: float) -> FloatArray:
    """(4, 2) world corners of the box [lb, ub] of a frame rotated by `yaw_rad`."""
    lb, ub = np.asarray(lb_xy, dtype=float), np.asarray(ub_xy, dtype=float)
    center = 0.5 * (lb + ub)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    world_center = np.array([c * center[0] - s * center[1], s * center[0] + c * center[1]])
    return box_corners_xy(world_center, (0.5 * (ub[0] - lb[0]), 0.5 * (ub[1] - lb[1])), yaw_rad)


def region_of_telemetry(tel: Telemetry, omega_per_s: float) -> CaptureRegion | None:
    """The capture region for this tick's telemetry (single support only, else None): the
    ZMP anywhere in the stance sole (the planned stance foot, rotated by the support yaw),
    touchdown within the SSP bounds left, the landing sole at the support yaw, clipped to
    the stepping QP's step box when it ran."""
    if tel.support_foot_xy is None or tel.swing_t_s is None or tel.t_ssp_range_s is None:
        return None
    yaw = tel.support_yaw_rad
    stance = box_corners_xy(np.asarray(tel.support_foot_xy), SOLE_HALF_XY_M, yaw)
    t_range = touchdown_time_range_s(tel.swing_t_s, *tel.t_ssp_range_s)
    if not np.all(np.isfinite(tel.cp_xy)) or not math.isfinite(t_range[1]):
        return None
    return capture_region(
        tel.cp_xy, stance, omega_per_s, t_range, SOLE_HALF_XY_M, yaw,
        tel.step_box_local, tel.step_box_yaw_rad,
    )  # fmt: skip
