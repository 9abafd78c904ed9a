"""The quiet whole-body tick's compiled call (controller/walking/quiet_tick.py).

A quiet tick ran six compiled calls from Python (the robot's update, the stepping tick, the
legs, the contact feed-forward, the servo, the leg inputs' packing) with ~25 µs of Python
around them at 2 kHz: the estimate's and the balance's float arithmetic, three wrappers, the
robot's floats read back as a list. :func:`quiet_whole_body` does the same operations, in the
same order, in one call on the stages' own arrays:

- :func:`quiet_estimate`: the robot's update, then the estimate (the CoM velocity filter and
  the CP), the support frame's yaw and its cos / sin, and the balance between MPC solves (the
  plan's first interval interpolated, the CoM reference's step), into one float array;
- the stepping QP's single-support tick (`stepping_tick`, which times itself), built in the
  support frame or on the problem latched at the freeze;
- :func:`quiet_body`: the leg targets, the contact feed-forward and the joint servo.

Each is its own Python reference (compiled from the same source, `controller.jit`): the
callees are the stages' compiled kernels, the glue is plain floats. tests/test_quiet_kernels.py
compares each with its Python and with the stages' own code; tests/test_quiet_tick.py runs
walks with the quiet path against the full one, bit for bit, on every tick.
"""

from __future__ import annotations

import math

import numpy as np

from controller.jit import compiled
from controller.robot import (
    TICK_COM,
    TICK_FLOATS,
    TICK_SOLE_L,
    TICK_SOLE_R,
    TICK_VCOM,
    robot_update_compiled,
)
from controller.walking.contact import contact_feedforward_compiled
from controller.walking.leg_targets import (
    _COM_REF,
    _F_DES,
    _LIFTOFF,
    _MID_YAW,
    _T_SSP,
    _T_SW,
    _TARGET_YAW,
    _VCOM_F,
    _VCOM_REF,
    _wrap,
    leg_targets_compiled,
)
from controller.walking.servo import servo_torque_compiled
from controller.walking.stepping_tick import stepping_tick_compiled

# `cap`, what a full tick leaves for the quiet ticks after it (`QuietTick.capture`): the CoM
# velocity filter's α, the estimate's ω [1/s], the support (0: the feet's mean heading, 1: the
# left foot's, 2: the right's), the MPC plan's start [s] and sample time [s], its first
# interval's desired ZMP, ZMP reference and CP reference (x0, y0, x1, y1 each) [m], the
# balance's ω [1/s], the whole-body period [s].
CAP_ALPHA, CAP_OMEGA_EST, CAP_SUPPORT, CAP_T0, CAP_TS = 0, 1, 2, 3, 4
CAP_ZMP_DES, CAP_ZMP_REF, CAP_CP_REF, CAP_OMEGA_BAL, CAP_DT = 5, 9, 13, 17, 18
# ... and for :func:`quiet_whole_body`: the phase's start and duration [s]; the stepping tick's
# mode (0: none, 1: built this tick, 2: the problem latched at the freeze), the latched
# problem's frame (cos, sin), the step's inputs (support xy, planned landing xy, ΔF₁, predicted
# and reference CP at the SSP's end, lift-off xy [m]), the nominal SSP [s]; the swing (0 left,
# 1 right, -1 none), its lift-off (x, y [m], yaw [rad]) and the landing's planned yaw [rad].
CAP_PHASE_START, CAP_T_SSP, CAP_STEP_MODE, CAP_FIX_COS, CAP_FIX_SIN = 19, 20, 21, 22, 23
CAP_STEP_INPUTS, CAP_T_NOM, CAP_SWING, CAP_LIFTOFF, CAP_TARGET_YAW = 24, 36, 37, 38, 41
CAP_FLOATS = 42
STEP_NONE, STEP_BUILD, STEP_LATCHED = 0.0, 1.0, 2.0
# `res`, what :func:`quiet_estimate` gives: the robot's TICK_FLOATS first, then these (the
# filtered CoM velocity, the CP, the feet's mean heading, the support frame's yaw, cos and
# sin, the desired ZMP, the ZMP and CP references, the CoM reference and its velocity).
(
    RES_VCOM_F, RES_CP, RES_MID_YAW, RES_YAW, RES_COS, RES_SIN,
    RES_ZMP_DES, RES_ZMP_REF, RES_CP_REF, RES_COM_REF, RES_VCOM_REF,
) = (TICK_FLOATS + i for i in (0, 2, 4, 5, 6, 7, 8, 10, 12, 14, 16))  # fmt: skip
RES_FLOATS = TICK_FLOATS + 18
assert RES_VCOM_REF + 2 == RES_FLOATS


