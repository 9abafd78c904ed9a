"""The compiled tree kinematics (controller/kinematics.py) against pinocchio, the model, and
against its own Python source: every output the walking tick reads, on random states of the
real TOCABI model (any joint angle, a free base anywhere, any velocity) and on the states of
a real walk."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from app.core.pushes import Push
from app.core.session import Session, SessionConfig
from controller.kinematics import (
    KinematicTree,
    TreeState,
    tree_kinematics,
    tree_kinematics_compiled,
)
from controller.robot import (
    TICK_COM,
    TICK_FLOATS,
    TICK_PELVIS,
    TICK_PELVIS_ROT,
    TICK_SOLE_L,
    TICK_SOLE_R,
    TICK_TWIST,
    TICK_VCOM,
    Robot,
    tick_floats,
)
from controller.walking.estimate import read_feet

SOLES = ("l_sole_site", "r_sole_site")
LEG_V = (6, 12)  # each leg's first velocity index in pinocchio's v


def _random_states(model: pin.Model, n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = np.empty(model.nq)
        q[:3] = rng.normal(0.0, 2.0, 3)
        quat = rng.normal(size=4)
        q[3:7] = quat / np.linalg.norm(quat)  # pinocchio's (x, y, z, w), any orientation
        q[7:] = rng.uniform(-np.pi, np.pi, model.nq - 7)
        out.append((q, rng.normal(0.0, 2.0, model.nv)))
    return out


def _pinocchio(robot: Robot, q: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
    """What the kernel computes, by pinocchio's own calls on a data of its own."""
    m, d = robot.model, robot.model.createData()
    pin.forwardKinematics(m, d, q, v)
    pin.centerOfMass(m, d, q, v)
    pin.computeJointJacobians(m, d, q)
    pin.updateFramePlacements(m, d)
    ag = pin.computeCentroidalMap(m, d, q)
    return {
        "rot": np.array([d.oMi[i].rotation for i in range(m.njoints)]),
        "pos": np.array([d.oMi[i].translation for i in range(m.njoints)]),
        "com": np.array(d.com[0]),
        "vcom": np.array(d.vcom[0]),
        "frames": np.array([d.oMf[robot.frame_ids[n]].homogeneous for n in robot.frame_row]),
        "sole_jac": np.array(
            [pin.getFrameJacobian(m, d, robot.frame_ids[f], pin.LOCAL_WORLD_ALIGNED) for f in SOLES]
        ),
        "com_jac": np.array(pin.jacobianCenterOfMass(m, d, False)),
        "leg_momentum": np.array([ag[3:5, lo : lo + 6] @ v[lo : lo + 6] for lo in LEG_V]),
    }


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot()


def test_every_output_is_pinocchios_to_rounding_on_random_states(robot):
    """200 random states: joint placements, CoM and its velocity, the hot frames, the soles'
    and the CoM's Jacobians to 1e-13 (m, rad, -); the legs' angular momentum to 1e-12 N m s
    (its terms reach ~100 N m s here). Measured worst: 4e-15 / 6e-14."""
    tree = KinematicTree(robot.model, robot.frame_ids, SOLES, ("l_hip_yaw", "r_hip_yaw"))
    state = TreeState(tree)
    worst: dict[str, float] = {}
    for q, v in _random_states(robot.model, 200, seed=3):
        state.out[:] = np.nan  # nothing may be left from the call before
        tree_kinematics_compiled(q, v, tree.ints, tree.floats, state.out)
        ref = _pinocchio(robot, q, v)
        for name, expected in ref.items():
            got = getattr(state, name)
            if name in ("rot", "pos"):
                got, expected = got[1:], expected[1:]  # (the universe is not pinocchio's)
            err = float(np.abs(got - expected).max())
            worst[name] = max(worst.get(name, 0.0), err)
    for name, err in worst.items():
        assert err < (1e-12 if name == "leg_momentum" else 1e-13), (name, err)
    assert set(worst) == {
        "rot",
        "pos",
        "com",
        "vcom",
        "frames",
        "sole_jac",
        "com_jac",
        "leg_momentum",
    }


def test_compiled_is_its_python_source_bit_for_bit(robot):
    """The compiled kernel runs the reference's operations in its order (no fastmath)."""
    tree = KinematicTree(robot.model, robot.frame_ids, SOLES, ("l_hip_yaw", "r_hip_yaw"))
    fast, slow = TreeState(tree), TreeState(tree)
    for q, v in _random_states(robot.model, 5, seed=4):
        tree_kinematics_compiled(q, v, tree.ints, tree.floats, fast.out)
        tree_kinematics(q, v, tree.ints, tree.floats, slow.out)
        np.testing.assert_allclose(fast.out, slow.out, rtol=0.0, atol=1e-15)


