"""Stage 4, leg targets: the swing foot's trajectory, the pelvis servo target, the stance
feet's hold, and from them the legs' joint reference by IK with its velocity feed-forward.
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

import numpy as np
from numba.extending import register_jitable

from controller.assets import HIP_IN_PELVIS_M, SHANK_M, SOLE_IN_ANKLE_M, THIGH_M
from controller.footsteps import Phase
from controller.frames import yaw_toward
from controller.ik import Rot3, Vec3, ankle_pose_compiled, leg_ik_compiled, rot_z_rows
from controller.jit import compiled, entry_point, on_warm_up
from controller.robot import (
    TICK_COM,
    TICK_FLOATS,
    TICK_PELVIS,
    TICK_PELVIS_ROT,
    TICK_SOLE_L,
    TICK_SOLE_R,
    TICK_TWIST,
    TICK_VCOM,
)
from controller.swing import swing_pose_compiled
from controller.types import Measurement
from controller.walking.balance import BalanceRef
from controller.walking.config import WalkingConfig
from controller.walking.estimate import Estimate
from controller.walking.step_adjustment import Adjustment


class LegRefs(NamedTuple):
    """The joint reference (33,) [rad] and its velocity feed-forward (33,) [rad/s] (legs
    only; the rest of the body holds its stand pose at zero velocity)."""

    q_ref: np.ndarray
    qd_ref: np.ndarray


def pelvis_ahead(pos: Vec3, rot: Rot3, twist: tuple[float, ...], h_s: float) -> tuple[Vec3, Rot3]:
    """Pelvis pose h_s ahead, from its measured twist (pelvis-frame velocity); the reference
    of :data:`pelvis_ahead_compiled`."""
    tvx, tvy, tvz, twx, twy, twz = twist
    vx, vy, vz, wx, wy, wz = tvx * h_s, tvy * h_s, tvz * h_s, twx * h_s, twy * h_s, twz * h_s
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rot
    new_pos = (
        pos[0] + r00 * vx + r01 * vy + r02 * vz,
        pos[1] + r10 * vx + r11 * vy + r12 * vz,
        pos[2] + r20 * vx + r21 * vy + r22 * vz,
    )
    # rot · (I + [ω h]×): first order in ω h (h = 5 ms); exp3 would cost 10 µs for a
    # 1e-5 difference. Row by row: (a, b, c) -> (a + b wz − c wy, −a wz + b + c wx,
    # a wy − b wx + c).
    new_rot = (
        (r00 + r01 * wz - r02 * wy, -r00 * wz + r01 + r02 * wx, r00 * wy - r01 * wx + r02),
        (r10 + r11 * wz - r12 * wy, -r10 * wz + r11 + r12 * wx, r10 * wy - r11 * wx + r12),
        (r20 + r21 * wz - r22 * wy, -r20 * wz + r21 + r22 * wx, r20 * wy - r21 * wx + r22),
    )
    return new_pos, new_rot


pelvis_ahead_compiled = compiled(pelvis_ahead)


def leg_joint_refs(
    hip_offset: Vec3,
    thigh_m: float,
    shank_m: float,
    sole_in_ankle: Vec3,
    pelvis_now: tuple[Vec3, Rot3],
    sole_now: tuple[float, float, float, float],
    pelvis_next: tuple[Vec3, Rot3],
    sole_next: tuple[float, float, float, float],
    h_s: float,
    refresh: bool,
    lo: int,
    q_ref: np.ndarray,
    qd_ref: np.ndarray,
) -> None:
    """One leg's joint reference into ``q_ref[lo : lo + 6]``: the IK of the flat sole
    ``sole_now`` (x, y, z [m], yaw [rad]) from the pelvis pose ``pelvis_now``; with
    ``refresh`` also its velocity feed-forward into ``qd_ref[lo : lo + 6]``, the difference
    to the IK of (``pelvis_next``, ``sole_next``) h_s later. (The reference of
    :data:`leg_joint_refs_compiled`: the per-tick IK work of one leg in one call.)"""
    x, y, z, yaw = sole_now
    ankle_p, ankle_r = ankle_pose_compiled(x, y, z, yaw, sole_in_ankle)
    pos, rot = pelvis_now
    q0, q1, q2, q3, q4, q5 = leg_ik_compiled(
        hip_offset, thigh_m, shank_m, pos, rot, ankle_p, ankle_r
    )
    q_ref[lo] = q0
    q_ref[lo + 1] = q1
    q_ref[lo + 2] = q2
    q_ref[lo + 3] = q3
    q_ref[lo + 4] = q4
    q_ref[lo + 5] = q5
    if refresh:
        # Joint velocity feed-forward along the planned motion: damping toward zero velocity
        # (the authors' −Kd q̇) lags a 0.6 s swing by ~1.5 cm and the sway by ~0.1 s.
        x, y, z, yaw = sole_next
        ankle_p, ankle_r = ankle_pose_compiled(x, y, z, yaw, sole_in_ankle)
        pos, rot = pelvis_next
        n0, n1, n2, n3, n4, n5 = leg_ik_compiled(
            hip_offset, thigh_m, shank_m, pos, rot, ankle_p, ankle_r
        )
        qd_ref[lo] = (n0 - q0) / h_s
        qd_ref[lo + 1] = (n1 - q1) / h_s
        qd_ref[lo + 2] = (n2 - q2) / h_s
        qd_ref[lo + 3] = (n3 - q3) / h_s
        qd_ref[lo + 4] = (n4 - q4) / h_s
        qd_ref[lo + 5] = (n5 - q5) / h_s


leg_joint_refs_compiled = compiled(leg_joint_refs)

# The stage's float inputs besides the estimate's (which the kernel reads from the robot's
# `Robot.tick_buffer`, TICK_FLOATS: the measured pelvis, CoM and its velocity, both soles),
# packed into one array by `LegTargets.update` (positions [m], yaws [rad], velocities [m/s],
# times [s]): the feet's mean heading, the CoM reference, the reference and filtered CoM
# velocity, the swing's lift-off (x, y, yaw), its target (x, y), time in the SSP, its
# duration, the landing's planned yaw.
_MID_YAW, _COM_REF, _VCOM_REF, _VCOM_F, _LIFTOFF, _F_DES, _T_SW, _T_SSP, _TARGET_YAW = (
    0, 1, 3, 5, 7, 10, 12, 13, 14
)  # fmt: skip
LEG_INPUTS = 15
# the kernel reads the pelvis's position, rotation and twist as one run of the estimate's floats
assert TICK_PELVIS_ROT == TICK_PELVIS + 3 and TICK_TWIST == TICK_PELVIS + 12
# `struct` writes the 15 floats into the input array's bytes in ~0.5 µs; a slice assignment
# of the tuple cost ~1 µs warm, ~3 µs in the 2 kHz loop (and 37 floats before the estimate's
# were read from the robot's buffer).
_PACK_INPUTS = struct.Struct(f"{LEG_INPUTS}d").pack_into
# the stage's constants (`LegTargets`): kc, kv [s], pelvis height [m], feed-forward step h
# [s], swing height [m], internal-motion feed-forward (1/0), thigh, shank [m], the hips in
# the pelvis (left, right) and the sole in the ankle frame (x, y, z each) [m]
LEG_CONSTANTS = 17


@register_jitable
def _wrap(a: float) -> float:
    """`controller.frames.wrap_angle` with numpy's fmod, which numba compiles (fmod is exact:
    the same bits as math.fmod)."""
    w = np.fmod(a + math.pi, 2.0 * math.pi)
    if w <= 0.0:
        w += 2.0 * math.pi
    return w - math.pi


def leg_targets_kernel(
    e: np.ndarray,
    x: np.ndarray,
    c: np.ndarray,
    swing: int,
    contact_l: bool,
    contact_r: bool,
    refresh: bool,
    hold: np.ndarray,
    q_ref: np.ndarray,
    qd_ref: np.ndarray,
) -> None:
    """The leg stage's tick (`LegTargets.update_reference`, its Python reference) on packed
    floats: ``e`` the estimate's (`Robot.tick_buffer`, TICK_FLOATS), ``x`` the rest of the
    inputs (LEG_INPUTS), ``c`` the constants (LEG_CONSTANTS); ``swing`` 0
    left, 1 right, -1 none; ``hold`` (2, 4) each stance foot's held pose (x, y, yaw, 1 when
    set), read and written; ``q_ref`` (set to the stand pose by the caller) and, with
    ``refresh``, ``qd_ref`` get the legs' rows."""
    kc, kv, pelvis_z, h, swing_h = c[0], c[1], c[2], c[3], c[4]
    internal = c[5] != 0.0
    thigh, shank = c[6], c[7]
    sole_in_ankle = (c[14], c[15], c[16])
    p = TICK_PELVIS  # the pelvis position, its rotation by rows and its twist, in a row
    pm = (e[p], e[p + 1], e[p + 2])
    prot = (
        (e[p + 3], e[p + 4], e[p + 5]),
        (e[p + 6], e[p + 7], e[p + 8]),
        (e[p + 9], e[p + 10], e[p + 11]),
    )
    twist = (e[p + 12], e[p + 13], e[p + 14], e[p + 15], e[p + 16], e[p + 17])
    cz, sz = math.cos(x[_MID_YAW]), math.sin(x[_MID_YAW])
    level = ((cz, -sz, 0.0), (sz, cz, 0.0), (0.0, 0.0, 1.0))
    vrx, vry = x[_VCOM_REF], x[_VCOM_REF + 1]
    pelvis_pos = (
        pm[0] + kc * (x[_COM_REF] - e[TICK_COM]) + kv * (vrx - x[_VCOM_F]),
        pm[1] + kc * (x[_COM_REF + 1] - e[TICK_COM + 1]) + kv * (vry - x[_VCOM_F + 1]),
        pelvis_z,
    )
    pvx, pvy = vrx, vry
    if internal:
        bvx, bvy, bvz = twist[0], twist[1], twist[2]
        (r00, r01, r02), (r10, r11, r12), _ = prot
        pvx -= e[TICK_VCOM] - (r00 * bvx + r01 * bvy + r02 * bvz)
        pvy -= e[TICK_VCOM + 1] - (r10 * bvx + r11 * bvy + r12 * bvz)
    for side in range(2):
        lo = 0 if side == 0 else 6
        hip = (c[8], c[9], c[10]) if side == 0 else (c[11], c[12], c[13])
        if side == swing:
            lx, ly, lyaw = x[_LIFTOFF], x[_LIFTOFF + 1], x[_LIFTOFF + 2]
            fx, fy = x[_F_DES], x[_F_DES + 1]
            target_yaw = lyaw + _wrap(x[_TARGET_YAW] - lyaw)
            t_sw, t_ssp = x[_T_SW], x[_T_SSP]
            sole_now = swing_pose_compiled(t_sw, t_ssp, lx, ly, fx, fy, lyaw, target_yaw, swing_h)
            pel_now = (pm, prot)
            if refresh:
                pel_next = pelvis_ahead_compiled(pm, prot, twist, h)
                sole_next = swing_pose_compiled(
                    t_sw + h, t_ssp, lx, ly, fx, fy, lyaw, target_yaw, swing_h
                )
            else:
                pel_next, sole_next = pel_now, sole_now
        else:
            f = TICK_SOLE_L if side == 0 else TICK_SOLE_R
            if contact_l if side == 0 else contact_r:
                sx, sy, syaw = e[f], e[f + 1], e[f + 2]
                hold[side, 0], hold[side, 1], hold[side, 2], hold[side, 3] = sx, sy, syaw, 1.0
                pel_now = (pelvis_pos, level)
                if refresh:
                    ahead = (pelvis_pos[0] + h * pvx, pelvis_pos[1] + h * pvy, pelvis_pos[2])
                    pel_next = (ahead, level)
                else:
                    pel_next = pel_now
            else:
                if hold[side, 3] != 0.0:
                    sx, sy, syaw = hold[side, 0], hold[side, 1], hold[side, 2]
                else:
                    sx, sy, syaw = e[f], e[f + 1], e[f + 2]
                pel_now = (pm, prot)
                if refresh:
                    pel_next = pelvis_ahead_compiled(pm, prot, twist, h)
                else:
                    pel_next = pel_now
            sole_now = sole_next = (sx, sy, 0.0, syaw)
        leg_joint_refs_compiled(
            hip,
            thigh,
            shank,
            sole_in_ankle,
            pel_now,
            sole_now,
            pel_next,
            sole_next,
            h,
            refresh,
            lo,
            q_ref,
            qd_ref,
        )


