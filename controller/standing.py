"""Standing balance: hold the stand pose with joint PD and contact-consistent gravity."""

from __future__ import annotations

import numpy as np

from controller.gravity import contact_gravity_torque
from controller.joint_pd import gains_for, pd_torque
from controller.robot import Robot
from controller.types import Command, Measurement


class StandingController:
    """PD to a fixed joint posture plus gravity compensation shared by both feet."""

    def __init__(self, robot: Robot, q_stand: np.ndarray) -> None:
        self.robot = robot
        self.q_ref = np.asarray(q_stand, dtype=float).copy()
        self.kp, self.kd = gains_for(robot.joint_names)

    def tick(self, meas: Measurement) -> Command:
        """One control tick: PD + gravity on the measurement."""
        self.robot.update(meas.qpos, meas.qvel)
        tau_g = contact_gravity_torque(self.robot, 0.5, meas.contact_left, meas.contact_right)
        tau = pd_torque(self.kp, self.kd, self.q_ref, meas.q_joints, meas.qd_joints, tau_g)
        return Command(torque=tau)
