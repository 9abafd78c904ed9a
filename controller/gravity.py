"""Contact-consistent gravity compensation for a floating-base robot standing on its feet.

Joint torques alone cannot hold the floating base: the weight goes through the contacts. We
find the foot wrenches λ closest to a nominal load split that balance the base rows of the
gravity vector exactly, then τ = g_joints − J_c,jointsᵀ λ. With one foot in contact λ is
unique; with two, the split α (from the ZMP reference, ramped over the weight transfer)
chooses among the solutions.
"""

from __future__ import annotations

import numpy as np

from controller.lipm import GRAVITY_MPS2
from controller.robot import Robot


def contact_gravity_torque(
    robot: Robot, load_left: float, contact_left: bool, contact_right: bool
) -> np.ndarray:
    """Gravity-compensating joint torques (33,) [N m] on the robot's last updated state
    (`Robot.update`).

    load_left ∈ [0, 1] is the nominal share of the weight on the left foot; a foot not in
    contact carries nothing whatever the share says.
    """
    # From the robot's compiled kinematics (`Robot.kin`): the generalized gravity is
    # m g J_com,z (the potential energy's gradient; pinocchio's RNEA gravity to 1e-14), the
    # soles' Jacobians rows 0 (left) and 1 (right) of its sole_jac.
    kin = robot.kin
    weight = robot.mass_kg * GRAVITY_MPS2
    g = weight * kin.com_jac[2]
    soles = []
    shares = []
    if contact_left:
        soles.append(0)
        shares.append(load_left if contact_right else 1.0)
    if contact_right:
        soles.append(1)
        shares.append(1.0 - load_left if contact_left else 1.0)
    if not soles:
        return g[6:].copy()
    jac = np.vstack([kin.sole_jac[s] for s in soles])  # (6k, 39)
    lam_nom = np.zeros(jac.shape[0])
    for i, share in enumerate(shares):
        lam_nom[6 * i + 2] = share * weight
    a = jac[:, :6].T  # (6, 6k): base rows of Jcᵀ
    residual = g[:6] - a @ lam_nom
    lam = lam_nom + a.T @ np.linalg.solve(a @ a.T, residual)
    return g[6:] - jac[:, 6:].T @ lam


def contact_wrench_torque(
    robot: Robot, frames: list[str], wrenches_world: list[np.ndarray]
) -> np.ndarray:
    """Joint torques (33,) that hold gravity while the feet push with the given wrenches.

    Each wrench (fx, fy, fz, mx, my, mz) acts on the robot at a sole frame's origin, in world
    axes. Unlike :func:`contact_gravity_torque` the base rows are *not* balanced: wrenches with
    the CoP away from the CoM and horizontal forces m ω² (c − p) are the LIPM's feed-forward,
    so the body accelerates as planned instead of waiting for a position error to push it.
    """
    # Σ Jᵀ w over the whole 39-vector, sliced once: ndarray.dot on contiguous operands is
    # ~1 µs, a matmul on the strided joint columns ~2.5 µs (every whole-body tick).
    jtw = None
    for frame, wrench in zip(frames, wrenches_world, strict=True):
        term = np.asarray(wrench, dtype=float).dot(robot.frame_jacobian(frame))
        jtw = term if jtw is None else jtw + term
    tau = robot.gravity_joints()
    return tau if jtw is None else tau - jtw[6:]


def foot_wrench(
    force_world: tuple[float, float, float] | np.ndarray,
    cop_minus_origin_xy: tuple[float, float] | np.ndarray,
) -> np.ndarray:
    """Wrench at a sole frame origin (on the ground) of a force applied at the CoP."""
    rx, ry = float(cop_minus_origin_xy[0]), float(cop_minus_origin_xy[1])
    fx, fy, fz = float(force_world[0]), float(force_world[1]), float(force_world[2])
    return np.array((fx, fy, fz, ry * fz, -rx * fz, rx * fy - ry * fx))
