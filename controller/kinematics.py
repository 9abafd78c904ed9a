"""The walking tick's kinematics of the robot tree, compiled: what the stages read of the
model on every whole-body tick, in one call instead of pinocchio's forward passes.

Pinocchio stays the model: `KinematicTree.from_pinocchio` reads the joint tree, placements,
axes and inertias off the very `pin.Model` the `Robot` holds, and the tests hold every output
against pinocchio on random states (tests/test_kinematics.py). What this computes from (q, v)
in pinocchio's layout (free-flyer velocity in the base frame), world frame throughout:

- each joint's placement (rotation, origin), angular velocity and its origin's velocity;
- the CoM and its velocity;
- the placements of a few frames (the pelvis, the soles, the feet, the ankles);
- the two soles' 6 x nv Jacobians, world-aligned at the sole (linear; angular rows), as
  ``pin.getFrameJacobian(..., LOCAL_WORLD_ALIGNED)``;
- the CoM Jacobian (3 x nv), as ``pin.jacobianCenterOfMass``;
- each leg's part of the centroidal angular momentum about the CoM (x, y), as rows 3-4 of
  ``pin.computeCentroidalMap`` times that leg's six joint velocities.

Why: inside the 2 kHz walking loop pinocchio's forward kinematics, CoM, joint Jacobians and
centroidal map, and the SE3 objects read back from them, cost ~45-50 µs a tick (in-loop,
py-spy and timers, 2026-12-22) against a few µs of arithmetic; the call overhead and the
cold caches of five libraries' code were most of it. The sums run in another order than
pinocchio's, so results agree to rounding (1e-12), not bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from numba.extending import register_jitable

from controller.jit import compiled

# joint kinds of the kernel
FREE_FLYER, REV_X, REV_Y, REV_Z, REV_AXIS = 0, 1, 2, 3, 4

_KINDS = {
    "JointModelFreeFlyer": FREE_FLYER,
    "JointModelRX": REV_X,
    "JointModelRY": REV_Y,
    "JointModelRZ": REV_Z,
    "JointModelRevoluteUnaligned": REV_AXIS,
}


class KinematicTree:
    """The tree's constants, read off a pinocchio model, packed for the kernel.

    Per joint (0 the universe): parent, kind, unit axis (revolute), index in q and v,
    placement in the parent joint's frame, the body's mass, CoM (in the joint's frame) and
    rotational inertia about it, and which joints lie below it. Per hot frame (``frames``, by
    name; ``frame_index`` gives its row): parent joint and placement. ``soles``: the two sole
    frames (left, right) whose Jacobians are computed; ``legs``: each leg's first joint (a
    chain of six, whose angular momentum is computed).
    """

    def __init__(
        self,
        model: pin.Model,
        frames: dict[str, int],
        soles: tuple[str, str],
        legs: tuple[str, str],
    ) -> None:
        nj, nf = model.njoints, len(frames)
        parent = [model.parents[i] for i in range(nj)]
        kind = [-1] * nj
        axis = np.zeros((nj, 3))
        for i in range(1, nj):
            name = model.joints[i].shortname()
            if name not in _KINDS:
                raise ValueError(f"joint {model.names[i]!r} is a {name}: not supported here")
            kind[i] = _KINDS[name]
            if kind[i] == FREE_FLYER and i != 1:
                raise ValueError(f"free flyer {model.names[i]!r} is not the root joint")
            if kind[i] in (REV_X, REV_Y, REV_Z):
                axis[i, kind[i] - REV_X] = 1.0
            elif kind[i] == REV_AXIS:
                axis[i] = model.joints[i].extract().axis
        descendant = np.zeros((nj, nj), dtype=np.int64)
        for b in range(nj):
            j = b
            while True:
                descendant[j, b] = 1
                if j == 0:
                    break
                j = parent[j]
        leg_first = [model.getJointId(n) for n in legs]
        for first in leg_first:
            chain = [first + k for k in range(6)]
            below = set(np.flatnonzero(descendant[first]).tolist())
            if (
                any(parent[c] != c - 1 for c in chain[1:])
                or kind[first] == FREE_FLYER
                or below != set(chain)
            ):
                raise ValueError(
                    f"leg from joint {model.names[first]!r} is not a chain of six joints "
                    "with nothing below it"
                )
        # placements without a rotation (most of the MJCF's): the kernel skips the product
        identity = [
            int(np.array_equal(model.jointPlacements[i].rotation, np.eye(3))) for i in range(nj)
        ]
        self.frame_index = {n: k for k, n in enumerate(frames)}
        # whether joint i moves the left / right sole (the sole's joint is i or below it):
        # (nj, 2), not the whole (nj, nj) descendant table, which made the kernel's inputs
        # 11 kB instead of 2 kB
        sole_joint = [model.frames[frames[n]].parentJoint for n in soles]
        moves_sole = descendant[:, sole_joint]
        self.nj, self.nf, self.nv = nj, nf, model.nv
        fr = [model.frames[frames[n]] for n in frames]
        self.total_mass_kg = float(sum(model.inertias[i].mass for i in range(nj)))
        self.ints = np.concatenate(
            [
                [nj, nf, model.nv],
                parent,
                kind,
                [model.joints[i].idx_q for i in range(nj)],
                [model.joints[i].idx_v for i in range(nj)],
                [f.parentJoint for f in fr],
                [self.frame_index[n] for n in soles],
                leg_first,
                identity,
                moves_sole.ravel(),
            ]
        ).astype(np.int64)
        self.floats = np.concatenate(
            [
                axis.ravel(),
                np.ravel([model.jointPlacements[i].rotation for i in range(nj)]),
                np.ravel([model.jointPlacements[i].translation for i in range(nj)]),
                [model.inertias[i].mass for i in range(nj)],
                np.ravel([model.inertias[i].lever for i in range(nj)]),
                np.ravel([model.inertias[i].inertia for i in range(nj)]),
                np.ravel([f.placement.rotation for f in fr]),
                np.ravel([f.placement.translation for f in fr]),
                [self.total_mass_kg],
            ]
        ).astype(np.float64)


class TreeState:
    """The kernel's outputs: one flat array ``out``, overwritten by every call, and views of
    it by name (in the kernel's layout, `tree_kinematics`): joints' world rotation ``rot``
    (nj, 3, 3), origin ``pos``, angular velocity ``omega`` and origin velocity ``vel`` (nj,
    3), bodies' CoMs ``com_b``; ``com`` and ``vcom`` (3,); hot frames' homogeneous placements
    ``frames`` (nf, 4, 4); ``sole_jac`` (2, 6, nv) left and right; ``com_jac`` (3, nv);
    ``leg_momentum`` (2, 2): left and right leg's (x, y) [N m s]."""

    def __init__(self, tree: KinematicTree) -> None:
        nj, nf, nv = tree.nj, tree.nf, tree.nv
        # in the kernel's order (`tree_kinematics`)
        sizes = (9 * nj, 3 * nj, 3 * nj, 3 * nj, 3 * nj, 3, 3, 16 * nf, 12 * nv, 3 * nv, 4)
        self.out = np.zeros(sum(sizes) + 4 * nj)  # + the kernel's scratch (subtree sums)
        ends = np.cumsum((0, *sizes))
        self.com_offset = int(ends[5])  # where com (3) and then vcom (3) sit in ``out``
        self.frames_offset = int(ends[7])  # where the frames' (4, 4) placements begin
        part = [self.out[a:b] for a, b in zip(ends[:-1], ends[1:], strict=True)]
        self.rot = part[0].reshape(nj, 3, 3)
        self.pos = part[1].reshape(nj, 3)
        self.omega = part[2].reshape(nj, 3)
        self.vel = part[3].reshape(nj, 3)
        self.com_b = part[4].reshape(nj, 3)
        self.com = part[5]
        self.vcom = part[6]
        self.frames = part[7].reshape(nf, 4, 4)
        self.sole_jac = part[8].reshape(2, 6, nv)
        self.com_jac = part[9].reshape(3, nv)
        self.leg_momentum = part[10].reshape(2, 2)


@register_jitable
def _axis_world(rot: np.ndarray, axis: np.ndarray, i: int) -> tuple[float, float, float]:
    """Joint i's unit axis in world: its rotation times the axis in its own frame."""
    ax, ay, az = axis[i, 0], axis[i, 1], axis[i, 2]
    return (
        rot[i, 0, 0] * ax + rot[i, 0, 1] * ay + rot[i, 0, 2] * az,
        rot[i, 1, 0] * ax + rot[i, 1, 1] * ay + rot[i, 1, 2] * az,
        rot[i, 2, 0] * ax + rot[i, 2, 1] * ay + rot[i, 2, 2] * az,
    )


@register_jitable
def _rotation_columns(
    e0: float,
    e1: float,
    e2: float,
    i: int,
    col: int,
    pos: np.ndarray,
    sub_mass: np.ndarray,
    sub_mc: np.ndarray,
    total_mass: float,
    moves_sole: np.ndarray,
    frames: np.ndarray,
    soles: np.ndarray,
    com_jac: np.ndarray,
    sole_jac: np.ndarray,
) -> None:
    """Column ``col`` of the CoM's and the soles' Jacobians for a unit rotation about the
    world axis e through joint i's origin, which moves joint i's subtree (a revolute joint's
    column, and each of the free flyer's three angular ones)."""
    b0, b1, b2 = _cross(
        e0,
        e1,
        e2,
        sub_mc[i, 0] - sub_mass[i] * pos[i, 0],
        sub_mc[i, 1] - sub_mass[i] * pos[i, 1],
        sub_mc[i, 2] - sub_mass[i] * pos[i, 2],
    )
    com_jac[0, col] = b0 / total_mass
    com_jac[1, col] = b1 / total_mass
    com_jac[2, col] = b2 / total_mass
    for s in range(2):
        f = soles[s]
        if not moves_sole[i, s]:
            continue
        w0, w1, w2 = _cross(
            e0,
            e1,
            e2,
            frames[f, 0, 3] - pos[i, 0],
            frames[f, 1, 3] - pos[i, 1],
            frames[f, 2, 3] - pos[i, 2],
        )
        sole_jac[s, 0, col] = w0
        sole_jac[s, 1, col] = w1
        sole_jac[s, 2, col] = w2
        sole_jac[s, 3, col] = e0
        sole_jac[s, 4, col] = e1
        sole_jac[s, 5, col] = e2


@register_jitable
def _cross(
    a0: float, a1: float, a2: float, b0: float, b1: float, b2: float
) -> tuple[float, float, float]:
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@register_jitable
def _kinematics(
    q: np.ndarray,
    v: np.ndarray,
    parent: np.ndarray,
    kind: np.ndarray,
    axis: np.ndarray,
    idx_q: np.ndarray,
    idx_v: np.ndarray,
    placement_rot: np.ndarray,
    placement_pos: np.ndarray,
    mass: np.ndarray,
    lever: np.ndarray,
    inertia: np.ndarray,
    moves_sole: np.ndarray,
    frame_joint: np.ndarray,
    frame_rot: np.ndarray,
    frame_pos: np.ndarray,
    soles: np.ndarray,
    leg_first: np.ndarray,
    identity: np.ndarray,
    total_mass: float,
    rot: np.ndarray,
    pos: np.ndarray,
    omega: np.ndarray,
    vel: np.ndarray,
    com_b: np.ndarray,
    com: np.ndarray,
    vcom: np.ndarray,
    frames: np.ndarray,
    sole_jac: np.ndarray,
    com_jac: np.ndarray,
    leg_momentum: np.ndarray,
    sub_mass: np.ndarray,
    sub_mc: np.ndarray,
) -> None:
    """Everything :class:`TreeState` holds, from pinocchio's (q, v), written into the output
    arrays. ``soles``: the hot-frame indices of the left and right sole; ``leg_first``: the
    first joint of the left and right leg (a chain of six joints with nothing below, checked
    by `KinematicTree`); ``identity``: 1 where a joint's placement has no rotation."""
    nj = parent.shape[0]
    nv = v.shape[0]
    for k in range(3):
        com[k] = 0.0
        vcom[k] = 0.0
    # joint 0, the universe: identity, at rest
    for r in range(3):
        for c in range(3):
            rot[0, r, c] = 1.0 if r == c else 0.0
        pos[0, r] = 0.0
        omega[0, r] = 0.0
        vel[0, r] = 0.0
    for i in range(1, nj):
        p = parent[i]
        # the placement in the parent: M_parent * M_placement
        for r in range(3):
            for c in range(3):
                if identity[i]:
                    rot[i, r, c] = rot[p, r, c]
                else:
                    s = 0.0
                    for k in range(3):
                        s += rot[p, r, k] * placement_rot[i, k, c]
                    rot[i, r, c] = s
            pos[i, r] = (
                pos[p, r]
                + rot[p, r, 0] * placement_pos[i, 0]
                + rot[p, r, 1] * placement_pos[i, 1]
                + rot[p, r, 2] * placement_pos[i, 2]
            )
        if kind[i] == FREE_FLYER:  # the free flyer: (x, y, z, quaternion x y z w); v in its frame
            iq, iv = idx_q[i], idx_v[i]
            x, y, z, w = q[iq + 3], q[iq + 4], q[iq + 5], q[iq + 6]
            tx, ty, tz = 2.0 * x, 2.0 * y, 2.0 * z
            twx, twy, twz = tx * w, ty * w, tz * w
            txx, txy, txz = tx * x, ty * x, tz * x
            tyy, tyz, tzz = ty * y, tz * y, tz * z
            m00, m01, m02 = 1.0 - (tyy + tzz), txy - twz, txz + twy
            m10, m11, m12 = txy + twz, 1.0 - (txx + tzz), tyz - twx
            m20, m21, m22 = txz - twy, tyz + twx, 1.0 - (txx + tyy)
            px, py, pz = q[iq], q[iq + 1], q[iq + 2]
            for r in range(3):
                a0, a1, a2 = rot[i, r, 0], rot[i, r, 1], rot[i, r, 2]
                pos[i, r] += a0 * px + a1 * py + a2 * pz
                rot[i, r, 0] = a0 * m00 + a1 * m10 + a2 * m20
                rot[i, r, 1] = a0 * m01 + a1 * m11 + a2 * m21
                rot[i, r, 2] = a0 * m02 + a1 * m12 + a2 * m22
            for r in range(3):
                vel[i, r] = (
                    vel[p, r]
                    + rot[i, r, 0] * v[iv]
                    + rot[i, r, 1] * v[iv + 1]
                    + rot[i, r, 2] * v[iv + 2]
                )
                omega[i, r] = (
                    omega[p, r]
                    + rot[i, r, 0] * v[iv + 3]
                    + rot[i, r, 1] * v[iv + 4]
                    + rot[i, r, 2] * v[iv + 5]
                )
        else:  # revolute about a unit axis of the joint frame
            angle = q[idx_q[i]]
            ca, sa = math.cos(angle), math.sin(angle)
            ax, ay, az = axis[i, 0], axis[i, 1], axis[i, 2]
            if kind[i] == REV_X:
                j00, j01, j02, j10, j11, j12, j20, j21, j22 = (
                    1.0,
                    0.0,
                    0.0,
                    0.0,
                    ca,
                    -sa,
                    0.0,
                    sa,
                    ca,
                )
            elif kind[i] == REV_Y:
                j00, j01, j02, j10, j11, j12, j20, j21, j22 = (
                    ca,
                    0.0,
                    sa,
                    0.0,
                    1.0,
                    0.0,
                    -sa,
                    0.0,
                    ca,
                )
            elif kind[i] == REV_Z:
                j00, j01, j02, j10, j11, j12, j20, j21, j22 = (
                    ca,
                    -sa,
                    0.0,
                    sa,
                    ca,
                    0.0,
                    0.0,
                    0.0,
                    1.0,
                )
            else:  # Rodrigues
                cc = 1.0 - ca
                j00, j01, j02 = ca + cc * ax * ax, cc * ax * ay - sa * az, cc * ax * az + sa * ay
                j10, j11, j12 = cc * ax * ay + sa * az, ca + cc * ay * ay, cc * ay * az - sa * ax
                j20, j21, j22 = cc * ax * az - sa * ay, cc * ay * az + sa * ax, ca + cc * az * az
            qd = v[idx_v[i]]
            for r in range(3):
                a0, a1, a2 = rot[i, r, 0], rot[i, r, 1], rot[i, r, 2]
                # the axis in world (the joint's own rotation leaves it where it is)
                aw = a0 * ax + a1 * ay + a2 * az
                rot[i, r, 0] = a0 * j00 + a1 * j10 + a2 * j20
                rot[i, r, 1] = a0 * j01 + a1 * j11 + a2 * j21
                rot[i, r, 2] = a0 * j02 + a1 * j12 + a2 * j22
                omega[i, r] = omega[p, r] + aw * qd
            dx, dy, dz = pos[i, 0] - pos[p, 0], pos[i, 1] - pos[p, 1], pos[i, 2] - pos[p, 2]
            c0, c1, c2 = _cross(omega[p, 0], omega[p, 1], omega[p, 2], dx, dy, dz)
            vel[i, 0] = vel[p, 0] + c0
            vel[i, 1] = vel[p, 1] + c1
            vel[i, 2] = vel[p, 2] + c2
        # the body's CoM and its velocity
        lx, ly, lz = lever[i, 0], lever[i, 1], lever[i, 2]
        for r in range(3):
            com_b[i, r] = pos[i, r] + rot[i, r, 0] * lx + rot[i, r, 1] * ly + rot[i, r, 2] * lz
        dx, dy, dz = com_b[i, 0] - pos[i, 0], com_b[i, 1] - pos[i, 1], com_b[i, 2] - pos[i, 2]
        c0, c1, c2 = _cross(omega[i, 0], omega[i, 1], omega[i, 2], dx, dy, dz)
        m = mass[i]
        com[0] += m * com_b[i, 0]
        com[1] += m * com_b[i, 1]
        com[2] += m * com_b[i, 2]
        vcom[0] += m * (vel[i, 0] + c0)
        vcom[1] += m * (vel[i, 1] + c1)
        vcom[2] += m * (vel[i, 2] + c2)
    for k in range(3):
        com[k] /= total_mass
        vcom[k] /= total_mass
    # hot frames
    for f in range(frame_joint.shape[0]):
        j = frame_joint[f]
        for r in range(3):
            for c in range(3):
                frames[f, r, c] = (
                    rot[j, r, 0] * frame_rot[f, 0, c]
                    + rot[j, r, 1] * frame_rot[f, 1, c]
                    + rot[j, r, 2] * frame_rot[f, 2, c]
                )
            frames[f, r, 3] = (
                pos[j, r]
                + rot[j, r, 0] * frame_pos[f, 0]
                + rot[j, r, 1] * frame_pos[f, 1]
                + rot[j, r, 2] * frame_pos[f, 2]
            )
            frames[f, 3, r] = 0.0
        frames[f, 3, 3] = 1.0
    # subtree masses and mass-weighted CoMs (children after parents: sum backwards)
    for i in range(nj):
        sub_mass[i] = mass[i]
        for r in range(3):
            sub_mc[i, r] = mass[i] * com_b[i, r] if i > 0 else 0.0
    for i in range(nj - 1, 0, -1):
        p = parent[i]
        sub_mass[p] += sub_mass[i]
        for r in range(3):
            sub_mc[p, r] += sub_mc[i, r]
    # Jacobians: the CoM's (3 x nv) and the soles' (6 x nv, world-aligned at the sole)
    for s in range(2):
        for r in range(6):
            for c in range(nv):
                sole_jac[s, r, c] = 0.0
    for i in range(1, nj):
        iv = idx_v[i]
        if kind[i] == FREE_FLYER:
            for c in range(3):
                # the base's translation along its axis c moves every body with it
                for r in range(3):
                    com_jac[r, iv + c] = rot[i, r, c] * sub_mass[i] / total_mass
                for s in range(2):
                    if moves_sole[i, s]:
                        for r in range(3):
                            sole_jac[s, r, iv + c] = rot[i, r, c]
                # and its rotation about that axis
                _rotation_columns(
                    rot[i, 0, c], rot[i, 1, c], rot[i, 2, c], i, iv + 3 + c, pos, sub_mass,
                    sub_mc, total_mass, moves_sole, frames, soles, com_jac,
                    sole_jac,
                )  # fmt: skip
        else:
            e0, e1, e2 = _axis_world(rot, axis, i)
            _rotation_columns(
                e0, e1, e2, i, iv, pos, sub_mass, sub_mc, total_mass, moves_sole,
                frames, soles, com_jac, sole_jac,
            )  # fmt: skip
    # each leg's angular momentum about the CoM from its own joints' velocities:
    # sum over the leg's joints j and the bodies b below them of
    # qd_j (I_b,world a_j + m_b (c_b - c) x (a_j x (c_b - p_j)))
    for s in range(2):
        lmx = 0.0
        lmy = 0.0
        for j in range(leg_first[s], leg_first[s] + 6):
            e0, e1, e2 = _axis_world(rot, axis, j)
            qd = v[idx_v[j]]
            hx = 0.0
            hy = 0.0
            for b in range(j, leg_first[s] + 6):  # the bodies below j: the rest of the leg
                # I_world a = R I (R^T a)
                t0 = rot[b, 0, 0] * e0 + rot[b, 1, 0] * e1 + rot[b, 2, 0] * e2
                t1 = rot[b, 0, 1] * e0 + rot[b, 1, 1] * e1 + rot[b, 2, 1] * e2
                t2 = rot[b, 0, 2] * e0 + rot[b, 1, 2] * e1 + rot[b, 2, 2] * e2
                u0 = inertia[b, 0, 0] * t0 + inertia[b, 0, 1] * t1 + inertia[b, 0, 2] * t2
                u1 = inertia[b, 1, 0] * t0 + inertia[b, 1, 1] * t1 + inertia[b, 1, 2] * t2
                u2 = inertia[b, 2, 0] * t0 + inertia[b, 2, 1] * t1 + inertia[b, 2, 2] * t2
                iw0 = rot[b, 0, 0] * u0 + rot[b, 0, 1] * u1 + rot[b, 0, 2] * u2
                iw1 = rot[b, 1, 0] * u0 + rot[b, 1, 1] * u1 + rot[b, 1, 2] * u2
                vb0, vb1, vb2 = _cross(
                    e0,
                    e1,
                    e2,
                    com_b[b, 0] - pos[j, 0],
                    com_b[b, 1] - pos[j, 1],
                    com_b[b, 2] - pos[j, 2],
                )
                h0, h1, _ = _cross(
                    com_b[b, 0] - com[0],
                    com_b[b, 1] - com[1],
                    com_b[b, 2] - com[2],
                    vb0,
                    vb1,
                    vb2,
                )
                hx += iw0 + mass[b] * h0
                hy += iw1 + mass[b] * h1
            lmx += hx * qd
            lmy += hy * qd
        leg_momentum[s, 0] = lmx
        leg_momentum[s, 1] = lmy


def tree_kinematics(
    q: np.ndarray, v: np.ndarray, ints: np.ndarray, floats: np.ndarray, out: np.ndarray
) -> None:
    """:func:`_kinematics` on the packed arrays of :class:`KinematicTree` (``ints``,
    ``floats``) and :class:`TreeState` (``out``): the reference of
    :data:`tree_kinematics_compiled`. Five arguments, not 32: numba unboxes each array of a
    call (~0.1 µs), which was half the kernel's cost."""
    nj, nf, nv = ints[0], ints[1], ints[2]
    o = 3
    parent = ints[o : o + nj]
    o += nj
    kind = ints[o : o + nj]
    o += nj
    idx_q = ints[o : o + nj]
    o += nj
    idx_v = ints[o : o + nj]
    o += nj
    frame_joint = ints[o : o + nf]
    o += nf
    soles = ints[o : o + 2]
    o += 2
    leg_first = ints[o : o + 2]
    o += 2
    identity = ints[o : o + nj]
    o += nj
    moves_sole = ints[o : o + 2 * nj].reshape((nj, 2))
    o = 0
    axis = floats[o : o + 3 * nj].reshape((nj, 3))
    o += 3 * nj
    placement_rot = floats[o : o + 9 * nj].reshape((nj, 3, 3))
    o += 9 * nj
    placement_pos = floats[o : o + 3 * nj].reshape((nj, 3))
    o += 3 * nj
    mass = floats[o : o + nj]
    o += nj
    lever = floats[o : o + 3 * nj].reshape((nj, 3))
    o += 3 * nj
    inertia = floats[o : o + 9 * nj].reshape((nj, 3, 3))
    o += 9 * nj
    frame_rot = floats[o : o + 9 * nf].reshape((nf, 3, 3))
    o += 9 * nf
    frame_pos = floats[o : o + 3 * nf].reshape((nf, 3))
    o += 3 * nf
    total_mass = floats[o]
    o = 0
    rot = out[o : o + 9 * nj].reshape((nj, 3, 3))
    o += 9 * nj
    pos = out[o : o + 3 * nj].reshape((nj, 3))
    o += 3 * nj
    omega = out[o : o + 3 * nj].reshape((nj, 3))
    o += 3 * nj
    vel = out[o : o + 3 * nj].reshape((nj, 3))
    o += 3 * nj
    com_b = out[o : o + 3 * nj].reshape((nj, 3))
    o += 3 * nj
    com = out[o : o + 3]
    o += 3
    vcom = out[o : o + 3]
    o += 3
    frames = out[o : o + 16 * nf].reshape((nf, 4, 4))
    o += 16 * nf
    sole_jac = out[o : o + 12 * nv].reshape((2, 6, nv))
    o += 12 * nv
    com_jac = out[o : o + 3 * nv].reshape((3, nv))
    o += 3 * nv
    leg_momentum = out[o : o + 4].reshape((2, 2))
    o += 4
    sub_mass = out[o : o + nj]
    o += nj
    sub_mc = out[o : o + 3 * nj].reshape((nj, 3))
    _kinematics(
        q,
        v,
        parent,
        kind,
        axis,
        idx_q,
        idx_v,
        placement_rot,
        placement_pos,
        mass,
        lever,
        inertia,
        moves_sole,
        frame_joint,
        frame_rot,
        frame_pos,
        soles,
        leg_first,
        identity,
        total_mass,
        rot,
        pos,
        omega,
        vel,
        com_b,
        com,
        vcom,
        frames,
        sole_jac,
        com_jac,
        leg_momentum,
        sub_mass,
        sub_mc,
    )


tree_kinematics_compiled = compiled(tree_kinematics)
