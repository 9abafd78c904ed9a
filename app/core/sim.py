"""MuJoCo side of pushlab: load the scene, step with torques, measure, push, detect falls."""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from app.core.pushes import Push
from controller.assets import SCENE_XML
from controller.jit import compiled, entry_point
from controller.types import Measurement

# A fall: the pelvis origin below this height (it stands at ~0.93 m and walks at ~0.90 m),
# or anything but a foot touching the floor.
FALL_PELVIS_HEIGHT_M = 0.55
CONTACT_LEFT, CONTACT_RIGHT, CONTACT_OTHER = 1, 2, 4


def contact_bits(geom_pairs: np.ndarray, geom_bit: np.ndarray) -> int:
    """The bits (CONTACT_*) of the geoms in the contact list ``geom_pairs`` (ncon, 2) OR-ed
    together, ``geom_bit`` a bit per geom: the reference of :data:`contact_bits_compiled`."""
    bits = 0
    for i in range(geom_pairs.shape[0]):
        bits |= geom_bit[geom_pairs[i, 0]] | geom_bit[geom_pairs[i, 1]]
    return bits


def read_state(
    qpos: np.ndarray,
    qvel: np.ndarray,
    sensordata: np.ndarray,
    wrench_left_adr: int,
    wrench_right_adr: int,
    out: np.ndarray,
) -> None:
    """qpos, qvel and both ankles' wrenches negated (6 each from their sensor addresses) into
    ``out``, one after the other: the reference of :data:`read_state_compiled`, which
    `Sim.measure` calls once a tick instead of two copies, a negation and two slices
    (~2.8 µs warm, ~8.5 µs inside the walking loop)."""
    nq, nv = qpos.shape[0], qvel.shape[0]
    for i in range(nq):
        out[i] = qpos[i]
    for i in range(nv):
        out[nq + i] = qvel[i]
    o = nq + nv
    for i in range(6):
        out[o + i] = -sensordata[wrench_left_adr + i]
        out[o + 6 + i] = -sensordata[wrench_right_adr + i]


read_state_compiled = compiled(read_state)


# Compiled: the Python loop over ~16 contacts cost ~4 µs a tick on its own, ~9 µs inside the
# walking loop (its lists read cold); the compiled call ~1 µs, most of it MuJoCo's contact view.
contact_bits_compiled = compiled(contact_bits)


def contact_bits_first(geom_pairs: np.ndarray, n: int, geom_bit: np.ndarray) -> int:
    """:func:`contact_bits` of the first ``n`` rows of ``geom_pairs`` (the reference of
    :data:`contact_bits_first_compiled`, which `Sim` calls on its standing view of MuJoCo's
    contact list)."""
    bits = 0
    for i in range(n):
        bits |= geom_bit[geom_pairs[i, 0]] | geom_bit[geom_pairs[i, 1]]
    return bits


contact_bits_first_compiled = compiled(contact_bits_first)


def standing_contact_view(data: mujoco.MjData) -> np.ndarray | None:
    """The geom pairs of MuJoCo's contact list as one view made once, its rows reaching to
    the end of the arena; None while it cannot be made (fewer than two contacts now: the
    binding then gives no row stride).

    MuJoCo lays the contact list out at the start of mjData's arena on every step
    (``mj_clearEfc``: ``d->contact = (mjContact*) d->arena``) and the arena lives as long
    as the mjData, so the view made from one step's list reads every later step's first
    ``ncon`` rows. Through the binding (``data.contact.geom``, a new list wrapper and
    array each time) the read cost ~5-7 µs a tick in the 2 kHz loop, ~1 µs this way.
    `Sim.reset` checks the address; tests/test_sim_contacts.py every tick of walks."""
    if data.ncon < 2:
        return None
    pairs = data.contact.geom
    stride = pairs.strides[0]  # sizeof(mjContact)
    rows = int(data.narena) // stride - 1  # (the geom pair sits inside its row's bytes)
    view = np.lib.stride_tricks.as_strided(pairs, shape=(rows, 2), strides=(stride, 4))
    view.flags.writeable = False
    return view


