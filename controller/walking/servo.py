"""Stage 6, the joint servo: PD toward the joint reference plus the feed-forward torque, every
0.5 ms tick.

On a whole-body tick it tracks the fresh reference; between whole-body ticks it tracks the
last one advanced along its velocity feed-forward (first-order hold), the contact
feed-forward held. The authors damp toward zero velocity (−Kd q̇); here the damping is
toward the feed-forward velocity, q̇ − q̇_ref.
"""

from __future__ import annotations

import numpy as np

from controller.jit import compiled, entry_point, on_warm_up
from controller.joint_pd import gains_for
from controller.types import Command, Measurement


class Servo:
    """Owns the PD gains and the last whole-body tick's (time, q_ref, q̇_ref, τ_ff)."""

    def __init__(self, joint_names: list[str]) -> None:
        self.kp, self.kd = gains_for(joint_names)
        self._held: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None
        # The kernel's machine code, typed for arrays of any layout ('A': a strided view is
        # read right, unlike an entry point made for contiguous ones): numba's dispatch
        # typed the ten arguments on every call, ~0.4-0.7 µs of a 2 kHz tick.
        n = len(joint_names)
        any_n, any_q, any_v = (np.zeros((m, 2))[:, 0] for m in (n, n + 7, n + 6))
        self._torque = entry_point(
            servo_torque_compiled, self.kp, self.kd, any_n, any_n, any_n, False, 0.0, any_q,
            any_v, any_n,
        )  # fmt: skip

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
        tau = np.empty(len(self.kp))
        self._torque(self.kp, self.kd, q_ref, qd_ref, tau_ff, False, 0.0, meas.qpos, meas.qvel, tau)
        self._held = (meas.time_s, q_ref, qd_ref, tau_ff)
        return Command(torque=tau)

    def hold(self, meas: Measurement) -> Command:
        """Between whole-body ticks: PD on the last reference advanced along its velocity
        feed-forward (first-order hold), the contact feed-forward held."""
        assert self._held is not None
        t0, q_ref, qd_ref, tau_ff = self._held
        tau = np.empty(len(self.kp))
        dt_s = meas.time_s - t0
        self._torque(self.kp, self.kd, q_ref, qd_ref, tau_ff, True, dt_s, meas.qpos, meas.qvel, tau)
        return Command(torque=tau)


def servo_torque(
    kp: np.ndarray,
    kd: np.ndarray,
    q_ref: np.ndarray,
    qd_ref: np.ndarray,
    tau_ff: np.ndarray,
    hold: bool,
    dt_s: float,
    qpos: np.ndarray,
    qvel: np.ndarray,
    tau: np.ndarray,
) -> None:
    """`pd_torque` toward q_ref (advanced by dt_s along qd_ref when ``hold``), damping
    toward qd_ref, on the joints of the MuJoCo-layout state, written into ``tau`` (the
    reference of :data:`servo_torque_compiled`: one pass instead of five array operations;
    the caller makes ``tau``, as an array made and returned by numba costs a call into its
    unpickler)."""
    n = q_ref.shape[0]
    for j in range(n):
        q_now = q_ref[j] + dt_s * qd_ref[j] if hold else q_ref[j]
        tau[j] = kp[j] * (q_now - qpos[7 + j]) - kd[j] * (qvel[6 + j] - qd_ref[j]) + tau_ff[j]


servo_torque_compiled = compiled(servo_torque)


@on_warm_up
def _warm_up() -> None:
    z33 = np.zeros(33)
    for hold in (False, True):
        servo_torque_compiled(
            z33, z33, z33, z33, z33, hold, 0.0, np.zeros(40), np.zeros(39), np.empty(33)
        )