def quiet_estimate(
    qpos: np.ndarray,
    qvel: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    ints: np.ndarray,
    floats: np.ndarray,
    out: np.ndarray,
    at: np.ndarray,
    e: np.ndarray,
    cap: np.ndarray,
    t: float,
    vcom_f_x: float,
    vcom_f_y: float,
    com_ref_x: float,
    com_ref_y: float,
    res: np.ndarray,
) -> None:
    """Stages 1 and 2 of a quiet tick at time ``t``: `Robot.update`'s work on the state
    (``q`` ... ``e``: the robot's arrays, as `robot_update` takes them), then
    `Estimator.update`'s and `Balance.update`'s arithmetic (between solves) from the filter's
    and the CoM reference's last values, with ``cap`` (:data:`CAP_FLOATS`); into ``res``
    (:data:`RES_FLOATS`). Writes no stage's state but the robot's."""
    robot_update_compiled(qpos, qvel, q, v, ints, floats, out, at, e)
    for i in range(TICK_FLOATS):
        res[i] = e[i]
    cx, cy = e[TICK_COM], e[TICK_COM + 1]
    vx, vy = e[TICK_VCOM], e[TICK_VCOM + 1]
    yaw_l, yaw_r = e[TICK_SOLE_L + 2], e[TICK_SOLE_R + 2]
    mid_yaw = yaw_l + 0.5 * _wrap(yaw_r - yaw_l)  # (mean_yaw)
    # the estimate: the CoM velocity low-passed, the CP
    a = cap[CAP_ALPHA]
    fx = vcom_f_x + a * (vx - vcom_f_x)
    fy = vcom_f_y + a * (vy - vcom_f_y)
    omega = cap[CAP_OMEGA_EST]
    xix, xiy = cx + fx / omega, cy + fy / omega
    # the support frame (support_frame)
    support = cap[CAP_SUPPORT]
    yaw = mid_yaw if support == 0.0 else yaw_l if support == 1.0 else yaw_r
    # balance between solves: the plan's first interval, the CoM reference's step
    m = (t - cap[CAP_T0]) / cap[CAP_TS]
    m = m if m > 0.0 else 0.0  # Python's max(0.0, m)
    frac = m if m < 1.0 else 1.0  # and min(1.0, ...)
    p, z, r = CAP_ZMP_DES, CAP_ZMP_REF, CAP_CP_REF
    pdx = cap[p] + frac * (cap[p + 2] - cap[p])
    pdy = cap[p + 1] + frac * (cap[p + 3] - cap[p + 1])
    zrx = cap[z] + frac * (cap[z + 2] - cap[z])
    zry = cap[z + 1] + frac * (cap[z + 3] - cap[z + 1])
    crx = cap[r] + frac * (cap[r + 2] - cap[r])
    cry = cap[r + 1] + frac * (cap[r + 3] - cap[r + 1])
    w, dt = cap[CAP_OMEGA_BAL], cap[CAP_DT]
    gx = com_ref_x + dt * w * (crx - com_ref_x)
    gy = com_ref_y + dt * w * (cry - com_ref_y)
    res[RES_VCOM_F], res[RES_VCOM_F + 1], res[RES_CP], res[RES_CP + 1] = fx, fy, xix, xiy
    res[RES_MID_YAW], res[RES_YAW] = mid_yaw, yaw
    res[RES_COS], res[RES_SIN] = math.cos(yaw), math.sin(yaw)
    res[RES_ZMP_DES], res[RES_ZMP_DES + 1] = pdx, pdy
    res[RES_ZMP_REF], res[RES_ZMP_REF + 1] = zrx, zry
    res[RES_CP_REF], res[RES_CP_REF + 1] = crx, cry
    res[RES_COM_REF], res[RES_COM_REF + 1] = gx, gy
    res[RES_VCOM_REF], res[RES_VCOM_REF + 1] = w * (crx - gx), w * (cry - gy)


