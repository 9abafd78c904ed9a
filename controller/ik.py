"""Analytic 6-DOF leg inverse kinematics for TOCABI's legs.

Hip yaw (z), roll (x) and pitch (y) intersect at the hip point; knee (y); ankle pitch (y) and
roll (x) intersect at the ankle point. Thigh and shank are both 0.35 m (the model's numbers).
The closed form is the classic one for this joint order (Kajita et al., *Introduction to
Humanoid Robotics*, the `IK_leg` of the HRP family), in plain floats: ~10 µs per leg, exact to
rounding on reachable targets; an unreachable target is clamped to the straight leg.
"""

from __future__ import annotations

import math

import numpy as np

THIGH_M = 0.35
SHANK_M = 0.35
# Hip point in the pelvis frame, per side.
HIP_OFFSET_M = {"l": np.array([0.11, 0.1025, -0.1025]), "r": np.array([0.11, -0.1025, -0.1025])}
_SOLE_TUPLE = (0.03, 0.0, -0.1585)  # = SOLE_IN_ANKLE_M, as floats for the hot path
_HIP_OFFSET_TUPLE = {s: tuple(float(v) for v in o) for s, o in HIP_OFFSET_M.items()}
# Sole centre (on the ground) in the ankle frame; the ankle is 0.1585 m above the sole.
SOLE_IN_ANKLE_M = np.array([0.03, 0.0, -0.1585])


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def leg_ik(
    side: str,
    pelvis_pos: np.ndarray,
    pelvis_rot: np.ndarray,
    ankle_pos: np.ndarray,
    ankle_rot: np.ndarray,
) -> np.ndarray:
    """Joint angles (hip yaw, roll, pitch, knee, ankle pitch, roll) [rad] for one leg.

    pelvis_pos/rot: pelvis frame in world; ankle_pos/rot: the ankle frame (= foot frame) in
    world. Returns (6,). Plain float arithmetic on purpose: it runs twice per 2 kHz tick and
    numpy's per-call overhead on 3-vectors would triple its cost.
    """
    pr = pelvis_rot.tolist()
    ar = ankle_rot.tolist()
    px, py, pz = pelvis_pos.tolist()
    ox, oy, oz = _HIP_OFFSET_TUPLE[side]
    hx = px + pr[0][0] * ox + pr[0][1] * oy + pr[0][2] * oz
    hy = py + pr[1][0] * ox + pr[1][1] * oy + pr[1][2] * oz
    hz = pz + pr[2][0] * ox + pr[2][1] * oy + pr[2][2] * oz
    ax, ay, az = ankle_pos.tolist()
    dx, dy, dz = hx - ax, hy - ay, hz - az
    # r = ankle_rotᵀ (hip − ankle): the hip seen from the ankle frame.
    r0 = ar[0][0] * dx + ar[1][0] * dy + ar[2][0] * dz
    r1 = ar[0][1] * dx + ar[1][1] * dy + ar[2][1] * dz
    r2 = ar[0][2] * dx + ar[1][2] * dy + ar[2][2] * dz
    a, b = THIGH_M, SHANK_M
    c = min(math.sqrt(r0 * r0 + r1 * r1 + r2 * r2), a + b - 1e-9)
    cos_knee = (c * c - a * a - b * b) / (2.0 * a * b)
    knee = math.acos(max(-1.0, min(1.0, cos_knee)))
    alpha = math.asin(max(-1.0, min(1.0, a / c * math.sin(math.pi - knee))))
    ankle_roll = math.atan2(r1, r2)
    if ankle_roll > math.pi / 2:
        ankle_roll -= math.pi
    elif ankle_roll < -math.pi / 2:
        ankle_roll += math.pi
    ankle_pitch = -math.atan2(r0, math.copysign(math.hypot(r1, r2), r2)) - alpha
    # rot = pelvis_rotᵀ · ankle_rot · Rx(−roll) · Ry(−(pitch + knee)); only 5 entries needed.
    cr, sr = math.cos(-ankle_roll), math.sin(-ankle_roll)
    cp, sp = math.cos(-ankle_pitch - knee), math.sin(-ankle_pitch - knee)
    # m = pelvis_rotᵀ · ankle_rot
    (p00, p01, p02), (p10, p11, p12), (p20, p21, p22) = pr
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = ar

    def m_row(i0: float, i1: float, i2: float) -> tuple[float, float, float]:
        return (
            i0 * a00 + i1 * a10 + i2 * a20,
            i0 * a01 + i1 * a11 + i2 * a21,
            i0 * a02 + i1 * a12 + i2 * a22,
        )

    # rows of m = pelvis_rotᵀ · ankle_rot (row i uses column i of pelvis_rot)
    rows = (m_row(p00, p10, p20), m_row(p01, p11, p21), m_row(p02, p12, p22))
    rot = []
    for m0, m1, m2 in rows:
        n1 = m1 * cr + m2 * sr  # · Rx(−roll)
        n2 = -m1 * sr + m2 * cr
        rot.append((m0 * cp - n2 * sp, n1, m0 * sp + n2 * cp))  # · Ry(θ)
    hip_yaw = math.atan2(-rot[0][1], rot[1][1])
    cz, sz = math.cos(hip_yaw), math.sin(hip_yaw)
    hip_roll = math.atan2(rot[2][1], -rot[0][1] * sz + rot[1][1] * cz)
    hip_pitch = math.atan2(-rot[2][0], rot[2][2])
    return np.array([hip_yaw, hip_roll, hip_pitch, knee, ankle_pitch, ankle_roll])


def ankle_pose_for_sole(
    sole_xyz: np.ndarray | tuple[float, float, float], yaw_rad: float
) -> tuple[np.ndarray, np.ndarray]:
    """Ankle frame pose for a flat foot whose sole centre is at sole_xyz with the given yaw."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    ox, oy, oz = _SOLE_TUPLE
    x, y, z = (float(v) for v in sole_xyz)
    pos = np.array([x - (c * ox - s * oy), y - (s * ox + c * oy), z - oz])
    return pos, np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
