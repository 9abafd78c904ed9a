"""Stage 5, contact feed-forward: the LIPM's force through the loaded feet as joint torques.

The CoP goes where the MPC wants the force line (its desired ZMP P₀), shifted by the swing
leg's angular momentum rate L̇ (low-passed, `WalkingConfig.angular_momentum_cutoff_hz` says
why only the swing leg's); the weight is split between the loaded feet by where that CoP
lies between them, each foot's CoP shifted inside its sole by what the split leaves over,
and the horizontal force is m ω² (c − p_des).
"""

from __future__ import annotations

import math

import numpy as np

from controller.frames import SupportFrame
from controller.jit import compiled, entry_point, on_warm_up
from controller.lipm import GRAVITY_MPS2
from controller.robot import Robot
from controller.walking.config import WalkingConfig
from controller.walking.estimate import Feet

_SOLE_FRAME = {"l": "l_sole_site", "r": "r_sole_site"}


class ContactFeedforward:
    """Owns the swing leg's L̇ filter."""

    def __init__(self, robot: Robot, config: WalkingConfig, omega_per_s: float) -> None:
        self.robot = robot
        self.config = cfg = config
        self.omega = omega_per_s
        # the swing leg's angular momentum at the last tick (None in double support: the
        # swing side only changes through one, so the difference never spans two legs)
        self._l_prev: tuple[float, float] | None = None
        self._ldot_f = (0.0, 0.0)  # its rate, low-passed [N m]
        self._alpha_ldot = min(
            1.0,
            2 * math.pi * cfg.angular_momentum_cutoff_hz * cfg.dt_s * cfg.wholebody_every_ticks,
        )
        # The compiled stage's filter state (`contact_feedforward`: L̇ x, y; a previous L?;
        # its x, y) and constants, each formed as the Python reference forms it.
        self._state = np.zeros(CONTACT_STATE)
        self._consts = np.array(
            (
                self._alpha_ldot,
                cfg.dt_s * cfg.wholebody_every_ticks,
                robot.mass_kg * GRAVITY_MPS2,
                robot.mass_kg * omega_per_s**2,
                1.0 if cfg.angular_momentum_axes == "sagittal" else 0.0,
                cfg.ankle_shift_x_m[0],
                cfg.ankle_shift_x_m[1],
                cfg.ankle_shift_y_m,
            )
        )
        kin = robot.kin
        self._kernel = entry_point(
            contact_feedforward_compiled,
            self._state,
            -1,
            *(0.0,) * 11,
            self._consts,
            kin.leg_momentum,
            kin.sole_jac,
            kin.com_jac,
            np.empty(robot.n_joints),
        )

    def update(
        self,
        com_x: float,
        com_y: float,
        zmp_des_x: float,
        zmp_des_y: float,
        feet: Feet,
        swing_side: str | None,
        frame: SupportFrame,
    ) -> np.ndarray:
        """Feed-forward joint torques (33,) [N m]; ``frame``: the support foot's, whose axes
        the single support's sole has (in double support the feet's mean heading is used).
        The work is :func:`contact_feedforward`'s, compiled; :meth:`update_reference` is
        the same stage in Python (bit for bit, tested; an object uses one of the two: each
        keeps the L̇ filter its own way)."""
        (lx, ly), (rx, ry) = feet.xy["l"], feet.xy["r"]
        return self.update_floats(
            com_x, com_y, zmp_des_x, zmp_des_y, lx, ly, rx, ry, swing_side, frame,
            feet.mid_yaw_rad,
        )  # fmt: skip

    def update_floats(
        self,
        com_x: float,
        com_y: float,
        zmp_des_x: float,
        zmp_des_y: float,
        left_x: float,
        left_y: float,
        right_x: float,
        right_y: float,
        swing_side: str | None,
        frame: SupportFrame,
        mid_yaw_rad: float,
    ) -> np.ndarray:
        """:meth:`update` on the soles' centres and the feet's mean heading as floats."""
        kin = self.robot.kin
        # A fresh array each tick (the servo holds it), filled by the kernel: an array made
        # and returned by numba costs a call into its unpickler (~1-3 µs in the tick).
        tau = np.empty(self.robot.n_joints)
        self._kernel(
            self._state,
            -1 if swing_side is None else 0 if swing_side == "l" else 1,
            com_x,
            com_y,
            zmp_des_x,
            zmp_des_y,
            left_x,
            left_y,
            right_x,
            right_y,
            frame.c,
            frame.s,
            mid_yaw_rad,
            self._consts,
            kin.leg_momentum,
            kin.sole_jac,
            kin.com_jac,
            tau,
        )
        return tau

    def update_reference(
        self,
        com_x: float,
        com_y: float,
        zmp_des_x: float,
        zmp_des_y: float,
        feet: Feet,
        swing_side: str | None,
        frame: SupportFrame,
    ) -> np.ndarray:
        """:meth:`update` in Python: the reference of :func:`contact_feedforward`."""
        cfg = self.config
        loaded: tuple[str, ...]
        if swing_side is not None:
            loaded = ("r",) if swing_side == "l" else ("l",)
        else:
            loaded = ("l", "r")
        foot_frame = (
            frame if len(loaded) == 1 else SupportFrame(feet.mid_yaw_rad)
        )  # the sole's axes, for its CoP limits
        if self._alpha_ldot > 0.0:
            self._filter_angular_momentum_rate(swing_side)
        mg = self.robot.mass_kg * GRAVITY_MPS2
        ldx, ldy = self._ldot_f
        sag, lat = foot_frame.to_local(-ldy / mg, ldx / mg)
        if cfg.angular_momentum_axes == "sagittal":
            lat = 0.0
        return self._torques(
            loaded,
            com_x,
            com_y,
            zmp_des_x,
            zmp_des_y,
            feet,
            foot_frame,
            cop_shift=foot_frame.to_world(sag, lat),
        )

    def _filter_angular_momentum_rate(self, swing_side: str | None) -> None:
        """The swing leg's L̇ about the CoM (x, y): finite difference over one whole-body
        tick, low-passed; 0 in (and no difference across the switches to and from) double
        support, where no leg swings. (Differenced across a switch, the leg's momentum
        appearing or vanishing at once read as 35 cm of CoP shift for one tick.)"""
        a = self._alpha_ldot
        fx, fy = self._ldot_f
        if swing_side is None:
            self._l_prev = None
            self._ldot_f = (fx - a * fx, fy - a * fy)
            return
        lx, ly = self.robot.kin.leg_momentum[0 if swing_side == "l" else 1].tolist()
        if self._l_prev is not None:
            dt = self.config.dt_s * self.config.wholebody_every_ticks
            px, py = self._l_prev
            self._ldot_f = (fx + a * ((lx - px) / dt - fx), fy + a * ((ly - py) / dt - fy))
        self._l_prev = (lx, ly)

    def _torques(
        self,
        loaded: tuple[str, ...],
        cx: float,
        cy: float,
        px: float,
        py: float,
        feet: Feet,
        foot_frame: SupportFrame,
        cop_shift: tuple[float, float] = (0.0, 0.0),
    ) -> np.ndarray:
        """Foot wrenches that realise the desired ZMP p_des: the weight split between the
        loaded feet by where the CoP (p_des + ``cop_shift``, the angular momentum's part)
        lies between them, each foot's CoP shifted (inside its sole, whose axes are
        ``foot_frame``'s) by what the split leaves over, and the LIPM horizontal force
        m ω² (c − p_des)."""
        cfg = self.config
        mass = self.robot.mass_kg
        w2 = mass * self.omega**2
        fx, fy = w2 * (cx - px), w2 * (cy - py)
        px, py = px + cop_shift[0], py + cop_shift[1]
        if len(loaded) == 2:
            lx, ly = feet.xy["l"]
            rx, ry = feet.xy["r"]
            dx, dy = lx - rx, ly - ry
            share_l = ((px - rx) * dx + (py - ry) * dy) / max(dx * dx + dy * dy, 1e-9)
            share_l = min(1.0, max(0.0, share_l))
            sx = share_l * lx + (1.0 - share_l) * rx
            sy = share_l * ly + (1.0 - share_l) * ry
        else:
            share_l = 1.0 if loaded[0] == "l" else 0.0
            sx, sy = feet.xy[loaded[0]]
        lo_x, hi_x = cfg.ankle_shift_x_m
        sag, lat = foot_frame.to_local(px - sx, py - sy)
        res_x, res_y = foot_frame.to_world(
            min(hi_x, max(lo_x, sag)), min(cfg.ankle_shift_y_m, max(-cfg.ankle_shift_y_m, lat))
        )
        robot = self.robot
        kin = robot.kin  # the compiled kinematics of this tick (controller/kinematics.py)
        jac_l = kin.sole_jac[0] if "l" in loaded else _NO_JACOBIAN
        jac_r = kin.sole_jac[1] if "r" in loaded else _NO_JACOBIAN
        # A fresh array each tick (the servo holds it), filled by the kernel: an array made
        # and returned by numba costs a call into its unpickler (~1-3 µs in the tick).
        tau = np.empty(robot.n_joints)
        contact_torques_compiled(
            share_l,
            fx,
            fy,
            mass * GRAVITY_MPS2,
            res_x,
            res_y,
            jac_l,
            jac_r,
            kin.com_jac,
            tau,
        )
        return tau


