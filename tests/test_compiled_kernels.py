"""Each compiled kernel (controller/jit.py) against the Python it replaces, on random inputs.

The compiled code runs the reference's own source without fastmath, so most kernels agree bit
for bit; the leg IK differs by an ulp now and then (CPython's math.hypot is not the C
library's), hence its 1e-12 rad. The contact feed-forward is also checked against the older
array code (controller/gravity.py) on the real model's Jacobians, and pinocchio stays the
reference for the IK (tests/test_ik.py round-trips its forward kinematics).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from controller import stepping
from controller.assets import (
    FOOT_FT_IN_ANKLE_M,
    HIP_IN_PELVIS_M,
    SHANK_M,
    SOLE_IN_ANKLE_M,
    THIGH_M,
)
from controller.gravity import contact_wrench_torque, foot_wrench
from controller.ik import (
    ankle_pose_compiled,
    ankle_pose_flat,
    leg_ik_closed_form,
    leg_ik_compiled,
    rot_z_rows,
)
from controller.joint_pd import gains_for, pd_torque
from controller.robot import (
    Robot,
    leg_momentum_xy,
    leg_momentum_xy_compiled,
    to_pinocchio_into,
    to_pinocchio_into_compiled,
)
from controller.stepping import SteppingQp
from controller.swing import swing_pose_compiled, swing_pose_floats
from controller.types import Measurement
from controller.walking.config import WalkingConfig
from controller.walking.contact import contact_torques, contact_torques_compiled
from controller.walking.estimate import measured_zmp
from controller.walking.leg_targets import (
    LegTargets,
    leg_joint_refs,
    leg_joint_refs_compiled,
    pelvis_ahead,
    pelvis_ahead_compiled,
)
from controller.walking.servo import servo_torque, servo_torque_compiled
from tests.test_stepping import OMEGA, _random_case

N = 500


def _rows(m: np.ndarray) -> tuple:
    return tuple(tuple(r) for r in m.tolist())


def _floats(v) -> tuple:
    return tuple(float(x) for x in v)


def _pelvis(rng) -> tuple:
    pos = _floats(rng.uniform(-0.1, 0.1, 3) + (0.0, 0.0, 0.9))
    return pos, _rows(pin.rpy.rpyToMatrix(*rng.uniform(-0.3, 0.3, 3)))


def _sole(rng, side: str) -> tuple:
    y = 0.1 if side == "l" else -0.1
    return _floats(rng.uniform(-0.2, 0.2, 4) + (0.0, y, 0.05, 0.0))


@pytest.mark.parametrize("side", ["l", "r"])
def test_leg_ik_compiled_matches_python(side):
    rng = np.random.default_rng(16)
    worst, n_exact = 0.0, 0
    for _ in range(N):
        pos, rot = _pelvis(rng)
        a_pos, a_rot = ankle_pose_flat(*_sole(rng, side), SOLE_IN_ANKLE_M)
        args = (HIP_IN_PELVIS_M[side], THIGH_M, SHANK_M, pos, rot, a_pos, a_rot)
        ref, fast = leg_ik_closed_form(*args), leg_ik_compiled(*args)
        worst = max(worst, float(np.max(np.abs(np.subtract(ref, fast)))))
        n_exact += ref == fast
    assert worst <= 1e-12
    assert n_exact >= 0.9 * N  # an ulp apart only now and then
    print(f"leg IK: {n_exact}/{N} bit for bit, worst {worst:.1e} rad")


def test_flat_ankle_pose_swing_pose_and_pelvis_ahead_compiled_are_bit_for_bit():
    rng = np.random.default_rng(17)
    for _ in range(N):
        sole = _floats(rng.uniform(-1.0, 1.0, 4))
        assert ankle_pose_compiled(*sole, SOLE_IN_ANKLE_M) == ankle_pose_flat(
            *sole, SOLE_IN_ANKLE_M
        )
        # before lift-off, during, after touch-down
        swing = (float(rng.uniform(-0.1, 0.7)), float(rng.uniform(0.3, 0.7)))
        swing += _floats(rng.uniform(-1.0, 1.0, 6)) + (0.055,)
        assert swing_pose_compiled(*swing) == swing_pose_floats(*swing)
        pos, rot = _pelvis(rng)
        twist = _floats(rng.normal(0.0, 1.0, 6))
        assert pelvis_ahead_compiled(pos, rot, twist, 0.005) == pelvis_ahead(pos, rot, twist, 0.005)


def _leg_refs(fn, side, now, sole_now, nxt, sole_next, refresh):  # noqa: ANN001, ANN202
    """One leg's joint references by `fn` (a leg_joint_refs variant) into fresh q / qd filled
    with 7.0, so the entries it leaves untouched show."""
    lo = 0 if side == "l" else 6
    q, qd = np.full(33, 7.0), np.full(33, 7.0)
    fn(
        HIP_IN_PELVIS_M[side], THIGH_M, SHANK_M, SOLE_IN_ANKLE_M,
        now, sole_now, nxt, sole_next, 0.005, refresh, lo, q, qd,
    )  # fmt: skip
    return q, qd


@pytest.mark.parametrize("refresh", [True, False])
def test_leg_joint_refs_compiled_matches_python(refresh):
    rng = np.random.default_rng(18)
    worst = 0.0
    for _ in range(N):
        side = "l" if rng.uniform() < 0.5 else "r"
        lo = 0 if side == "l" else 6
        now, nxt = _pelvis(rng), _pelvis(rng)
        sole_now, sole_next = _sole(rng, side), _sole(rng, side)
        (q_ref, qd_ref), (q_fast, qd_fast) = (
            _leg_refs(fn, side, now, sole_now, nxt, sole_next, refresh)
            for fn in (leg_joint_refs, leg_joint_refs_compiled)
        )
        # only the leg's six entries are written, the velocity only on a refresh
        untouched = np.ones(33, dtype=bool)
        untouched[lo : lo + 6] = False
        assert np.all(q_fast[untouched] == 7.0) and np.all(qd_fast[untouched] == 7.0)
        assert np.all(qd_fast[lo : lo + 6] != 7.0) == refresh
        worst = max(worst, float(np.max(np.abs(q_fast - q_ref))))
        # a velocity is a difference over h = 5 ms: an ulp of the angles is 200 ulp of it
        worst = max(worst, 0.005 * float(np.max(np.abs(qd_fast - qd_ref))))
    assert worst <= 1e-12


def test_the_leg_stage_calls_the_same_machine_code_without_dispatch():
    """LegTargets calls its kernels' entry points (controller/jit.py `entry_point`): the same
    code as the dispatchers, bit for bit; arguments of another structure are refused."""
    legs = LegTargets(WalkingConfig(), np.zeros(33), 0.9)
    rng = np.random.default_rng(23)
    for _ in range(100):
        side = "l" if rng.uniform() < 0.5 else "r"
        swing = _floats(rng.uniform(0.0, 0.6, 2)) + _floats(rng.uniform(-1.0, 1.0, 6))
        swing += (0.055,)
        assert legs._swing_pose(*swing) == swing_pose_compiled(*swing)
        pos, rot = _pelvis(rng)
        twist = _floats(rng.normal(0.0, 1.0, 6))
        assert legs._pelvis_ahead(pos, rot, twist, 0.005) == pelvis_ahead_compiled(
            pos, rot, twist, 0.005
        )
        now, nxt = _pelvis(rng), _pelvis(rng)
        sole_now, sole_next = _sole(rng, side), _sole(rng, side)
        (q_a, qd_a), (q_b, qd_b) = (
            _leg_refs(fn, side, now, sole_now, nxt, sole_next, True)
            for fn in (legs._leg_joint_refs, leg_joint_refs_compiled)
        )
        assert np.array_equal(q_a, q_b) and np.array_equal(qd_a, qd_b)
    with pytest.raises(TypeError):
        legs._swing_pose(0.1, 0.6, 0.0, 0.1, 0.1, 0.1, 0.0, 0.0, (0.055,))
    with pytest.raises(TypeError):  # a 3-tuple pelvis position of 2
        legs._pelvis_ahead((0.0, 0.9), rot_z_rows(0.0), (0.0,) * 6, 0.005)


@pytest.fixture(scope="module")
def robot_states():
    """Real model states: the stand keyframe's joints plus noise, a tilted floating base."""
    robot = Robot()
    rng = np.random.default_rng(19)
    states = []
    for _ in range(20):
        qpos = np.zeros(40)
        qpos[2] = 0.9
        quat = pin.Quaternion(pin.rpy.rpyToMatrix(*rng.uniform(-0.2, 0.2, 3)))
        qpos[3:7] = (quat.w, quat.x, quat.y, quat.z)
        qpos[7:] = rng.uniform(-0.4, 0.4, 33)
        states.append((qpos, rng.normal(0.0, 0.5, 39)))
    return robot, states


