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
    world. Returns (6,).
    """
    hip = pelvis_pos + pelvis_rot @ HIP_OFFSET_M[side]
    r = ankle_rot.T @ (hip - ankle_pos)  # ankle -> hip, in the ankle frame
    c = float(np.linalg.norm(r))
    a, b = THIGH_M, SHANK_M
    c = min(c, a + b - 1e-9)
    cos_knee = (c * c - a * a - b * b) / (2.0 * a * b)
    knee = math.acos(max(-1.0, min(1.0, cos_knee)))
    alpha = math.asin(max(-1.0, min(1.0, a / c * math.sin(math.pi - knee))))
    ankle_roll = math.atan2(r[1], r[2])
    if ankle_roll > math.pi / 2:
        ankle_roll -= math.pi
    elif ankle_roll < -math.pi / 2:
        ankle_roll += math.pi
    ankle_pitch = -math.atan2(r[0], math.copysign(math.hypot(r[1], r[2]), r[2])) - alpha
    rot = pelvis_rot.T @ ankle_rot @ _rot_x(-ankle_roll) @ _rot_y(-ankle_pitch - knee)
    hip_yaw = math.atan2(-rot[0, 1], rot[1, 1])
    cz, sz = math.cos(hip_yaw), math.sin(hip_yaw)
    hip_roll = math.atan2(rot[2, 1], -rot[0, 1] * sz + rot[1, 1] * cz)
    hip_pitch = math.atan2(-rot[2, 0], rot[2, 2])
    return np.array([hip_yaw, hip_roll, hip_pitch, knee, ankle_pitch, ankle_roll])


def ankle_pose_for_sole(sole_xyz: np.ndarray, yaw_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """Ankle frame pose for a flat foot whose sole centre is at sole_xyz with the given yaw."""
    rot = rot_z(yaw_rad)
    return np.asarray(sole_xyz, dtype=float) - rot @ SOLE_IN_ANKLE_M, rot