leg_targets_compiled = compiled(leg_targets_kernel)


def _example_args() -> dict[str, tuple]:
    """Arguments of the tick's types for each kernel of this stage: floats, tuples of floats,
    the two (33,) float arrays."""
    rot = rot_z_rows(0.0)
    pel = ((0.0, 0.0, 0.9), rot)
    sole = (0.0, 0.1, 0.0, 0.0)
    q = np.zeros(33)
    legs = (HIP_IN_PELVIS_M["l"], THIGH_M, SHANK_M, SOLE_IN_ANKLE_M, pel, sole, pel, sole)
    return {
        "swing_pose": (0.1, 0.6, 0.0, 0.1, 0.1, 0.1, 0.0, 0.0, 0.055),
        "pelvis_ahead": (pel[0], rot, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0.005),
        "leg_joint_refs": (*legs, 0.005, True, 0, q, q),
    }


class LegTargets:
    """Owns the stand pose, the pelvis height, the stance feet's hold poses and the held
    joint velocity feed-forward."""

    def __init__(
        self,
        config: WalkingConfig,
        q_stand: np.ndarray,
        pelvis_z_m: float,
        estimate_floats: np.ndarray | None = None,
    ) -> None:
        """``estimate_floats``: the robot's `Robot.tick_buffer`, which the estimator's
        `Robot.update` refreshes every whole-body tick; :meth:`update` reads the estimate
        there (the measured pelvis, CoM, soles), so it must be the buffer of the robot the
        estimate passed to it was made on (None: only :meth:`update_reference` is used)."""
        self.config = config
        self._estimate_floats = (
            np.zeros(TICK_FLOATS) if estimate_floats is None else estimate_floats
        )
        self.q_stand = np.asarray(q_stand, dtype=float).copy()
        self._pelvis_z = pelvis_z_m
        self._qd_ref = np.zeros(len(self.q_stand))
        self._ff_swing_side: str | None = None
        self._stance_hold: dict[str, tuple[float, float, float]] = {}  # update_reference's
        self._hold = np.zeros((2, 4))  # update's: (x, y, yaw, set) of each stance foot
        consts = (
            config.com_feedback_gain,
            config.com_velocity_gain_s,
            pelvis_z_m,
            config.velocity_ff_step_s,
            config.swing_height_m,
            1.0 if config.pelvis_ff_internal_motion else 0.0,
            THIGH_M,
            SHANK_M,
            *HIP_IN_PELVIS_M["l"],
            *HIP_IN_PELVIS_M["r"],
            *SOLE_IN_ANKLE_M,
        )
        self._consts = np.array(consts, dtype=float)
        assert self._consts.shape == (LEG_CONSTANTS,)
        self._inputs = np.zeros(LEG_INPUTS)  # rewritten every tick, through its bytes:
        self._input_bytes = self._inputs.data  # (a memoryview of its buffer)
        self._kernel = entry_point(
            leg_targets_compiled,
            self._estimate_floats,
            self._inputs,
            self._consts,
            -1,
            True,
            True,
            True,
            self._hold,
            self.q_stand.copy(),
            self._qd_ref.copy(),
        )
        # The kernels' machine code for the tick's argument types: numba's dispatch typed the
        # nested pose tuples on every call, 1 µs of each leg's 2.3 µs (controller/jit.py).
        args = _example_args()
        self._swing_pose = entry_point(swing_pose_compiled, *args["swing_pose"])
        self._pelvis_ahead = entry_point(pelvis_ahead_compiled, *args["pelvis_ahead"])
        self._leg_joint_refs = entry_point(leg_joint_refs_compiled, *args["leg_joint_refs"])

    def update(
        self,
        meas: Measurement,
        est: Estimate,
        phase: Phase,
        bal: BalanceRef,
        adj: Adjustment,
        target_yaw_rad: float,
        ff_tick: bool,
    ) -> LegRefs:
        """``target_yaw_rad``: the planned yaw of the swing's landing (accumulating over
        turns); ``ff_tick``: the velocity feed-forward's refresh tick. The work is
        :func:`leg_targets_kernel`'s, compiled, on the robot's estimate floats and the other
        inputs packed into one array;
        :meth:`update_reference` is the same stage in Python (bit for bit, tested)."""
        if adj.hold is not None:
            side, (hx, hy, hyaw) = adj.hold
            row = self._hold[0 if side == "l" else 1]
            row[0], row[1], row[2], row[3] = hx, hy, hyaw, 1.0
        swing_side = adj.swing_side
        if swing_side is not None:
            lift, f_des = adj.liftoff, adj.f_des
            assert lift is not None and f_des is not None
            (ox, oy), oyaw = lift.xy.tolist(), lift.yaw_rad
            fx, fy = f_des.tolist()
            t_sw, t_ssp = phase.t_in_phase_s, phase.duration_s
        else:
            ox = oy = oyaw = fx = fy = t_sw = 0.0
            t_ssp = 1.0
        q_ref, qd_ref = self.update_floats(
            meas, swing_side, ff_tick, est.feet.mid_yaw_rad, bal.com_ref_x, bal.com_ref_y,
            bal.vcom_ref_x, bal.vcom_ref_y, est.vcom_f_x, est.vcom_f_y, ox, oy, oyaw, fx, fy,
            t_sw, t_ssp, target_yaw_rad,
        )  # fmt: skip
        return LegRefs(q_ref, qd_ref)

    def update_floats(
        self,
        meas: Measurement,
        swing_side: str | None,
        ff_tick: bool,
        mid_yaw_rad: float,
        com_ref_x: float,
        com_ref_y: float,
        vcom_ref_x: float,
        vcom_ref_y: float,
        vcom_f_x: float,
        vcom_f_y: float,
        liftoff_x: float,
        liftoff_y: float,
        liftoff_yaw_rad: float,
        f_des_x: float,
        f_des_y: float,
        t_sw_s: float,
        t_ssp_s: float,
        target_yaw_rad: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`update` on its floats (the lift-off, target and times only matter with a
        ``swing_side``), with no stance hold to take: (q_ref, q̇_ref)."""
        # (the estimate's pelvis, CoM and soles: the kernel reads them from the robot's buffer)
        _PACK_INPUTS(
            self._input_bytes, 0, mid_yaw_rad, com_ref_x, com_ref_y, vcom_ref_x, vcom_ref_y,
            vcom_f_x, vcom_f_y, liftoff_x, liftoff_y, liftoff_yaw_rad, f_des_x, f_des_y, t_sw_s,
            t_ssp_s, target_yaw_rad,
        )  # fmt: skip
        q_ref = self.q_stand.copy()
        refresh_ff = ff_tick or swing_side != self._ff_swing_side
        qd_ref = self._qd_ref.copy() if refresh_ff else self._qd_ref
        swing = -1 if swing_side is None else 0 if swing_side == "l" else 1
        self._kernel(
            self._estimate_floats,
            self._inputs,
            self._consts,
            swing,
            meas.contact_left,
            meas.contact_right,
            refresh_ff,
            self._hold,
            q_ref,
            qd_ref,
        )
        self._ff_swing_side = swing_side
        self._qd_ref = qd_ref
        return q_ref, qd_ref

    def update_reference(
        self,
        meas: Measurement,
        est: Estimate,
        phase: Phase,
        bal: BalanceRef,
        adj: Adjustment,
        target_yaw_rad: float,
        ff_tick: bool,
    ) -> LegRefs:
        """:meth:`update` in Python: the reference of :func:`leg_targets_kernel` (an object
        uses one of the two: each keeps the stance feet's holds its own way)."""
        cfg = self.config
        feet = est.feet
        swing_side = adj.swing_side
        if adj.hold is not None:
            side, pose = adj.hold
            self._stance_hold[side] = pose
        pelvis_meas_pos = est.pelvis_pos
        pelvis_meas_rot = est.pelvis_rot
        pelvis_rot = rot_z_rows(feet.mid_yaw_rad)
        vrx, vry = bal.vcom_ref_x, bal.vcom_ref_y
        kc, kv = cfg.com_feedback_gain, cfg.com_velocity_gain_s
        pelvis_pos = (
            pelvis_meas_pos[0] + kc * (bal.com_ref_x - est.com_x) + kv * (vrx - est.vcom_f_x),
            pelvis_meas_pos[1] + kc * (bal.com_ref_y - est.com_y) + kv * (vry - est.vcom_f_y),
            self._pelvis_z,
        )
        pvx, pvy = vrx, vry  # the pelvis velocity the stance legs' feed-forward plans
        if cfg.pelvis_ff_internal_motion:
            vcx, vcy = est.vcom_x, est.vcom_y
            bvx, bvy, bvz = est.pelvis_twist[:3]  # pelvis frame
            (r00, r01, r02), (r10, r11, r12), _ = pelvis_meas_rot
            pvx -= vcx - (r00 * bvx + r01 * bvy + r02 * bvz)
            pvy -= vcy - (r10 * bvx + r11 * bvy + r12 * bvz)
        q_ref = self.q_stand.copy()
        h = cfg.velocity_ff_step_s
        # The joint velocity feed-forward (a second IK h ahead) is refreshed every
        # velocity_ff_every_ticks ticks and held in between.
        refresh_ff = ff_tick or swing_side != self._ff_swing_side
        qd_ref = self._qd_ref.copy() if refresh_ff else self._qd_ref
        for side in ("l", "r"):
            lo = 0 if side == "l" else 6
            if side == swing_side:
                lift = adj.liftoff
                f_des = adj.f_des
                assert lift is not None and f_des is not None
                # The swing leg is solved from the *measured* pelvis: a tilted pelvis would
                # otherwise move the foot off its target (the prototype's yaw drift).
                # The velocity feed-forward also follows the pelvis' own motion (predicted from
                # its measured twist), which the swing leg has to make up for.
                # The planned yaw accumulates over turns, the measured one wraps at ±π.
                target_yaw = yaw_toward(lift.yaw_rad, target_yaw_rad)
                lx, ly = lift.xy.tolist()
                fx, fy = f_des.tolist()
                t_sw, t_ssp = phase.t_in_phase_s, phase.duration_s
                sole_now = self._swing_pose(
                    t_sw, t_ssp, lx, ly, fx, fy, lift.yaw_rad, target_yaw, cfg.swing_height_m
                )
                pel_now = (pelvis_meas_pos, pelvis_meas_rot)
                if refresh_ff:
                    pel_next = self._pelvis_ahead(
                        pelvis_meas_pos, pelvis_meas_rot, est.pelvis_twist, h
                    )
                    sole_next = self._swing_pose(
                        t_sw + h,
                        t_ssp,
                        lx,
                        ly,
                        fx,
                        fy,
                        lift.yaw_rad,
                        target_yaw,
                        cfg.swing_height_m,
                    )
                else:
                    pel_next, sole_next = pel_now, sole_now
            else:
                # A stance foot is held where it is while it touches the floor (so the leg
                # never fights a foot that slipped), and at its last contact pose (or its
                # landing target) while it does not: an unloaded foot otherwise drifts
                # with the leg, and nothing brings it back.
                if meas.contact_left if side == "l" else meas.contact_right:
                    sx, sy = feet.xy[side]
                    syaw = feet.yaw[side]
                    self._stance_hold[side] = (sx, sy, syaw)
                    pel_now = (pelvis_pos, pelvis_rot)
                    if refresh_ff:
                        ahead = (pelvis_pos[0] + h * pvx, pelvis_pos[1] + h * pvy, pelvis_pos[2])
                        pel_next = (ahead, pelvis_rot)
                    else:
                        pel_next = pel_now
                else:
                    sx, sy, syaw = self._stance_hold.get(side, (*feet.xy[side], feet.yaw[side]))
                    # A foot in the air is placed from the *measured* pelvis, as the swing
                    # foot is: a leg solved from the commanded (level) pelvis swings with
                    # the pelvis' real tilt. After a wide side step the pelvis rolls 2.6°,
                    # and that lifted the landed foot 1 cm and slid it 3 cm inward through
                    # the whole double support (it touched down 0.15 s late, at the next
                    # step's start, and the other foot left the floor at once).
                    pel_now = (pelvis_meas_pos, pelvis_meas_rot)
                    if refresh_ff:
                        pel_next = self._pelvis_ahead(
                            pelvis_meas_pos, pelvis_meas_rot, est.pelvis_twist, h
                        )
                    else:
                        pel_next = pel_now
                sole_now = sole_next = (sx, sy, 0.0, syaw)
            self._leg_joint_refs(
                HIP_IN_PELVIS_M[side],
                THIGH_M,
                SHANK_M,
                SOLE_IN_ANKLE_M,
                pel_now,
                sole_now,
                pel_next,
                sole_next,
                h,
                refresh_ff,
                lo,
                q_ref,
                qd_ref,
            )
        self._ff_swing_side = swing_side
        self._qd_ref = qd_ref
        return LegRefs(q_ref, qd_ref)


@on_warm_up
def _warm_up() -> None:
    args = _example_args()
    swing_pose_compiled(*args["swing_pose"])
    pelvis_ahead_compiled(*args["pelvis_ahead"])
    leg_joint_refs_compiled(*args["leg_joint_refs"])
