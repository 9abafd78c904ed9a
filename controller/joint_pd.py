"""Joint PD gains (the authors' simulation gains) and the PD + gravity-compensation law."""

from __future__ import annotations

import numpy as np

# (Kp [N m/rad], Kd [N m s/rad]) by joint, from the authors' simulation controller.
_LEG = {"hip_yaw": (1800.0, 70.0)} | {
    j: (2100.0, 90.0) for j in ("hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
}
_WAIST = {
    "waist_yaw": (6000.0, 200.0),
    "waist_pitch": (10000.0, 100.0),
    "waist_roll": (10000.0, 100.0),
}
_ARM = dict(
    zip(
        ("shoulder1", "shoulder2", "shoulder3", "arm", "elbow", "forearm", "wrist1", "wrist2"),
        zip(
            (2000.0, 3000.0, 2000.0, 2000.0, 125.0, 125.0, 25.0, 25.0),
            (20.0, 20.0, 20.0, 20.0, 2.5, 2.0, 2.0, 2.0),
            strict=True,
        ),
        strict=True,
    )
)
_HEAD = {"neck_yaw": (50.0, 2.0), "head_pitch": (50.0, 2.0)}


def gains_for(joint_names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Kp, Kd vectors (33,) in model joint order."""
    kp = np.empty(len(joint_names))
    kd = np.empty(len(joint_names))
    for i, name in enumerate(joint_names):
        base = name[2:] if name[:2] in ("l_", "r_") else name
        table = _LEG | _WAIST | _ARM | _HEAD
        if base not in table:
            raise KeyError(f"no PD gains for joint {name!r}; known: {sorted(table)}")
        kp[i], kd[i] = table[base]
    return kp, kd


def pd_torque(
    kp: np.ndarray,
    kd: np.ndarray,
    q_ref: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    feedforward: np.ndarray,
) -> np.ndarray:
    """τ = Kp (q_ref − q) − Kd q̇ + τ_ff (the authors damp toward zero velocity)."""
    return kp * (q_ref - q) - kd * qd + feedforward
