"""The floor's force on each sole, from MuJoCo's contacts: what the recordings and the lab
draw as arrows (MuJoCo's viewer shows the same, per contact; one arrow per sole is readable).
"""

from __future__ import annotations

import mujoco
import numpy as np


def sole_contact_forces(
    model: mujoco.MjModel, data: mujoco.MjData, foot_body_ids: tuple[int, int]
) -> np.ndarray:
    """(2, 2, 3): per foot (left, right) the centre of pressure [m] and the total contact
    force the floor exerts on it [N], world frame; zeros for a foot in the air."""
    out = np.zeros((2, 2, 3))
    wrench = np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        b1, b2 = model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]
        for side, body in enumerate(foot_body_ids):
            if body not in (b1, b2):
                continue
            mujoco.mj_contactForce(model, data, i, wrench)
            # contact frame rows: normal, tangent 1, tangent 2; the force acts on geom2
            f = c.frame.reshape(3, 3).T @ wrench[:3]
            if body == b1:
                f = -f
            out[side, 1] += f
            out[side, 0] += c.pos * max(float(f[2]), 0.0)
    for side in range(2):
        fz = out[side, 1, 2]
        out[side, 0] = out[side, 0] / fz if fz > 1e-6 else 0.0
    return out