def test_contact_torques_compiled_matches_python_and_the_array_code(robot_states):
    robot, states = robot_states
    rng = np.random.default_rng(20)
    worst_ref, worst_old = 0.0, 0.0
    for qpos, qvel in states:
        robot.update(qpos, qvel)
        jac_l, jac_r = robot.frame_jacobian("l_sole_site"), robot.frame_jacobian("r_sole_site")
        jac_com = robot.com_jacobian_cached()
        for share_l in (1.0, 0.0, *rng.uniform(0.0, 1.0, 5)):
            fx, fy = rng.normal(0.0, 100.0, 2)
            fz = robot.mass_kg * 9.81
            res = rng.uniform(-0.05, 0.05, 2)
            args = (float(share_l), float(fx), float(fy), fz, float(res[0]), float(res[1]))
            args += (jac_l, jac_r, jac_com)
            fast, ref = np.full(33, np.nan), np.full(33, np.nan)  # every entry is written
            contact_torques_compiled(*args, fast)
            contact_torques(*args, ref)
            worst_ref = max(worst_ref, float(np.max(np.abs(fast - ref))))
            # the controller's code before it was compiled: Σ Jᵀ w on foot wrenches
            frames, wrenches = [], []
            for frame, sh in (("l_sole_site", share_l), ("r_sole_site", 1.0 - share_l)):
                if sh > 0.0:
                    frames.append(frame)
                    wrenches.append(foot_wrench((sh * fx, sh * fy, sh * fz), res))
            old = contact_wrench_torque(robot, frames, wrenches)
            worst_old = max(worst_old, float(np.max(np.abs(fast - old) / (1.0 + np.abs(old)))))
    assert worst_ref <= 1e-12  # the same sums in the same order (0 measured)
    assert worst_old <= 1e-12
    print(f"contact torques: vs Python {worst_ref:.1e} N m, vs the array code {worst_old:.1e}")


