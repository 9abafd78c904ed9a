"""TOCABI in pinocchio, built from the very MJCF file that MuJoCo simulates.

One description, two engines: masses, CoMs, axes and armature come from ``models/tocabi.xml``
so kinematics and gravity agree with the simulation to rounding error (tests pin 1e-8).
Pinocchio's quaternion is (x, y, z, w) and its free-flyer velocity is in the base frame; the
conversions from the MuJoCo layout of :mod:`controller.types` live here and nowhere else.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin

from controller.assets import ROBOT_XML
from controller.jit import compiled, entry_point, on_warm_up
from controller.kinematics import KinematicTree, TreeState, tree_kinematics_compiled
from controller.lipm import GRAVITY_MPS2

LEG_JOINTS = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
SIDES = ("l", "r")


class Robot:
    """Kinematics and dynamics queries on the measured state.

    Call :meth:`update` once per control tick with the MuJoCo-layout state. It runs the
    compiled tree kinematics (controller/kinematics.py) into :attr:`kin`, which the walking
    tick reads: the hot frames' placements, the soles' and the CoM's Jacobians, the legs'
    angular momentum, the CoM and its velocity. The pinocchio queries below (frame_pose,
    frame_jacobian, gravity, ...) bring pinocchio's data up to the same state on their first
    call after an update (its forward kinematics, CoM and joint Jacobians, once), so they
    answer as before; the tick no longer needs them.
    """

    def __init__(self, model_path: Path | str = ROBOT_XML) -> None:
        self.model = pin.buildModelFromMJCF(str(model_path))
        self._data = self.model.createData()
        self.mass_kg = float(sum(inertia.mass for inertia in self.model.inertias))
        self.joint_names = [self.model.names[i] for i in range(2, self.model.njoints)]
        self.n_joints = len(self.joint_names)
        self.frame_ids = {
            name: self.model.getFrameId(name)
            for name in ("pelvis", "l_sole_site", "r_sole_site", "l_foot", "r_foot")
        }
        for side in SIDES:
            self.frame_ids[f"{side}_ankle"] = self.model.getFrameId(f"{side}_ankle_roll_link")
        self.q = pin.neutral(self.model)
        self.v = np.zeros(self.model.nv)
        # The compiled kinematics: the frames above by row (`frame_row`), the soles' Jacobians
        # left then right, the legs' momentum from their first joints (hip yaw).
        self._tree = KinematicTree(
            self.model,
            self.frame_ids,
            ("l_sole_site", "r_sole_site"),
            ("l_hip_yaw", "r_hip_yaw"),
        )
        self.frame_row = dict(self._tree.frame_index)
        self.kin = TreeState(self._tree)
        tree_kinematics_compiled(self.q, self.v, self._tree.ints, self._tree.floats, self.kin.out)
        # Where tick_floats reads kin.out: com (and vcom), the frames, the three frame rows.
        rows = self.frame_row
        self._at = np.array(
            (
                self.kin.com_offset,
                self.kin.frames_offset,
                rows["pelvis"],
                rows["l_sole_site"],
                rows["r_sole_site"],
            ),
            dtype=np.int64,
        )
        self._tick_buf = np.zeros(TICK_FLOATS)
        # The TICK_FLOATS of the last update as Python floats, made on first read (the quiet
        # tick's compiled estimate reads the buffer itself).
        self._tick_list: list[float] | None = None
        # `update`'s kernel as machine code for its argument types, compiled (or loaded) now,
        # not in the first tick: the state in any layout ('A': strided views are read right),
        # the rest the robot's own arrays. (numba's dispatch typed the nine arguments on
        # every call, ~0.5-1 µs of a tick.)
        nq, nv = self.model.nq, self.model.nv
        self._update_kernel = entry_point(
            robot_update_compiled,
            np.zeros((nq, 2))[:, 0],
            np.zeros((nv, 2))[:, 0],
            self.q,
            self.v,
            self._tree.ints,
            self._tree.floats,
            self.kin.out,
            self._at,
            self._tick_buf,
        )
        self._pin_stale = True  # pinocchio's data is not on the last update's state yet

    @property
    def data(self) -> pin.Data:
        """Pinocchio's data, on the last updated state (forward kinematics, CoM and joint
        Jacobians computed; frames placed when asked for, as before)."""
        self._sync()
        return self._data

    def _sync(self) -> None:
        if self._pin_stale:
            model, data = self.model, self._data
            pin.forwardKinematics(model, data, self.q, self.v)
            pin.centerOfMass(model, data, pin.KinematicLevel.VELOCITY, False)
            pin.computeJointJacobians(model, data)
            self._pin_stale = False

    def joint_index(self, name: str) -> int:
        """Index of a joint in the 33-joint vector."""
        return self.joint_names.index(name)

    @staticmethod
    def to_pinocchio(qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo layout -> pinocchio layout (quaternion order, base velocity frame), as new
        arrays (:func:`to_pinocchio` is the Python reference)."""
        q, v = np.empty(len(qpos)), np.empty(len(qvel))
        to_pinocchio_into_compiled(
            np.asarray(qpos, dtype=np.float64), np.asarray(qvel, dtype=np.float64), q, v
        )
        return q, v

    @property
    def tick_buffer(self) -> np.ndarray:
        """The array :attr:`tick_floats` is read from (TICK_FLOATS), rewritten in place by
        every :meth:`update`: for kernels of the same tick only (read, never write it)."""
        return self._tick_buf

    def update(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """The state, converted into :attr:`q` / :attr:`v` (pinocchio's layout) in place by
        the compiled :func:`to_pinocchio_into`, and the compiled kinematics on it into
        :attr:`kin` (~5 µs; pinocchio's forward kinematics, CoM, joint Jacobians and
        centroidal map, with the SE3 objects read back, cost ~45 µs a tick inside the 2 kHz
        walking loop). ``q`` / ``v`` and ``kin``'s arrays are the robot's own, overwritten
        by every update: whoever keeps them copies them.
        """
        tree = self._tree
        out = self.kin.out
        self._update_kernel(
            qpos, qvel, self.q, self.v, tree.ints, tree.floats, out, self._at, self._tick_buf
        )
        self._tick_list = None
        self._pin_stale = True

    @property
    def update_arrays(self) -> tuple[np.ndarray, ...]:
        """The arrays :func:`robot_update` takes after the state (q, v, the tree, the
        kinematics' outputs, where the tick floats are read, the tick buffer), for a compiled
        caller that does :meth:`update`'s work itself and then calls :meth:`updated`."""
        tree = self._tree
        return (self.q, self.v, tree.ints, tree.floats, self.kin.out, self._at, self._tick_buf)

    def updated(self) -> None:
        """Say that :func:`robot_update` was run on :attr:`update_arrays` (as :meth:`update`
        runs it): what is read from them is made again on its next read."""
        self._tick_list = None
        self._pin_stale = True

    @property
    def tick_floats(self) -> list[float]:
        """The :data:`TICK_FLOATS` of the last update as Python floats (one tolist an
        update, on first read)."""
        f = self._tick_list
        if f is None:
            f = self._tick_list = self._tick_buf.tolist()
        return f

    @property
    def com_xyz(self) -> list[float]:
        """CoM after :meth:`update`, world xyz [m], as floats."""
        return self.tick_floats[TICK_COM : TICK_COM + 3]

    @property
    def vcom_xyz(self) -> list[float]:
        """CoM velocity after :meth:`update`, world xyz [m/s], as floats."""
        return self.tick_floats[TICK_VCOM : TICK_VCOM + 3]

    def com(self) -> np.ndarray:
        """CoM position [m] in world (3,), after :meth:`update`."""
        return np.array(self.data.com[0])

    def com_velocity(self) -> np.ndarray:
        """CoM velocity [m/s] in world (3,), after :meth:`update`."""
        return np.array(self.data.vcom[0])

    def leg_angular_momentum_xy(self, side: str) -> tuple[float, float]:
        """The part of the centroidal angular momentum about the CoM that one leg's joint
        velocities make, world x and y [N m s], after :meth:`update` (~3 µs)."""
        ag = pin.computeCentroidalMap(self.model, self.data, self.q)  # the pinocchio reference
        lo = 6 if side == "l" else 12  # the leg's six joints in pinocchio's velocity vector
        # The 2x6 product in plain floats: numpy's slices and matmul on that cold code cost
        # ~2.5-3.8 µs a 2 kHz SSP tick (in-loop A/B); summed in order, not numpy's, so the
        # last bit differs now and then (tests/test_compiled_kernels.py).
        return leg_momentum_xy_compiled(ag, self.v, lo)

    def frame_pose(self, name: str) -> pin.SE3:
        """Placement of a frame in world, after :meth:`update`: placed now from its joint's
        (the same product ``updateFramePlacements`` forms). ~0.25 µs; reading a placement
        back from ``data.oMf`` costs ~0.7 µs and placing all 80 frames ~0.7 µs more."""
        return pin.updateFramePlacement(self.model, self.data, self.frame_ids[name])

    def gravity(self) -> np.ndarray:
        """Generalized gravity (39,) on the last updated configuration [N, N m]."""
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, self.q))

    def gravity_joints(self) -> np.ndarray:
        """Gravity torques of the 33 joints [N m], after :meth:`update`: the joint part of
        m g·J_com,z (equal to :meth:`gravity`'s joint rows to rounding), from the joint
        Jacobians the update already holds — ~2 µs instead of an RNEA pass's ~5 µs."""
        jcom = pin.jacobianCenterOfMass(self.model, self.data, False)
        return (self.mass_kg * GRAVITY_MPS2) * jcom[2, 6:]

    def com_jacobian_cached(self) -> np.ndarray:
        """3x39 CoM Jacobian from the joint Jacobians :meth:`update` computed (~1 µs; no
        forward pass)."""
        return pin.jacobianCenterOfMass(self.model, self.data, False)

    def frame_jacobian(self, name: str) -> np.ndarray:
        """6x39 Jacobian of a frame, world-aligned at the frame origin (linear; angular)."""
        # pinocchio returns a fresh array: no copy needed.
        return pin.getFrameJacobian(
            self.model, self.data, self.frame_ids[name], pin.LOCAL_WORLD_ALIGNED
        )

    def com_jacobian(self) -> np.ndarray:
        """3x39 CoM Jacobian on the last updated configuration."""
        return np.array(pin.jacobianCenterOfMass(self.model, self.data, self.q, False))


