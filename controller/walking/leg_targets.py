"""Stage 4, leg targets: the swing foot's trajectory, the pelvis servo target, the stance
feet's hold, and from them the legs' joint reference by IK with its velocity feed-forward.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from controller.footsteps import Phase
from controller.frames import yaw_toward
from controller.ik import Rot3, Vec3, ankle_pose_for_sole_floats, leg_ik_floats, rot_z_rows
from controller.swing import swing_pose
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
    """Pelvis pose h_s ahead, from its measured twist (pelvis-frame velocity)."""
    vx, vy, vz, wx, wy, wz = [v * h_s for v in twist]
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rot
    new_pos = (
        pos[0] + r00 * vx + r01 * vy + r02 * vz,
        pos[1] + r10 * vx + r11 * vy + r12 * vz,
        pos[2] + r20 * vx + r21 * vy + r22 * vz,
    )
    # rot · (I + [ω h]×): first order in ω h (h = 5 ms); exp3 would cost 10 µs for a
    # 1e-5 difference.
    new_rot = tuple(
        (a + b * wz - c * wy, -a * wz + b + c * wx, a * wy - b * wx + c) for a, b, c in rot
    )
    return new_pos, new_rot  # type: ignore[return-value]


class LegTargets:
    """Owns the stand pose, the pelvis height, the stance feet's hold poses and the held
    joint velocity feed-forward."""

    def __init__(self, config: WalkingConfig, q_stand: np.ndarray, pelvis_z_m: float) -> None:
        self.config = config
        self.q_stand = np.asarray(q_stand, dtype=float).copy()
        self._pelvis_z = pelvis_z_m
        self._qd_ref = np.zeros(len(self.q_stand))
        self._ff_swing_side: str | None = None
        self._stance_hold: dict[str, tuple[float, float, float]] = {}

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
        turns); ``ff_tick``: the velocity feed-forward's refresh tick."""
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
                x, y, z, yaw = swing_pose(
                    phase.t_in_phase_s,
                    phase.duration_s,
                    lift.xy,
                    f_des,
                    lift.yaw_rad,
                    target_yaw,
                    cfg.swing_height_m,
                )
                ankle_p, ankle_r = ankle_pose_for_sole_floats(x, y, z, yaw)
                q_now = leg_ik_floats(side, pelvis_meas_pos, pelvis_meas_rot, ankle_p, ankle_r)
                if refresh_ff:
                    pel_p, pel_r = pelvis_ahead(
                        pelvis_meas_pos, pelvis_meas_rot, est.pelvis_twist, h
                    )
                    x, y, z, yaw = swing_pose(
                        phase.t_in_phase_s + h,
                        phase.duration_s,
                        lift.xy,
                        f_des,
                        lift.yaw_rad,
                        target_yaw,
                        cfg.swing_height_m,
                    )
                    ankle_p, ankle_r = ankle_pose_for_sole_floats(x, y, z, yaw)
                    q_next = leg_ik_floats(side, pel_p, pel_r, ankle_p, ankle_r)
            else:
                # A stance foot is held where it is while it touches the floor (so the leg
                # never fights a foot that slipped), and at its last contact pose (or its
                # landing target) while it does not: an unloaded foot otherwise drifts
                # with the leg, and nothing brings it back.
                if meas.contact_left if side == "l" else meas.contact_right:
                    sx, sy = feet.xy[side]
                    syaw = feet.yaw[side]
                    self._stance_hold[side] = (sx, sy, syaw)
                    ankle_p, ankle_r = ankle_pose_for_sole_floats(sx, sy, 0.0, syaw)
                    q_now = leg_ik_floats(side, pelvis_pos, pelvis_rot, ankle_p, ankle_r)
                    if refresh_ff:
                        ahead = (pelvis_pos[0] + h * pvx, pelvis_pos[1] + h * pvy, pelvis_pos[2])
                        q_next = leg_ik_floats(side, ahead, pelvis_rot, ankle_p, ankle_r)
                else:
                    sx, sy, syaw = self._stance_hold.get(side, (*feet.xy[side], feet.yaw[side]))
                    # A foot in the air is placed from the *measured* pelvis, as the swing
                    # foot is: a leg solved from the commanded (level) pelvis swings with
                    # the pelvis' real tilt. After a wide side step the pelvis rolls 2.6°,
                    # and that lifted the landed foot 1 cm and slid it 3 cm inward through
                    # the whole double support (it touched down 0.15 s late, at the next
                    # step's start, and the other foot left the floor at once).
                    ankle_p, ankle_r = ankle_pose_for_sole_floats(sx, sy, 0.0, syaw)
                    q_now = leg_ik_floats(side, pelvis_meas_pos, pelvis_meas_rot, ankle_p, ankle_r)
                    if refresh_ff:
                        pel_p, pel_r = pelvis_ahead(
                            pelvis_meas_pos, pelvis_meas_rot, est.pelvis_twist, h
                        )
                        q_next = leg_ik_floats(side, pel_p, pel_r, ankle_p, ankle_r)
            q_ref[lo : lo + 6] = q_now
            # Joint velocity feed-forward along the planned motion: damping toward zero velocity
            # (the authors' −Kd q̇) lags a 0.6 s swing by ~1.5 cm and the sway by ~0.1 s.
            if refresh_ff:
                qd_ref[lo : lo + 6] = [(b - a) / h for a, b in zip(q_now, q_next, strict=True)]
        self._ff_swing_side = swing_side
        self._qd_ref = qd_ref
        return LegRefs(q_ref, qd_ref)