def test_servo_torque_compiled_is_pd_torque_bit_for_bit():
    kp, kd = gains_for(Robot().joint_names)
    rng = np.random.default_rng(21)
    for _ in range(N):
        q_ref, qd_ref, tau_ff = rng.normal(0.0, 1.0, (3, 33))
        qpos, qvel = rng.normal(0.0, 1.0, 40), rng.normal(0.0, 1.0, 39)
        dt = float(rng.uniform(0.0, 0.002))
        track = pd_torque(kp, kd, q_ref, qpos[7:], qvel[6:] - qd_ref, tau_ff)
        hold = pd_torque(kp, kd, q_ref + dt * qd_ref, qpos[7:], qvel[6:] - qd_ref, tau_ff)
        for is_hold, want in ((False, track), (True, hold)):
            args = (kp, kd, q_ref, qd_ref, tau_ff, is_hold, dt, qpos, qvel)
            fast, ref = np.full(33, np.nan), np.full(33, np.nan)  # every entry is written
            servo_torque_compiled(*args, fast)
            servo_torque(*args, ref)
            assert np.array_equal(fast, want) and np.array_equal(ref, want)


def test_servo_stage_reads_arrays_of_any_layout():
    """`Servo.track` / `hold` call the kernel's machine code typed for any layout: strided
    views of the references and the state give what their contiguous copies give (and what
    `pd_torque` gives)."""
    from controller.walking.servo import Servo

    names = Robot().joint_names
    kp, kd = gains_for(names)
    rng = np.random.default_rng(22)
    for _ in range(50):
        refs = rng.normal(0.0, 1.0, (33, 3, 2))  # [:, i, 0]: strided columns
        qpos, qvel = rng.normal(0.0, 1.0, (40, 2)), rng.normal(0.0, 1.0, (39, 2))
        q_ref, qd_ref, tau_ff = (refs[:, i, 0] for i in range(3))
        strided = Measurement(0.0, qpos[:, 0], qvel[:, 0])
        dense = Measurement(0.0, qpos[:, 0].copy(), qvel[:, 0].copy())
        servo_a, servo_b = Servo(names), Servo(names)
        got = servo_a.track(strided, q_ref, qd_ref, tau_ff).torque
        want = servo_b.track(dense, q_ref.copy(), qd_ref.copy(), tau_ff.copy()).torque
        assert np.array_equal(got, want)
        pd = pd_torque(kp, kd, q_ref, qpos[7:, 0], qvel[6:, 0] - qd_ref, tau_ff)
        assert np.array_equal(got, pd)
        later = Measurement(0.001, qpos[:, 0], qvel[:, 0])
        held = servo_a.hold(later).torque
        assert np.array_equal(held, servo_b.hold(Measurement(0.001, dense.qpos, dense.qvel)).torque)


