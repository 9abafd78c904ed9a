"""Stage 1, the state estimate: the robot model on the measurement, both feet, CoM and CP.

The only stage that writes the `Robot` (its `update`: the compiled kinematics, `Robot.kin`);
the later stages read it on the same state. Everything is read once per whole-body tick and
handed on as plain floats: a numpy call on a 2-vector costs ~1 µs.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from controller.assets import FOOT_FT_IN_ANKLE_M, SOLE_IN_ANKLE_M
from controller.footsteps import Step
from controller.frames import SupportFrame, mean_yaw
from controller.ik import Rot3, Vec3
from controller.robot import Robot
from controller.types import Measurement
from controller.walking.config import WalkingConfig


class Feet(NamedTuple):
    """Both soles as measured, by side 'l' / 'r': centre on the ground (x, y) [m] world, yaw
    [rad] (atan2, wraps at ±π); and the heading half-way between them [rad]. (Dicts of plain
    floats: a lookup is a few times cheaper than a call, an array's tolist() than unpacking.)"""

    xy: dict[str, tuple[float, float]]
    yaw: dict[str, float]
    mid_yaw_rad: float


class Estimate(NamedTuple):
    """One whole-body tick's state estimate, world frame.

    com: CoM xy [m]; cp = com + v_f / ω [m], also as ``cp_xy`` (2,); v_f: the CoM velocity
    low-passed at ``com_velocity_cutoff_hz`` [m/s]; vcom: unfiltered [m/s]; pelvis_pos /
    pelvis_rot: the measured pelvis pose (rows of its rotation); pelvis_twist: its velocity
    (vx, vy, vz [m/s], wx, wy, wz [rad/s]) in the *pelvis* frame; zmp_meas_xy: from the
    ankle F/T sensors, refreshed every ``zmp_measure_period_s`` (telemetry only).
    """

    com_x: float
    com_y: float
    cp_x: float
    cp_y: float
    cp_xy: np.ndarray
    vcom_f_x: float
    vcom_f_y: float
    vcom_x: float
    vcom_y: float
    feet: Feet
    pelvis_pos: Vec3
    pelvis_rot: Rot3
    pelvis_twist: tuple[float, float, float, float, float, float]
    zmp_meas_xy: np.ndarray


def support_frame(step: Step | None, feet: Feet) -> SupportFrame:
    """Frame of the support foot of the current ``step`` (its measured yaw); standing before
    the first step or after the last one (None), the heading half-way between the feet."""
    if step is not None:
        return SupportFrame(feet.yaw["l" if step.support == "L" else "r"])
    return SupportFrame(feet.mid_yaw_rad)


class Estimator:
    """Owns the CoM velocity filter and the measured ZMP's sample clock."""

    def __init__(self, robot: Robot, config: WalkingConfig, omega_per_s: float) -> None:
        self.robot = robot
        self.omega = omega_per_s
        cfg = self.config = config
        self._alpha_lpf = (
            2 * math.pi * cfg.com_velocity_cutoff_hz * cfg.dt_s * cfg.wholebody_every_ticks
        )
        self._v_com_f = (0.0, 0.0)
        self._next_zmp_meas_s = 0.0
        self._zmp_meas = np.full(2, np.nan)

    def cp_preview(self, f: list[float]) -> tuple[Feet, float, float, float, float]:
        """From the robot's floats ``f`` (`Robot.tick_floats`): the feet, the CoM velocity
        filtered one step on from the filter's state (x, y) [m/s] and the CP (x, y) [m], as
        :meth:`update` makes them, with nothing written (the quiet tick's MPC solve reads
        them before its compiled call does the same arithmetic)."""
        cx, cy, _, vx, vy, _, lx, ly, yaw_l, rx, ry, yaw_r = f[:12]
        feet = Feet(
            {"l": (lx, ly), "r": (rx, ry)}, {"l": yaw_l, "r": yaw_r}, mean_yaw(yaw_l, yaw_r)
        )
        # CP = c + v_f / ω (floats), v_f the CoM velocity low-passed at 3 Hz.
        a = self._alpha_lpf
        fx, fy = self._v_com_f
        fx += a * (vx - fx)
        fy += a * (vy - fy)
        return feet, fx, fy, cx + fx / self.omega, cy + fy / self.omega

    def update(self, meas: Measurement) -> Estimate:
        robot = self.robot
        robot.update(meas.qpos, meas.qvel)
        # All the floats this stage reads, from one list (Robot.tick_floats' layout).
        f = robot.tick_floats
        (
            cx, cy, _, vx, vy, _,
            _, _, _, _, _, _,
            p0, p1, p2, r00, r01, r02, r10, r11, r12, r20, r21, r22,
            b0, b1, b2, b3, b4, b5,
        ) = f  # fmt: skip
        feet, fx, fy, xix, xiy = self.cp_preview(f)
        self._v_com_f = (fx, fy)
        t = meas.time_s
        if t >= self._next_zmp_meas_s:  # telemetry only: 200 Hz is plenty
            self._next_zmp_meas_s = t + self.config.zmp_measure_period_s
            self._zmp_meas = measured_zmp(robot, meas)
        return Estimate(
            cx,
            cy,
            xix,
            xiy,
            np.array((xix, xiy)),
            fx,
            fy,
            vx,
            vy,
            feet,
            (p0, p1, p2),
            ((r00, r01, r02), (r10, r11, r12), (r20, r21, r22)),
            (b0, b1, b2, b3, b4, b5),
            self._zmp_meas,
        )


# A foot is planned by its sole centre on the ground (the ZMP reference sits there).
def read_feet(robot: Robot) -> Feet:
    """Both soles' sites from the robot's kinematics frames (4x4 placements): the reference
    of what :meth:`Estimator.update` reads from ``Robot.tick_floats`` (compiled)."""
    frames, rows = robot.kin.frames, robot.frame_row
    (l00, _, _, lx), (l10, _, _, ly), _, _ = frames[rows["l_sole_site"]].tolist()
    (r00, _, _, rx), (r10, _, _, ry), _, _ = frames[rows["r_sole_site"]].tolist()
    yaw_l, yaw_r = math.atan2(l10, l00), math.atan2(r10, r00)
    return Feet({"l": (lx, ly), "r": (rx, ry)}, {"l": yaw_l, "r": yaw_r}, mean_yaw(yaw_l, yaw_r))


def measured_zmp(robot: Robot, meas: Measurement) -> np.ndarray:
    """ZMP [m] from the ankle force/torque sensors (sole plane 0.0685 m below them).

    In plain floats: with numpy on 3-vectors this cost ~20 µs a call (cold code, run every
    10th tick at 2 kHz); the rotations are summed in another order than numpy's, so the
    result moves by rounding (1e-16 m, tests/test_compiled_kernels.py; telemetry only).
    """
    d = FOOT_FT_IN_ANKLE_M[2] - SOLE_IN_ANKLE_M[2]  # the sensor's height above the sole
    sx, sy, sz = FOOT_FT_IN_ANKLE_M  # the sensor in the foot frame
    num_x = num_y = fz_sum = 0.0
    for side, w, touching in (
        ("l", meas.wrench_left, meas.contact_left),
        ("r", meas.wrench_right, meas.contact_right),
    ):
        if not touching:
            continue
        fx, fy, fz, tx, ty, _ = w.tolist()
        if fz < 10.0:
            continue
        px = -(ty + d * fx) / fz  # the CoP in the foot frame, on the sole plane
        py = (tx - d * fy) / fz
        foot = robot.kin.frames[robot.frame_row[f"{side}_foot"]].tolist()
        (r00, r01, r02, x), (r10, r11, r12, y) = foot[0], foot[1]
        # world xy of the sensor (x, y + R s) plus the CoP turned into the world (R (px, py, 0))
        wx = x + (r00 * sx + r01 * sy + r02 * sz) + (r00 * px + r01 * py)
        wy = y + (r10 * sx + r11 * sy + r12 * sz) + (r10 * px + r11 * py)
        num_x += fz * wx
        num_y += fz * wy
        fz_sum += fz
    return np.array((num_x / fz_sum, num_y / fz_sum)) if fz_sum > 0 else np.full(2, np.nan)