_NO_JACOBIAN = np.zeros((6, 39))  # read only: a foot not loaded


def contact_torques(
    share_l: float,
    fx: float,
    fy: float,
    fz: float,
    res_x: float,
    res_y: float,
    jac_l: np.ndarray,
    jac_r: np.ndarray,
    jac_com: np.ndarray,
    tau: np.ndarray,
) -> None:
    """τ = m g J_com,z − Σ Jᵀ w over the loaded feet (33,) [N m], written into ``tau`` (the
    reference of
    :data:`contact_torques_compiled`): each loaded sole carries its share of the force
    (fx, fy, fz) at the CoP residual (res_x, res_y) from its origin, as
    `controller.gravity.foot_wrench` and `contact_wrench_torque` compute it. ``jac_l`` /
    ``jac_r``: the soles' 6x39 Jacobians (world-aligned), used where share_l > 0 / < 1 —
    share_l is exactly 1.0 or 0.0 in single support; ``jac_com`` the 3x39 CoM Jacobian."""
    n = jac_com.shape[1]
    jtw = np.zeros(n)
    for side in range(2):
        # the left sole carries share_l, the right one the rest; a sole with no share is
        # not loaded (and its Jacobian not read)
        sh = share_l if side == 0 else 1.0 - share_l
        if sh <= 0.0:
            continue
        jac = jac_l if side == 0 else jac_r
        wfx, wfy, wfz = sh * fx, sh * fy, sh * fz
        w0, w1, w2, w3, w4, w5 = wfx, wfy, wfz, res_y * wfz, -res_x * wfz, res_x * wfy - res_y * wfx
        for j in range(n):
            jtw[j] += (
                w0 * jac[0, j]
                + w1 * jac[1, j]
                + w2 * jac[2, j]
                + w3 * jac[3, j]
                + w4 * jac[4, j]
                + w5 * jac[5, j]
            )
    for j in range(n - 6):
        # the gravity torques of the whole weight fz through the CoM Jacobian
        tau[j] = fz * jac_com[2, j + 6] - jtw[j + 6]


