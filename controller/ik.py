"""Analytic 6-DOF leg inverse kinematics for TOCABI's legs.

Hip yaw (z), roll (x) and pitch (y) intersect at the hip point; knee (y); ankle pitch (y) and
roll (x) intersect at the ankle point. Thigh and shank are both 0.35 m (read from the model).
The closed form is the classic one for this joint order (Kajita et al., *Introduction to
Humanoid Robotics*, the `IK_leg` of the HRP family), in plain floats, compiled (controller/jit.py):
~0.6 µs per leg, exact to rounding on reachable targets; an unreachable target is clamped to
the straight leg.
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np

from controller.assets import HIP_IN_PELVIS_M, SHANK_M, SOLE_IN_ANKLE_M, THIGH_M
from controller.jit import compiled, on_warm_up

# Hip point in the pelvis frame, per side; sole centre (on the ground) in the ankle frame; the
# thigh and shank: all read from the model (controller/assets.py; the ankle is 0.1585 m above
# the sole, the legs 0.35 + 0.35 m). Plain floats: the hot path reads them every tick.
_HIP_OFFSET_TUPLE = HIP_IN_PELVIS_M
_SOLE_TUPLE = SOLE_IN_ANKLE_M


Vec3 = tuple[float, float, float]
Rot3 = tuple[Vec3, Vec3, Vec3]  # rows


def leg_ik(
    side: str,
    pelvis_pos: np.ndarray,
    pelvis_rot: np.ndarray,
    ankle_pos: np.ndarray,
    ankle_rot: np.ndarray,
) -> np.ndarray:
    """Joint angles (hip yaw, roll, pitch, knee, ankle pitch, roll) [rad] for one leg.

    pelvis_pos/rot: pelvis frame in world; ankle_pos/rot: the ankle frame (= foot frame) in
    world. Returns (6,). The array front end of :func:`leg_ik_floats`.
    """
    angles = leg_ik_floats(
        side,
        cast(Vec3, tuple(pelvis_pos.tolist())),
        cast(Rot3, tuple(map(tuple, pelvis_rot.tolist()))),
        cast(Vec3, tuple(ankle_pos.tolist())),
        cast(Rot3, tuple(map(tuple, ankle_rot.tolist()))),
    )
    return np.array(list(angles))


def leg_ik_floats(
    side: str, pelvis_pos: Vec3, pelvis_rot: Rot3, ankle_pos: Vec3, ankle_rot: Rot3
) -> tuple[float, float, float, float, float, float]:
    """:func:`leg_ik` on plain floats (positions as 3-tuples, rotations as row tuples).

    The walking loop calls this 2-4 times per whole-body tick: compiled
    (:func:`leg_ik_closed_form`, ~0.6 µs instead of ~4 µs in Python).
    """
    return leg_ik_compiled(
        _HIP_OFFSET_TUPLE[side], THIGH_M, SHANK_M, pelvis_pos, pelvis_rot, ankle_pos, ankle_rot
    )


def leg_ik_closed_form(
    hip_offset: Vec3,
    thigh_m: float,
    shank_m: float,
    pelvis_pos: Vec3,
    pelvis_rot: Rot3,
    ankle_pos: Vec3,
    ankle_rot: Rot3,
) -> tuple[float, float, float, float, float, float]:
    """The closed form (the Python reference of :data:`leg_ik_compiled`): the hip point at
    ``hip_offset`` in the pelvis frame, the legs' lengths passed in (a compiled kernel
    freezes globals into its cache, and these are read from the model)."""
    (p00, p01, p02), (p10, p11, p12), (p20, p21, p22) = pelvis_rot
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = ankle_rot
    px, py, pz = pelvis_pos
    ox, oy, oz = hip_offset
    ax, ay, az = ankle_pos
    dx = px + p00 * ox + p01 * oy + p02 * oz - ax
    dy = py + p10 * ox + p11 * oy + p12 * oz - ay
    dz = pz + p20 * ox + p21 * oy + p22 * oz - az
    # r = ankle_rotᵀ (hip − ankle): the hip seen from the ankle frame.
    r0 = a00 * dx + a10 * dy + a20 * dz
    r1 = a01 * dx + a11 * dy + a21 * dz
    r2 = a02 * dx + a12 * dy + a22 * dz
    a, b = thigh_m, shank_m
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
    # Rows i of m = pelvis_rotᵀ · ankle_rot (row i uses column i of pelvis_rot), then
    # n = m · Rx(−roll) (columns 1, 2) and rot = n · Ry(θ) (columns 0, 2).
    m01 = p00 * a01 + p10 * a11 + p20 * a21
    m02 = p00 * a02 + p10 * a12 + p20 * a22
    m11 = p01 * a01 + p11 * a11 + p21 * a21
    m12 = p01 * a02 + p11 * a12 + p21 * a22
    m20 = p02 * a00 + p12 * a10 + p22 * a20
    m21 = p02 * a01 + p12 * a11 + p22 * a21
    m22 = p02 * a02 + p12 * a12 + p22 * a22
    rot01 = m01 * cr + m02 * sr
    rot11 = m11 * cr + m12 * sr
    rot21 = m21 * cr + m22 * sr
    n22 = -m21 * sr + m22 * cr
    rot20 = m20 * cp - n22 * sp
    rot22 = m20 * sp + n22 * cp
    hip_yaw = math.atan2(-rot01, rot11)
    cz, sz = math.cos(hip_yaw), math.sin(hip_yaw)
    hip_roll = math.atan2(rot21, -rot01 * sz + rot11 * cz)
    hip_pitch = math.atan2(-rot20, rot22)
    return (hip_yaw, hip_roll, hip_pitch, knee, ankle_pitch, ankle_roll)


leg_ik_compiled = compiled(leg_ik_closed_form)


def ankle_pose_for_sole(
    sole_xyz: np.ndarray | tuple[float, float, float], yaw_rad: float
) -> tuple[np.ndarray, np.ndarray]:
    """Ankle frame pose for a flat foot whose sole centre is at sole_xyz with the given yaw:
    the array front end of :func:`ankle_pose_for_sole_floats`."""
    x, y, z = (float(v) for v in sole_xyz)
    pos, rot = ankle_pose_for_sole_floats(x, y, z, yaw_rad)
    return np.array(pos), np.array(rot)


def ankle_pose_for_sole_floats(
    x_m: float, y_m: float, z_m: float, yaw_rad: float
) -> tuple[Vec3, Rot3]:
    """Ankle pose for a flat foot, sole centre at (x, y, z) [m], yaw [rad]: (position,
    rotation rows)."""
    return ankle_pose_flat(x_m, y_m, z_m, yaw_rad, _SOLE_TUPLE)


def ankle_pose_flat(
    x_m: float, y_m: float, z_m: float, yaw_rad: float, sole_in_ankle: Vec3
) -> tuple[Vec3, Rot3]:
    """:func:`ankle_pose_for_sole_floats` with the sole centre in the ankle frame passed in
    (the reference of :data:`ankle_pose_compiled`)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    ox, oy, oz = sole_in_ankle
    return (
        (x_m - (c * ox - s * oy), y_m - (s * ox + c * oy), z_m - oz),
        ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0)),
    )


ankle_pose_compiled = compiled(ankle_pose_flat)


def rot_z_rows(a: float) -> Rot3:
    """Rotation about z as row tuples (for :func:`leg_ik_floats`)."""
    c, s = math.cos(a), math.sin(a)
    return ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))


@on_warm_up
def _warm_up() -> None:
    pos, rot = ankle_pose_for_sole_floats(0.0, 0.1, 0.0, 0.0)
    leg_ik_floats("l", (0.0, 0.0, 0.9), rot_z_rows(0.0), pos, rot)