def test_to_pinocchio_compiled_is_bit_for_bit_and_pinocchio_agrees(robot_states):
    robot, states = robot_states
    q, v = np.full(40, np.nan), np.full(39, np.nan)  # the compiled kernel writes every entry
    for qpos, qvel in states:
        to_pinocchio_into_compiled(qpos, qvel, q, v)
        q_ref, v_ref = np.full(40, np.nan), np.full(39, np.nan)
        to_pinocchio_into(qpos, qvel, q_ref, v_ref)
        assert np.array_equal(q, q_ref) and np.array_equal(v, v_ref)
        assert np.array_equal(Robot.to_pinocchio(qpos, qvel)[1], v)
        # Robot.update converts into the robot's own arrays, the same values
        robot.update(qpos, qvel)
        assert np.array_equal(robot.q, q) and np.array_equal(robot.v, v)
        # pinocchio's quaternion: the base velocity in the base frame is Rᵀ v_world
        rot = pin.Quaternion(*q[3:7][[3, 0, 1, 2]]).toRotationMatrix()
        np.testing.assert_allclose(v[:3], rot.T @ qvel[:3], atol=1e-12)


def test_leg_momentum_compiled_is_the_python_and_near_numpys_product(robot_states):
    """The swing leg's angular momentum: the kernel sums the 2x6 product in joint order, as
    its Python reference does (bit for bit); numpy's matmul sums in its own order, so the
    two differ in the last bit now and then, never more (the real model's centroidal map on
    random states, velocities scaled up to 10x)."""
    robot, states = robot_states
    worst = 0.0
    for qpos, qvel in states:
        for scale in (1.0, 10.0):
            robot.update(qpos, scale * qvel)
            ag = pin.computeCentroidalMap(robot.model, robot.data, robot.q)
            for side, lo in (("l", 6), ("r", 12)):
                fast = leg_momentum_xy_compiled(ag, robot.v, lo)
                assert fast == leg_momentum_xy(ag, robot.v, lo)
                assert robot.leg_angular_momentum_xy(side) == fast
                by_numpy = (ag[3:5, lo : lo + 6] @ robot.v[lo : lo + 6]).tolist()
                size = np.abs(ag[3:5, lo : lo + 6] * robot.v[lo : lo + 6]).sum(axis=1)
                err = np.abs(np.subtract(fast, by_numpy)) / np.maximum(size, 1e-300)
                worst = max(worst, float(err.max()))
    assert worst < 1e-15  # relative to the sum of the terms' sizes: rounding only


def _measured_zmp_arrays(robot, meas) -> np.ndarray:
    """`measured_zmp` as it was, on pinocchio's SE3 and numpy 3-vectors (the reference)."""
    d = FOOT_FT_IN_ANKLE_M[2] - SOLE_IN_ANKLE_M[2]
    num, fz_sum = np.zeros(2), 0.0
    for side, w, touching in (
        ("l", meas.wrench_left, meas.contact_left),
        ("r", meas.wrench_right, meas.contact_right),
    ):
        if not touching or w[2] < 10.0:
            continue
        px, py = -(w[4] + d * w[0]) / w[2], (w[3] - d * w[1]) / w[2]
        pose = robot.frame_pose(f"{side}_foot")
        site = pose.translation + pose.rotation @ np.array(FOOT_FT_IN_ANKLE_M)
        num += w[2] * (site[:2] + (pose.rotation @ np.array([px, py, 0.0]))[:2])
        fz_sum += w[2]
    return num / fz_sum if fz_sum > 0 else np.full(2, np.nan)