def to_pinocchio_into(qpos: np.ndarray, qvel: np.ndarray, q: np.ndarray, v: np.ndarray) -> None:
    """MuJoCo layout (qpos, qvel) -> pinocchio layout written into (q, v): the quaternion
    (w, x, y, z) -> (x, y, z, w), the base linear velocity from world into the base frame.
    The Python reference of :data:`to_pinocchio_into_compiled`."""
    for i in range(qpos.shape[0]):
        q[i] = qpos[i]
    for i in range(qvel.shape[0]):
        v[i] = qvel[i]
    w, x, y, z = qpos[3], qpos[4], qpos[5], qpos[6]
    q[3], q[4], q[5], q[6] = x, y, z, w
    vx, vy, vz = qvel[0], qvel[1], qvel[2]
    # Base linear velocity into the base frame: Rᵀ v, R from the unit quaternion.
    v[0] = (1 - 2 * (y * y + z * z)) * vx + 2 * (x * y + w * z) * vy + 2 * (x * z - w * y) * vz
    v[1] = 2 * (x * y - w * z) * vx + (1 - 2 * (x * x + z * z)) * vy + 2 * (y * z + w * x) * vz
    v[2] = 2 * (x * z + w * y) * vx + 2 * (y * z - w * x) * vy + (1 - 2 * (x * x + y * y)) * vz