def test_robot_update_serves_the_tick_and_pinocchios_queries_alike(robot):
    """On the states of a pushed walk: `Robot.update` fills `kin` (what the walking stages
    read) and the pinocchio queries, brought up to date on their first call, agree with it;
    an update after a query makes the next query fresh again (no stale pinocchio data)."""
    session = Session(
        SessionConfig(
            scenario="walk-in-place",
            method="proposed",
            pushes=(Push(force_n=250.0, direction_deg=45.0, start_s=3.3, duration_s=0.2),),
        )
    )
    checked = 0
    while session.time_s < 4.5:
        session.tick()
        if session.ticks % 97:
            continue
        meas = session.sim.measure()
        robot.update(meas.qpos, meas.qvel)
        kin = robot.kin
        for name, row in robot.frame_row.items():
            np.testing.assert_allclose(
                kin.frames[row], robot.frame_pose(name).homogeneous, rtol=0, atol=1e-13
            )
        for s, frame in enumerate(SOLES):
            np.testing.assert_allclose(
                kin.sole_jac[s], robot.frame_jacobian(frame), rtol=0, atol=1e-13
            )
            lm = robot.leg_angular_momentum_xy("lr"[s])
            np.testing.assert_allclose(kin.leg_momentum[s], lm, rtol=0, atol=1e-13)
        np.testing.assert_allclose(kin.com_jac, robot.com_jacobian_cached(), rtol=0, atol=1e-13)
        np.testing.assert_allclose(robot.com_xyz, robot.com(), rtol=0, atol=1e-13)
        np.testing.assert_allclose(robot.vcom_xyz, robot.com_velocity(), rtol=0, atol=1e-13)
        _check_tick_floats(robot)
        checked += 1
    assert checked >= 40


def _check_tick_floats(robot: Robot) -> None:
    """`Robot.tick_floats` (compiled, read by the estimator) is its Python reference bit for
    bit, and says what its layout says: the soles' sites as `read_feet` reads them from the
    frames, the pelvis's placement, the base twist, CoM and velocity as pinocchio has them."""
    f = robot.tick_floats
    ref = np.full(TICK_FLOATS, np.nan)
    tick_floats(robot.kin.out, robot.v, *robot._at[:2], robot._at[2:], ref)
    assert f == ref.tolist()
    feet = read_feet(robot)
    for side, o in (("l", TICK_SOLE_L), ("r", TICK_SOLE_R)):
        assert tuple(f[o : o + 2]) == feet.xy[side] and f[o + 2] == feet.yaw[side]
    pelvis = robot.frame_pose("pelvis")
    np.testing.assert_allclose(f[TICK_PELVIS : TICK_PELVIS + 3], pelvis.translation, atol=1e-13)
    rot = np.reshape(f[TICK_PELVIS_ROT : TICK_PELVIS_ROT + 9], (3, 3))
    np.testing.assert_allclose(rot, pelvis.rotation, rtol=0, atol=1e-13)
    assert f[TICK_TWIST : TICK_TWIST + 6] == robot.v[:6].tolist()
    np.testing.assert_allclose(f[TICK_COM : TICK_COM + 3], robot.com(), rtol=0, atol=1e-13)
    np.testing.assert_allclose(f[TICK_VCOM : TICK_VCOM + 3], robot.com_velocity(), atol=1e-13)


def test_gravity_from_the_com_jacobian_is_pinocchios_rnea(robot):
    """The standing controller's generalized gravity, m g J_com,z from `kin`
    (controller/gravity.py), against pinocchio's RNEA gravity on random states: 1e-10 N m on
    ~100 N m terms (measured worst 1.1e-12)."""
    from controller.lipm import GRAVITY_MPS2

    worst = 0.0
    for q, _ in _random_states(robot.model, 50, seed=5):
        qpos = np.concatenate([q[:3], [q[6]], q[3:6], q[7:]])  # MuJoCo's (w, x, y, z)
        robot.update(qpos, np.zeros(robot.model.nv))
        g = robot.mass_kg * GRAVITY_MPS2 * robot.kin.com_jac[2]
        worst = max(worst, float(np.abs(g - robot.gravity()).max()))
    assert worst < 1e-10


def test_robot_update_reads_any_layout_of_the_state(robot):
    """`Robot.update` takes the state as the caller has it: a strided view gives what its
    contiguous copy gives (the compiled update dispatches on the layout)."""
    rng = np.random.default_rng(6)
    qpos = np.zeros((robot.model.nq, 2))
    qpos[:, 0] = rng.uniform(-1.0, 1.0, robot.model.nq)
    qpos[3:7, 0] /= np.linalg.norm(qpos[3:7, 0])
    qvel = np.zeros((robot.model.nv, 3))
    qvel[:, 0] = rng.normal(size=robot.model.nv)
    robot.update(qpos[:, 0], qvel[:, 0])  # columns: strided
    from_view = robot.kin.out.copy(), list(robot.com_xyz), list(robot.vcom_xyz)
    robot.update(qpos[:, 0].copy(), qvel[:, 0].copy())
    assert np.array_equal(from_view[0], robot.kin.out)
    assert from_view[1:] == (robot.com_xyz, robot.vcom_xyz)
    np.testing.assert_allclose(robot.com_xyz, robot.com(), rtol=0, atol=1e-13)
