"""The controller's inputs and outputs: what a robot (real or simulated) gives and takes.

Layouts follow MuJoCo's, so a simulator hands over its arrays without reshuffling:
- ``qpos`` (40,): pelvis position [m] in world, pelvis orientation quaternion (w, x, y, z),
  then the 33 joint angles [rad] in model order;
- ``qvel`` (39,): pelvis linear velocity [m/s] in *world*, pelvis angular velocity [rad/s] in
  the *pelvis* frame, then the 33 joint velocities [rad/s].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Measurement:
    """One sample of the robot's sensors (ground truth in simulation)."""

    time_s: float
    qpos: np.ndarray  # (40,) see module docstring
    qvel: np.ndarray  # (39,)
    # Ankle force/torque sensors in their own site frames: (fx, fy, fz, tx, ty, tz) [N, N m],
    # the force the foot exerts on the leg above it (positive fz when standing on it).
    wrench_left: np.ndarray = field(default_factory=lambda: np.zeros(6))
    wrench_right: np.ndarray = field(default_factory=lambda: np.zeros(6))
    contact_left: bool = True
    contact_right: bool = True

    @property
    def q_joints(self) -> np.ndarray:
        return self.qpos[7:]

    @property
    def qd_joints(self) -> np.ndarray:
        return self.qvel[6:]


@dataclass
class Command:
    """Joint torques [N m] in model order (33,)."""

    torque: np.ndarray