def to_pinocchio(qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`Robot.to_pinocchio`'s Python reference."""
    q, v = np.empty_like(qpos), np.empty_like(qvel)
    to_pinocchio_into(qpos, qvel, q, v)
    return q, v


to_pinocchio_into_compiled = compiled(to_pinocchio_into)


# `Robot.tick_floats`, the floats every whole-body tick reads, in this order: CoM xyz [m],
# CoM velocity xyz [m/s], left and right sole site (x, y [m], yaw [rad] by atan2), pelvis
# position xyz [m], its rotation by rows (9), the base twist v[:6] (pelvis frame).
TICK_FLOATS = 30
TICK_COM, TICK_VCOM, TICK_SOLE_L, TICK_SOLE_R, TICK_PELVIS, TICK_PELVIS_ROT, TICK_TWIST = (
    0,
    3,
    6,
    9,
    12,
    15,
    24,
)


def tick_floats(
    out: np.ndarray, v: np.ndarray, com_at: int, frames_at: int, rows: np.ndarray, dst: np.ndarray
) -> None:
    """The :data:`TICK_FLOATS` of the kinematics ``out`` (`TreeState`'s layout: CoM and
    velocity from ``com_at``, the (4, 4) frames from ``frames_at``; ``rows``: the pelvis's,
    the left and the right sole site's frame rows) and the base twist ``v[:6]`` into ``dst``
    (the Python reference of the part of :data:`robot_update_compiled` after the kinematics;
    the tick read them with ~10 small ``tolist`` calls and slices, ~5 µs in the loop)."""
    for i in range(6):
        dst[TICK_COM + i] = out[com_at + i]
    for side in range(2):
        b = frames_at + 16 * rows[1 + side]
        o = TICK_SOLE_L + 3 * side
        dst[o] = out[b + 3]
        dst[o + 1] = out[b + 7]
        dst[o + 2] = math.atan2(out[b + 4], out[b])  # yaw from R[1, 0], R[0, 0]
    b = frames_at + 16 * rows[0]
    for r in range(3):
        dst[TICK_PELVIS + r] = out[b + 4 * r + 3]
        for c in range(3):
            dst[TICK_PELVIS_ROT + 3 * r + c] = out[b + 4 * r + c]
    for i in range(6):
        dst[TICK_TWIST + i] = v[i]


tick_floats_compiled = compiled(tick_floats)


def robot_update(
    qpos: np.ndarray,
    qvel: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    ints: np.ndarray,
    floats: np.ndarray,
    out: np.ndarray,
    at: np.ndarray,
    floats_out: np.ndarray,
) -> None:
    """`Robot.update`'s work in one call: the state into pinocchio's layout, the tree
    kinematics on it, and the tick's floats from them (``at``: com offset, frames offset,
    then :func:`tick_floats`' three frame rows) -- the reference of
    :data:`robot_update_compiled` (separate calls from Python cost ~2 µs more each in the
    2 kHz loop)."""
    to_pinocchio_into_compiled(qpos, qvel, q, v)
    tree_kinematics_compiled(q, v, ints, floats, out)
    tick_floats_compiled(out, v, at[0], at[1], at[2:5], floats_out)


robot_update_compiled = compiled(robot_update)


def leg_momentum_xy(ag: np.ndarray, v: np.ndarray, lo: int) -> tuple[float, float]:
    """Rows 3 and 4 (angular x, y) of the centroidal map ``ag`` (6, nv) times the six
    velocities ``v[lo : lo + 6]``, summed in joint order; the reference of
    :data:`leg_momentum_xy_compiled` (numpy: ``ag[3:5, lo:lo + 6] @ v[lo:lo + 6]``)."""
    lx = ly = 0.0
    for j in range(lo, lo + 6):
        lx += ag[3, j] * v[j]
        ly += ag[4, j] * v[j]
    return lx, ly


leg_momentum_xy_compiled = compiled(leg_momentum_xy)


@on_warm_up
def _warm_up() -> None:
    to_pinocchio_into_compiled(np.zeros(40), np.zeros(39), np.zeros(40), np.zeros(39))
    leg_momentum_xy_compiled(np.zeros((6, 39)), np.zeros(39), 6)