contact_torques_compiled = compiled(contact_torques)


CONTACT_STATE = 5  # L̇ filtered (x, y) [N m]; 1.0 when a previous L is kept; its (x, y)


def contact_feedforward(
    state: np.ndarray,
    swing: int,
    cx: float,
    cy: float,
    px: float,
    py: float,
    lx: float,
    ly: float,
    rx: float,
    ry: float,
    support_c: float,
    support_s: float,
    mid_yaw_rad: float,
    consts: np.ndarray,
    leg_momentum: np.ndarray,
    sole_jac: np.ndarray,
    com_jac: np.ndarray,
    tau: np.ndarray,
) -> None:
    """`ContactFeedforward.update_reference`'s operations in its order, on floats: ``swing``
    -1 (double support), 0 (left swings) or 1; CoM (cx, cy) and desired ZMP (px, py); the
    soles' centres; the support frame's cos / sin; the feet's mean heading; ``consts`` (α of
    the L̇ filter, the whole-body period [s], m g, m ω², 1.0 for L̇'s sagittal part only, the
    ankle shift's x bounds and y half-width); the kinematics' leg momentum, soles' and CoM
    Jacobians; τ into ``tau``; the L̇ filter in ``state`` (:data:`CONTACT_STATE`). Python's
    min / max are spelled out (their order decides which of two equal or NaN values wins).
    The reference of :data:`contact_feedforward_compiled`."""
    alpha, dt, mg, w2 = consts[0], consts[1], consts[2], consts[3]
    # the sole's axes: the support foot's in single support, the mean heading's in double
    if swing < 0:
        c, s = math.cos(mid_yaw_rad), math.sin(mid_yaw_rad)
    else:
        c, s = support_c, support_s
    if alpha > 0.0:  # the swing leg's L̇, low-passed; 0 (decaying) in double support
        fx, fy = state[0], state[1]
        if swing < 0:
            state[2] = 0.0
            state[0], state[1] = fx - alpha * fx, fy - alpha * fy
        else:
            mx, my = leg_momentum[swing, 0], leg_momentum[swing, 1]
            if state[2] != 0.0:
                state[0] = fx + alpha * ((mx - state[3]) / dt - fx)
                state[1] = fy + alpha * ((my - state[4]) / dt - fy)
            state[2], state[3], state[4] = 1.0, mx, my
    x, y = -state[1] / mg, state[0] / mg
    sag, lat = c * x + s * y, -s * x + c * y
    if consts[4] != 0.0:
        lat = 0.0
    shift_x, shift_y = c * sag - s * lat, s * sag + c * lat
    fx, fy = w2 * (cx - px), w2 * (cy - py)
    px, py = px + shift_x, py + shift_y
    if swing < 0:
        dx, dy = lx - rx, ly - ry
        d2 = dx * dx + dy * dy
        if 1e-9 > d2:
            d2 = 1e-9
        share_l = ((px - rx) * dx + (py - ry) * dy) / d2
        if not 0.0 < share_l:  # max(0.0, share_l)
            share_l = 0.0
        if not share_l < 1.0:  # min(1.0, share_l)
            share_l = 1.0
        sx = share_l * lx + (1.0 - share_l) * rx
        sy = share_l * ly + (1.0 - share_l) * ry
    elif swing == 1:  # the left foot carries it all
        share_l, sx, sy = 1.0, lx, ly
    else:
        share_l, sx, sy = 0.0, rx, ry
    ex, ey = px - sx, py - sy
    sag, lat = c * ex + s * ey, -s * ex + c * ey
    lo_x, hi_x, half_y = consts[5], consts[6], consts[7]
    if not lo_x < sag:  # max(lo_x, sag)
        sag = lo_x
    if not sag < hi_x:  # min(hi_x, ...)
        sag = hi_x
    if not -half_y < lat:
        lat = -half_y
    if not lat < half_y:
        lat = half_y
    res_x, res_y = c * sag - s * lat, s * sag + c * lat
    contact_torques_compiled(
        share_l, fx, fy, mg, res_x, res_y, sole_jac[0], sole_jac[1], com_jac, tau
    )


contact_feedforward_compiled = compiled(contact_feedforward)


@on_warm_up
def _warm_up() -> None:
    jac = np.zeros((6, 39))
    for share in (1.0, 0.0, 0.5):
        contact_torques_compiled(
            share, 1.0, 1.0, 1.0, 0.0, 0.0, jac, jac, np.zeros((3, 39)), np.empty(33)
        )