quiet_estimate_compiled = compiled(quiet_estimate)


def quiet_body(
    e: np.ndarray,
    res: np.ndarray,
    swing: int,
    contact_l: bool,
    contact_r: bool,
    refresh: bool,
    liftoff_x: float,
    liftoff_y: float,
    liftoff_yaw_rad: float,
    f_des_x: float,
    f_des_y: float,
    t_sw_s: float,
    t_ssp_s: float,
    target_yaw_rad: float,
    leg_inputs: np.ndarray,
    leg_consts: np.ndarray,
    hold: np.ndarray,
    q_stand: np.ndarray,
    q_ref: np.ndarray,
    qd_ref: np.ndarray,
    contact_state: np.ndarray,
    contact_consts: np.ndarray,
    leg_momentum: np.ndarray,
    sole_jac: np.ndarray,
    com_jac: np.ndarray,
    tau_ff: np.ndarray,
    kp: np.ndarray,
    kd: np.ndarray,
    qpos: np.ndarray,
    qvel: np.ndarray,
    tau: np.ndarray,
) -> None:
    """Stages 4-6 of a quiet tick, from :func:`quiet_estimate`'s ``res`` and the robot's
    floats ``e``: `LegTargets.update_floats` (its inputs packed into ``leg_inputs``, q_ref
    the stand pose and then the legs' rows, ``qd_ref`` refreshed with ``refresh``; ``swing``
    0 left, 1 right, -1 none), `ContactFeedforward.update_floats` into ``tau_ff`` and
    `Servo.track`'s torque into ``tau``."""
    fx, fy, mid_yaw = res[RES_VCOM_F], res[RES_VCOM_F + 1], res[RES_MID_YAW]
    x = leg_inputs
    x[_MID_YAW] = mid_yaw
    x[_COM_REF], x[_COM_REF + 1] = res[RES_COM_REF], res[RES_COM_REF + 1]
    x[_VCOM_REF], x[_VCOM_REF + 1] = res[RES_VCOM_REF], res[RES_VCOM_REF + 1]
    x[_VCOM_F], x[_VCOM_F + 1] = fx, fy
    x[_LIFTOFF], x[_LIFTOFF + 1], x[_LIFTOFF + 2] = liftoff_x, liftoff_y, liftoff_yaw_rad
    x[_F_DES], x[_F_DES + 1] = f_des_x, f_des_y
    x[_T_SW], x[_T_SSP], x[_TARGET_YAW] = t_sw_s, t_ssp_s, target_yaw_rad
    for j in range(q_stand.shape[0]):
        q_ref[j] = q_stand[j]
    leg_targets_compiled(
        e, x, leg_consts, swing, contact_l, contact_r, refresh, hold, q_ref, qd_ref
    )
    contact_feedforward_compiled(
        contact_state, swing, e[TICK_COM], e[TICK_COM + 1], res[RES_ZMP_DES],
        res[RES_ZMP_DES + 1], e[TICK_SOLE_L], e[TICK_SOLE_L + 1], e[TICK_SOLE_R],
        e[TICK_SOLE_R + 1], res[RES_COS], res[RES_SIN], mid_yaw, contact_consts, leg_momentum,
        sole_jac, com_jac, tau_ff,
    )  # fmt: skip
    servo_torque_compiled(kp, kd, q_ref, qd_ref, tau_ff, False, 0.0, qpos, qvel, tau)


quiet_body_compiled = compiled(quiet_body)


