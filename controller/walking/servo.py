"""Stage 6, the joint servo: PD toward the joint reference plus the feed-forward torque, every
0.5 ms tick.

On a whole-body tick it tracks the fresh reference; between whole-body ticks it tracks the
last one advanced along its velocity feed-forward (first-order hold), the contact
feed-forward held. The authors damp toward zero velocity (−Kd q̇); here the damping is
toward the feed-forward velocity, q̇ − q̇_ref.
"""

from __future__ import annotations

import numpy as np

from controller.joint_pd import gains_for, pd_torque
from controller.types import Command, Measurement


class Servo:
    """Owns the PD gains and the last whole-body tick's (time, q_ref, q̇_ref, τ_ff)."""

    def __init__(self, joint_names: list[str]) -> None:
        self.kp, self.kd = gains_for(joint_names)
        self._held: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def holding(self) -> bool:
        """True once a whole-body tick has given a reference to hold."""
        return self._held is not None

    def track(
        self,
        meas: Measurement,
        q_ref: np.ndarray,
        qd_ref: np.ndarray,
        tau_ff: np.ndarray,
    ) -> Command:
        """A whole-body tick: PD on the new reference; it is held until the next one."""
        tau = pd_torque(self.kp, self.kd, q_ref, meas.q_joints, meas.qd_joints - qd_ref, tau_ff)
        self._held = (meas.time_s, q_ref, qd_ref, tau_ff)
        return Command(torque=tau)

    def hold(self, meas: Measurement) -> Command:
        """Between whole-body ticks: PD on the last reference advanced along its velocity
        feed-forward (first-order hold), the contact feed-forward held."""
        assert self._held is not None
        t0, q_ref, qd_ref, tau_ff = self._held
        q_now = q_ref + (meas.time_s - t0) * qd_ref
        tau = pd_torque(self.kp, self.kd, q_now, meas.q_joints, meas.qd_joints - qd_ref, tau_ff)
        return Command(torque=tau)