def test_measured_zmp_in_floats_matches_the_array_code(robot_states):
    robot, states = robot_states
    rng = np.random.default_rng(22)
    worst, n_loaded = 0.0, 0
    for qpos, qvel in states:
        robot.update(qpos, qvel)
        for contacts in ((True, True), (True, False), (False, True), (False, False)):
            wl, wr = rng.normal(0.0, 20.0, (2, 6)) + (0.0, 0.0, 300.0, 0.0, 0.0, 0.0)
            if rng.uniform() < 0.2:
                wl[2] = 5.0  # below the 10 N a loaded foot needs
            meas = Measurement(0.0, qpos, qvel, wl, wr, *contacts)
            fast, ref = measured_zmp(robot, meas), _measured_zmp_arrays(robot, meas)
            assert np.array_equal(np.isnan(fast), np.isnan(ref))
            if not np.isnan(ref).any():
                n_loaded += 1
                worst = max(worst, float(np.max(np.abs(fast - ref))))
    assert n_loaded > 20
    assert worst <= 1e-12  # the same sums, the rotations in another order
    print(f"measured ZMP: floats vs arrays {worst:.1e} m")


def test_stepping_closed_form_compiled_is_the_python_bit_for_bit(monkeypatch):
    rng = np.random.default_rng(22)
    n_found = 0
    for _ in range(1000):
        cfg, args = _random_case(rng)
        qp = SteppingQp(cfg, OMEGA)
        fast = qp.solve(*args)
        with monkeypatch.context() as patch:
            patch.setattr(qp, "_closed_form", stepping._closed_form)
            ref = qp.solve(*args)
        assert (fast.found, fast.status) == (ref.found, ref.status)
        assert np.array_equal(fast.step_xy, ref.step_xy)
        assert np.array_equal(fast.offset_xy, ref.offset_xy)
        assert fast.tau == ref.tau or (math.isnan(fast.tau) and math.isnan(ref.tau))
        n_found += fast.found
    assert n_found >= 500  # most instances are feasible: the comparison is not vacuous