def quiet_whole_body(
    qpos: np.ndarray,
    qvel: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    ints: np.ndarray,
    floats: np.ndarray,
    out: np.ndarray,
    at: np.ndarray,
    e: np.ndarray,
    cap: np.ndarray,
    t: float,
    vcom_f_x: float,
    vcom_f_y: float,
    com_ref_x: float,
    com_ref_y: float,
    f_des_x: float,
    f_des_y: float,
    contact_l: bool,
    contact_r: bool,
    refresh: bool,
    step_consts: np.ndarray,
    step_weights: tuple[float, float, float, float, float, float, float],
    problem: np.ndarray,
    step_out: np.ndarray,
    latched: np.ndarray,
    leg_inputs: np.ndarray,
    leg_consts: np.ndarray,
    hold: np.ndarray,
    q_stand: np.ndarray,
    q_ref: np.ndarray,
    qd_ref: np.ndarray,
    contact_state: np.ndarray,
    contact_consts: np.ndarray,
    leg_momentum: np.ndarray,
    sole_jac: np.ndarray,
    com_jac: np.ndarray,
    tau_ff: np.ndarray,
    kp: np.ndarray,
    kd: np.ndarray,
    tau: np.ndarray,
    res: np.ndarray,
) -> bool:
    """A whole quiet tick's compiled work in one call: :func:`quiet_estimate`, then the
    stepping tick (`stepping_tick`, as `StepAdjuster._stepping_qp` calls it: built from the
    step's inputs in the support frame, or on the ``latched`` problem in its own frame), then
    :func:`quiet_body` with the swing's target: the stepping tick's landing when it built the
    problem, else (``f_des_x``, ``f_des_y``), the adjuster's. False when the closed form found
    no optimum (``step_out`` untouched, as `stepping_tick` leaves it): nothing after the
    stepping tick was written, the caller runs the full tick."""
    quiet_estimate_compiled(
        qpos, qvel, q, v, ints, floats, out, at, e, cap, t, vcom_f_x, vcom_f_y, com_ref_x,
        com_ref_y, res,
    )  # fmt: skip
    t_sw = t - cap[CAP_PHASE_START]
    t_ssp = cap[CAP_T_SSP]
    mode = cap[CAP_STEP_MODE]
    fdx, fdy = f_des_x, f_des_y
    if mode != STEP_NONE:
        i = CAP_STEP_INPUTS
        sx, sy = cap[i], cap[i + 1]
        xix, xiy = res[RES_CP], res[RES_CP + 1]
        t_nom = cap[CAP_T_NOM]
        if mode == STEP_LATCHED:
            for j in range(problem.shape[0]):
                problem[j] = latched[j]
            ok = stepping_tick_compiled(
                False, cap[CAP_FIX_COS], cap[CAP_FIX_SIN], sx, sy, 0.0, 0.0, 0.0, 0.0, 0.0,
                0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, xix, xiy, t_sw, t_nom, step_consts,
                step_weights, problem, step_out,
            )  # fmt: skip
        else:
            sw = TICK_SOLE_L if cap[CAP_SWING] == 0.0 else TICK_SOLE_R
            ok = stepping_tick_compiled(
                True, res[RES_COS], res[RES_SIN], sx, sy, cap[i + 2], cap[i + 3], cap[i + 4],
                cap[i + 5], cap[i + 6], cap[i + 7], cap[i + 8], cap[i + 9], e[sw], e[sw + 1],
                cap[i + 10], cap[i + 11], t_sw / t_ssp, xix, xiy, t_sw, t_nom, step_consts,
                step_weights, problem, step_out,
            )  # fmt: skip
        if not ok:
            return False
        if mode == STEP_BUILD:
            fdx, fdy = step_out[0], step_out[1]
    swing = int(cap[CAP_SWING])
    if swing >= 0:
        o = CAP_LIFTOFF
        ox, oy, oyaw, leg_t_sw, leg_t_ssp = cap[o], cap[o + 1], cap[o + 2], t_sw, t_ssp
    else:
        ox = oy = oyaw = fdx = fdy = leg_t_sw = 0.0
        leg_t_ssp = 1.0
    quiet_body_compiled(
        e, res, swing, contact_l, contact_r, refresh, ox, oy, oyaw, fdx, fdy, leg_t_sw,
        leg_t_ssp, cap[CAP_TARGET_YAW], leg_inputs, leg_consts, hold, q_stand, q_ref, qd_ref,
        contact_state, contact_consts, leg_momentum, sole_jac, com_jac, tau_ff, kp, kd, qpos,
        qvel, tau,
    )  # fmt: skip
    return True


quiet_whole_body_compiled = compiled(quiet_whole_body)