@dataclass(frozen=True)
class SimConfig:
    scene_path: str = str(SCENE_XML)
    keyframe: str = "stand"
    # noslip doubles the cost of a step and changed nothing in the walk (models/README.md).
    noslip_iterations: int = 0


class Sim:
    """One MuJoCo model and data; the only code that writes to them."""

    def __init__(self, config: SimConfig | None = None) -> None:
        self.config = config or SimConfig()
        self.model = mujoco.MjModel.from_xml_path(self.config.scene_path)
        self.model.opt.noslip_iterations = self.config.noslip_iterations
        self.data = mujoco.MjData(self.model)
        self.dt_s = float(self.model.opt.timestep)
        # Views of the MjData arrays every tick reads or writes, made once: MjData allocates
        # them with itself and never moves them (only the contact list lives in the arena,
        # so it is read through the binding). Right after mj_step the binding's attribute
        # look-ups run cold (~0.4 µs each, a few times what they cost in a tight loop).
        d = self.data
        self._qpos, self._qvel, self._ctrl, self._sensordata = d.qpos, d.qvel, d.ctrl, d.sensordata
        self.pelvis_id = self.model.body("pelvis").id
        self._pelvis_xpos = d.xpos[self.pelvis_id]  # a view of its row
        self.floor_geom = self.model.geom("floor").id
        self.foot_body = {s: self.model.body(f"{s}_foot").id for s in ("l", "r")}
        self._sensor = {
            name: (self.model.sensor(name).adr[0], self.model.sensor(name).dim[0])
            for name in ("l_foot_force", "l_foot_torque", "r_foot_force", "r_foot_torque")
        }
        # Each foot's force and torque sensors sit next to each other in sensordata: one
        # 6-slice per foot (checked here, so a reordered model fails loudly, not silently).
        self._wrench_adr = {}
        for side in ("l", "r"):
            f_adr, f_dim = self._sensor[f"{side}_foot_force"]
            t_adr, _ = self._sensor[f"{side}_foot_torque"]
            if f_dim != 3 or t_adr != f_adr + 3:
                raise ValueError(f"{side} foot force/torque sensors are not adjacent 3-vectors")
            self._wrench_adr[side] = int(f_adr)
        self._adr_l, self._adr_r = self._wrench_adr["l"], self._wrench_adr["r"]
        self._nq, self._nv = self.model.nq, self.model.nv
        # The read-out's machine code for these arrays (MjData's own: contiguous), compiled
        # (or loaded) now, not in the first tick; numba's dispatch typed its six arguments
        # on every call.
        self._read_state = entry_point(
            read_state_compiled,
            self._qpos,
            self._qvel,
            self._sensordata,
            0,
            0,
            np.empty(self._nq + self._nv + 12),
        )
        # Robot geoms never collide with each other (contype/conaffinity), so every contact is
        # geom-vs-floor: a bit per geom (floor 0, left foot 1, right foot 2, rest 4) OR-ed
        # over the contact list says who touches the floor in a few µs.
        self._geom_bit = np.full(self.model.ngeom, CONTACT_OTHER, dtype=np.int64)
        self._geom_bit[self.floor_geom] = 0
        for bit, side in ((CONTACT_LEFT, "l"), (CONTACT_RIGHT, "r")):
            self._geom_bit[self.model.geom_bodyid == self.foot_body[side]] = bit
        # Compile (or load) now, not in a tick, for both layouts MuJoCo's contact view takes:
        # strided (two or more contacts) and contiguous (exactly one).
        for pairs in (np.zeros((2, 5), dtype=np.int32)[:, 1:3], np.zeros((1, 2), np.int32)):
            contact_bits_compiled(pairs, self._geom_bit)
        self._contact_bits = 0
        self._contact_view: np.ndarray | None = None  # standing_contact_view, made by reset
        self._contact_kernel = entry_point(
            contact_bits_first_compiled,
            np.zeros((2, 5), dtype=np.int32)[:, 1:3],
            0,
            self._geom_bit,
        )
        self.pushes: list[Push] = []
        self.fall_reason: str | None = None
        self.fell_at_s: float | None = None
        self.reset()

    # -- state -------------------------------------------------------------------------------
    def reset(self, keyframe: str | None = None) -> None:
        key = self.model.key(keyframe or self.config.keyframe).id
        mujoco.mj_resetDataKeyframe(self.model, self.data, key)
        mujoco.mj_forward(self.model, self.data)
        view = self._contact_view
        if view is not None and self.data.ncon:  # the list has not moved (see its maker)
            now = self.data.contact.geom.__array_interface__["data"][0]
            if now != view.__array_interface__["data"][0]:
                raise RuntimeError("MuJoCo's contact list moved: its standing view is stale")
        self._update_contacts()
        self.pushes = []
        self._active_pushes: tuple[int, ...] = ()
        self._pushed_bodies: tuple[int, ...] = ()  # rows of xfrc_applied the pushes wrote
        self._push_varies = False  # an active push changes every tick (half-sine, off-CoM)
        self.data.xfrc_applied[:] = 0.0
        self.fall_reason = None
        self.fell_at_s = None

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def add_push(self, push: Push) -> None:
        """Schedule a validated push (a :class:`Push` validates itself on construction)."""
        self.pushes.append(push)

    def forget_finished_pushes(self) -> int:
        """Drop the pushes that ended before now (they can never act again); returns how
        many. For a live episode that runs for hours: `step` scans the list every tick."""
        t = float(self.data.time)
        keep = [p for p in self.pushes if p.end_s > t]
        dropped = len(self.pushes) - len(keep)
        if dropped:
            self.pushes = keep
            # `_active_pushes` holds indices into the old list: make the next step recompute
            # the force (the same sum: only pushes that no longer act were removed).
            self._active_pushes = (-1,)
        return dropped

    def body_id(self, name: str) -> int:
        return int(self.model.body(name).id)

    def push_force(self, t_s: float) -> np.ndarray:
        """The sum of the forces of the pushes acting at `t_s` [N], world frame, any body."""
        force = np.zeros(3)
        for push in self.pushes:
            if push.active(t_s):
                force += push.force_at(t_s)
        return force

    def push_point(self, push: Push) -> np.ndarray:
        """Where `push` acts now, in world coordinates [m]: its body's CoM plus its offset
        turned by the body's orientation (as of the last step's kinematics)."""
        b = self.body_id(push.body)
        point = self.data.xipos[b].copy()
        if not push.at_com:
            point += self.data.xmat[b].reshape(3, 3) @ np.asarray(push.point_m)
        return point

    def active_push(self, t_s: float) -> Push | None:
        """The newest push acting at `t_s` (the one the lab and the recorder draw)."""
        for push in reversed(self.pushes):
            if push.active(t_s):
                return push
        return None

    def _write_push_wrenches(self, t_s: float, active: tuple[int, ...]) -> None:
        """Set xfrc_applied of every pushed body to the sum of its active pushes.

        xfrc_applied is a force and torque at the body's CoM in world coordinates: a push off
        the CoM at world point p gives the force plus the torque (p − CoM) × force there,
        which is what mj_applyFT of the force at p would give (tests/test_push_forms.py).
        """
        data = self.data
        pushes = [self.pushes[i] for i in active]
        self._push_varies = any(p.varies for p in pushes)
        if self._push_varies:
            # The lever arm of this tick: xmat/xipos still hold the pose before the last step.
            mujoco.mj_kinematics(self.model, data)
        for b in self._pushed_bodies:
            data.xfrc_applied[b] = 0.0
        by_body: dict[int, list[Push]] = {}
        for p in pushes:
            by_body.setdefault(self.body_id(p.body), []).append(p)
        for b, group in by_body.items():
            force, torque = np.zeros(3), np.zeros(3)
            for p in group:
                f = p.force_at(t_s)
                force += f
                if not p.at_com:
                    lever = data.xmat[b].reshape(3, 3) @ np.asarray(p.point_m)
                    torque += np.cross(lever, f)
            data.xfrc_applied[b, :3] = force
            data.xfrc_applied[b, 3:] = torque
        self._pushed_bodies = tuple(by_body)

    # -- stepping ----------------------------------------------------------------------------
    def step(self, torque: np.ndarray) -> None:
        """Apply joint torques [N m] (clipped to the motors' limits) for one timestep."""
        # MuJoCo clamps ctrl to the motors' ctrlrange itself (ctrllimited, clampctrl on).
        self._ctrl[:] = torque
        if self.pushes:
            # xfrc_applied acts at the body's CoM, in world coordinates: the paper's push.
            # Written only when the set of active pushes changes (pushes last ~400 ticks),
            # or every tick while one varies (a half-sine, a point off the CoM).
            t = float(self.data.time)
            active = tuple(i for i, p in enumerate(self.pushes) if p.start_s <= t < p.end_s)
            if active != self._active_pushes or self._push_varies:
                self._active_pushes = active
                self._write_push_wrenches(t, active)
        mujoco.mj_step(self.model, self.data)
        self._update_contacts()
        # `_fall_check`'s two tests first, inline (a call every tick cost ~1 µs at 2 kHz)
        if self.fall_reason is None and (
            self._pelvis_xpos[2] < FALL_PELVIS_HEIGHT_M or self._contact_bits & CONTACT_OTHER
        ):
            reason = self._fall_check()
            if reason is not None:
                self.fall_reason = reason
                self.fell_at_s = self.time_s

    def _update_contacts(self) -> None:
        # (data.contact holds the ncon contacts of this step, no more.)
        data = self.data
        n = data.ncon
        view = self._contact_view
        if view is None and n >= 2:
            view = self._contact_view = standing_contact_view(data)
        if view is not None and n <= view.shape[0]:
            self._contact_bits = self._contact_kernel(view, n, self._geom_bit)
        else:  # no view yet (fewer than two contacts so far), or more rows than the arena's
            self._contact_bits = (
                contact_bits_compiled(data.contact.geom, self._geom_bit) if n else 0
            )

    def _fall_check(self) -> str | None:
        z = float(self._pelvis_xpos[2])
        if z < FALL_PELVIS_HEIGHT_M:
            return f"pelvis at {z:.3f} m, below {FALL_PELVIS_HEIGHT_M} m"
        if self._contact_bits & CONTACT_OTHER:
            pairs = self.data.contact.geom[: self.data.ncon]
            robot_geoms = pairs[pairs != self.floor_geom]
            culprit = robot_geoms[self._geom_bit[robot_geoms] == CONTACT_OTHER][0]
            body = self.model.body(int(self.model.geom_bodyid[culprit])).name
            return f"{body} touched the floor"
        return None

    @property
    def fallen(self) -> bool:
        return self.fall_reason is not None

    # -- sensing -----------------------------------------------------------------------------
    def foot_contacts(self) -> tuple[bool, bool]:
        return bool(self._contact_bits & CONTACT_LEFT), bool(self._contact_bits & CONTACT_RIGHT)

    def measure(self) -> Measurement:
        # MuJoCo's force/torque sensors give the force the parent exerts on the foot body;
        # negate so standing on a foot reads fz > 0 (the foot pushing up on the leg). The
        # state and both wrenches are read into one new array by one compiled call; the
        # Measurement's arrays are views of it (contiguous, the tick's own).
        nq, nv = self._nq, self._nv
        buf = np.empty(nq + nv + 12)
        self._read_state(self._qpos, self._qvel, self._sensordata, self._adr_l, self._adr_r, buf)
        o = nq + nv
        bits = self._contact_bits
        return Measurement(
            float(self.data.time),
            buf[:nq],
            buf[nq:o],
            buf[o : o + 6],
            buf[o + 6 : o + 12],
            bool(bits & CONTACT_LEFT),
            bool(bits & CONTACT_RIGHT),
        )

    def pelvis_position(self) -> np.ndarray:
        return self.data.xpos[self.pelvis_id].copy()

    def pelvis_yaw_rad(self) -> float:
        """Heading of the pelvis about world z [rad], in (−π, π]."""
        w, x, y, z = self.data.xquat[self.pelvis_id].tolist()
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