def test_contact_bits_compiled_is_the_python_on_random_lists_and_the_real_contact_view():
    """Who touches the floor (app/core/sim.py): the kernel ORs the geoms' bits as its Python
    reference does, on random contact lists (none, one, many) and on MuJoCo's own strided
    view of a walking robot's contacts, where it must say both feet."""
    from app.core.sim import CONTACT_LEFT, CONTACT_RIGHT, Sim, contact_bits, contact_bits_compiled

    rng = np.random.default_rng(7)
    geom_bit = rng.choice([0, 1, 2, 4], size=60).astype(np.int64)
    for ncon in (0, 1, 2, 16, 40):
        pairs = rng.integers(0, 60, size=(ncon, 2)).astype(np.int32)
        strided = np.zeros((ncon, 5), dtype=np.int32)[:, 1:3]  # MuJoCo's view is strided
        strided[:] = pairs
        expected = contact_bits(pairs, geom_bit)
        assert contact_bits_compiled(pairs, geom_bit) == expected
        assert contact_bits_compiled(strided, geom_bit) == expected
    # Both layouts of MuJoCo's contact view are compiled when a Sim is built, none in a tick
    # (a process of its own: here the lists above compiled them already)
    import subprocess
    import sys

    code = (
        "from app.core.sim import Sim, contact_bits_compiled as k; Sim(); "
        "print(sorted({s[0].layout for s in k.signatures}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "['A', 'C']"
    sim = Sim()
    for _ in range(200):  # standing on both feet, under gravity only for 0.1 s
        sim.step(np.zeros(sim.model.nu))
    view = sim.data.contact.geom
    assert sim.data.ncon > 0 and not view.flags["C_CONTIGUOUS"]
    bits = contact_bits_compiled(view, sim._geom_bit)
    assert bits == contact_bits(view, sim._geom_bit)
    assert bits & CONTACT_LEFT and bits & CONTACT_RIGHT
    assert sim.foot_contacts() == (True, True)


def test_read_state_compiled_is_the_python_and_measure_reads_what_mujoco_holds():
    """`Sim.measure` reads the state and both ankle wrenches (negated) by one compiled call:
    the same bytes as its Python reference and as numpy's copies and negation of MuJoCo's
    arrays, on a robot standing under gravity for 0.1 s; the arrays are the measurement's own
    (a later step does not change them)."""
    from app.core.sim import Sim, read_state, read_state_compiled

    sim = Sim()
    for _ in range(200):
        sim.step(np.zeros(sim.model.nu))
    d = sim.data
    a_l, a_r = sim._wrench_adr["l"], sim._wrench_adr["r"]
    fast, slow = np.empty(91), np.empty(91)
    read_state_compiled(d.qpos, d.qvel, d.sensordata, a_l, a_r, fast)
    read_state(d.qpos, d.qvel, d.sensordata, a_l, a_r, slow)
    assert fast.tobytes() == slow.tobytes()
    meas = sim.measure()
    assert meas.qpos.tobytes() == d.qpos.tobytes() and meas.qvel.tobytes() == d.qvel.tobytes()
    assert meas.wrench_left.tobytes() == (-d.sensordata[a_l : a_l + 6]).tobytes()
    assert meas.wrench_right.tobytes() == (-d.sensordata[a_r : a_r + 6]).tobytes()
    assert meas.wrench_left[2] > 100.0 and meas.wrench_right[2] > 100.0  # standing on both
    kept = meas.qpos.copy()
    sim.step(np.zeros(sim.model.nu))
    assert np.array_equal(meas.qpos, kept) and not np.array_equal(d.qpos, kept)


def test_the_leg_stage_kernel_is_its_python_reference_bit_for_bit_through_a_fall():
    """`LegTargets.update` (one compiled call on packed inputs) against
    `update_reference` (the stage in Python), fed the same inputs on every whole-body tick
    of a 2 kHz walk pushed sideways until it falls: the same joint reference and feed-forward
    bytes on every tick, through swings, double supports and stance feet in the air (the
    held-pose branch). Measured: ~8 700 ticks, fall at ~6 s."""
    from app.core.pushes import Push
    from app.core.session import Session, SessionConfig

    push = Push(force_n=350.0, direction_deg=0.0, start_s=3.3, duration_s=0.2)
    session = Session(
        SessionConfig(
            scenario="walk-in-place", method="proposed", wholebody_hz=2000, pushes=(push,)
        )
    )
    walker = session.walker
    assert walker is not None
    ref = LegTargets(walker.config, walker.legs.q_stand, walker.legs._pelvis_z)
    fast = walker.legs.update
    seen = {"ticks": 0, "differ": 0, "stance_in_air": 0, "swing": 0}

    def both(meas, est, phase, bal, adj, target_yaw, ff_tick):  # noqa: ANN001, ANN202
        out = fast(meas, est, phase, bal, adj, target_yaw, ff_tick)
        want = ref.update_reference(meas, est, phase, bal, adj, target_yaw, ff_tick)
        seen["ticks"] += 1
        same = out.q_ref.tobytes() == want.q_ref.tobytes()
        seen["differ"] += not (same and out.qd_ref.tobytes() == want.qd_ref.tobytes())
        seen["swing"] += adj.swing_side is not None
        seen["stance_in_air"] += (adj.swing_side != "l" and not meas.contact_left) or (
            adj.swing_side != "r" and not meas.contact_right
        )
        return out

    walker.quiet = None  # every tick the full one, through the stage under test
    walker.legs.update = both  # type: ignore[method-assign]
    while session.time_s < 7.0 and not session.sim.fallen:
        session.tick()
    assert session.sim.fallen
    assert seen["ticks"] > 5000 and seen["swing"] > 1000 and seen["stance_in_air"] > 20
    assert seen["differ"] == 0


@pytest.mark.parametrize(
    "changes",
    [{}, {"angular_momentum_axes": "both"}, {"angular_momentum_cutoff_hz": 0.0}],
    ids=["paper", "both-axes", "no-ldot"],
)
def test_the_contact_stage_kernel_is_its_python_reference_bit_for_bit_through_a_fall(changes):
    """`ContactFeedforward.update` (one compiled call) against `update_reference` (the stage
    in Python), each its own object with its own L̇ filter, fed the inputs of every
    whole-body tick of a 2 kHz walk pushed sideways until it falls: the same torque bytes on
    every tick, through swings of both legs and double supports; with L̇'s both axes and
    with no L̇ too."""
    import dataclasses

    from app.core.pushes import Push
    from app.core.session import Session, SessionConfig
    from controller.walking.contact import ContactFeedforward

    push = Push(force_n=350.0, direction_deg=0.0, start_s=3.3, duration_s=0.2)
    session = Session(
        SessionConfig(
            scenario="walk-in-place", method="proposed", wholebody_hz=2000, pushes=(push,)
        )
    )
    walker = session.walker
    assert walker is not None
    cfg = dataclasses.replace(walker.config, **changes)
    fast = ContactFeedforward(walker.robot, cfg, walker.omega)
    ref = ContactFeedforward(walker.robot, cfg, walker.omega)
    inner = walker.contact.update
    seen = {"ticks": 0, "differ": 0, "l": 0, "r": 0, None: 0}

    def both(*args):  # noqa: ANN002, ANN202
        got, want = fast.update(*args), ref.update_reference(*args)
        seen["ticks"] += 1
        seen["differ"] += got.tobytes() != want.tobytes()
        seen[args[5]] += 1  # the swing side
        return inner(*args)

    walker.quiet = None  # every tick the full one, through the stage under test
    walker.contact.update = both  # type: ignore[method-assign]
    while session.time_s < 7.0 and not session.sim.fallen:
        session.tick()
    assert session.sim.fallen
    assert seen["ticks"] > 5000 and min(seen["l"], seen["r"], seen[None]) > 500
    assert seen["differ"] == 0


@pytest.mark.parametrize(
    "setup",
    [
        {"method": "proposed"},
        {"method": "proposed", "dsp_scaler": True},
        {"method": "krause"},
        {"method": "proposed", "scenario": "walk", "vx_mps": 0.2, "yaw_rate_radps": 0.3},
    ],
    ids=["proposed", "proposed-dsp", "krause", "proposed-walk-turning"],
)
def test_the_stepping_tick_kernel_is_its_python_reference_bit_for_bit(setup):
    """`StepAdjuster._stepping_qp` (the compiled single-support path) against
    `_stepping_qp_reference` on every single-support tick of a 2 kHz walk pushed sideways
    with 300 N for 0.2 s (in place, or walking forward while turning): from the same adjuster
    state, the same landing bytes, SSP time, status and bounds, and the same latched and
    last problems after. The compiled path takes the ticks where eq. 7 is solved with or
    without b's box (all of them here; 22 % of the DSP scaler run's need the relaxed solve);
    a tick it cannot solve at all goes to the reference by design."""
    from app.core.pushes import Push
    from app.core.session import Session, SessionConfig

    push = Push(force_n=300.0, direction_deg=90.0, start_s=3.4, duration_s=0.2)
    session = Session(SessionConfig(wholebody_hz=2000, pushes=(push,), **setup))
    walker = session.walker
    assert walker is not None
    adj = walker.adjuster
    fast, ref = adj._stepping_qp, adj._stepping_qp_reference
    seen = {"ticks": 0, "differ": 0, "reference_only": 0, "frozen": 0}

    def state() -> tuple:
        return adj._fix_problem, adj._fix_floats.tobytes(), adj.last_problem

    def both(*args):  # noqa: ANN002, ANN202
        before = state()
        fell_back = []
        adj._stepping_qp_reference = lambda *a: fell_back.append(1) or ref(*a)
        got = fast(*args)
        adj._stepping_qp_reference = ref
        after = state()
        adj._fix_problem, adj.last_problem = before[0], before[2]
        adj._fix_floats = np.frombuffer(before[1]).copy()
        want = ref(*args)
        want_state = state()
        seen["ticks"] += 1
        seen["reference_only"] += bool(fell_back)
        seen["frozen"] += args[5]
        same = (
            got[0].tobytes() == want[0].tobytes()
            and got[1:3] == want[1:3]
            and got[4] == want[4]
            and after[0] == want_state[0]
            and after[2] == want_state[2]
        )
        seen["differ"] += not same
        adj._fix_problem, adj.last_problem = after[0], after[2]
        adj._fix_floats = np.frombuffer(after[1]).copy()
        return got

    walker.quiet = None  # every tick the full one, through the stage under test
    adj._stepping_qp = both  # type: ignore[method-assign]
    end_s = 9.0 if setup.get("scenario") == "walk" else 7.0
    while session.time_s < end_s and not session.sim.fallen:
        session.tick()
    assert seen["ticks"] > 2000 and seen["frozen"] > 200
    assert seen["reference_only"] < 0.2 * seen["ticks"]
    assert seen["differ"] == 0, seen
    print(setup, seen, "fell" if session.sim.fallen else "stood")
