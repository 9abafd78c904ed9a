"""MuJoCo and pinocchio see the same robot: mass, CoM and gravity torques agree."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from controller.robot import Robot


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot()


def _random_state(model, rng):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    lo, hi = model.jnt_range[1:, 0], model.jnt_range[1:, 1]
    data.qpos[7:] = rng.uniform(np.maximum(lo, -1.5), np.minimum(hi, 1.5))
    quat = rng.normal(size=4)
    data.qpos[3:7] = quat / np.linalg.norm(quat)
    data.qpos[:3] = rng.uniform(-1, 1, 3)
    data.qvel[:] = rng.normal(size=model.nv)
    mujoco.mj_forward(model, data)
    return data


def test_total_mass_agrees(robot, mj_model):
    assert robot.mass_kg == pytest.approx(float(mj_model.body_mass.sum()), abs=1e-9)
    assert robot.n_joints == 33
    assert robot.joint_names == [mj_model.joint(i).name for i in range(1, mj_model.njnt)]


def test_com_and_gravity_agree_on_random_configurations(robot, mj_model):
    rng = np.random.default_rng(7)
    for _ in range(20):
        data = _random_state(mj_model, rng)
        robot.update(data.qpos, data.qvel)
        np.testing.assert_allclose(robot.com(), data.subtree_com[1], atol=1e-8)
        # qfrc_bias includes Coriolis: compare gravity alone with the velocity zeroed.
        data.qvel[:] = 0
        mujoco.mj_forward(mj_model, data)
        robot.update(data.qpos, data.qvel)
        g = robot.gravity()
        # Pinocchio's base force rows are in the base frame, MuJoCo's linear ones in world.
        rot = data.xmat[1].reshape(3, 3)
        np.testing.assert_allclose(rot @ g[:3], data.qfrc_bias[:3], atol=1e-8)
        np.testing.assert_allclose(g[3:], data.qfrc_bias[3:], atol=1e-8)
        # The walking loop's shortcut (m g J_com,z) gives the same joint torques.
        np.testing.assert_allclose(robot.gravity_joints(), data.qfrc_bias[6:], atol=1e-8)


def test_com_velocity_agrees_with_mujoco(robot, mj_model):
    rng = np.random.default_rng(3)
    data = _random_state(mj_model, rng)
    robot.update(data.qpos, data.qvel)
    # CoM velocity from MuJoCo: finite difference of subtree_com over a tiny kinematic step.
    eps = 1e-7
    qpos2 = data.qpos.copy()
    mujoco.mj_integratePos(mj_model, qpos2, data.qvel, eps)
    d2 = mujoco.MjData(mj_model)
    d2.qpos[:] = qpos2
    mujoco.mj_kinematics(mj_model, d2)
    mujoco.mj_comPos(mj_model, d2)
    fd = (d2.subtree_com[1] - data.subtree_com[1]) / eps
    np.testing.assert_allclose(robot.com_velocity(), fd, atol=1e-5)


def test_sole_frames_match_mujoco_sites(robot, mj_model):
    rng = np.random.default_rng(11)
    data = _random_state(mj_model, rng)
    robot.update(data.qpos, data.qvel)
    for s in ("l", "r"):
        site = mj_model.site(f"{s}_sole_site").id
        pose = robot.frame_pose(f"{s}_sole_site")
        np.testing.assert_allclose(pose.translation, data.site_xpos[site], atol=1e-10)
        np.testing.assert_allclose(pose.rotation, data.site_xmat[site].reshape(3, 3), atol=1e-10)


def test_frames_placed_on_demand_are_all_frames_placed_bit_for_bit(robot, mj_model):
    """`Robot.update` leaves the frames to `frame_pose`, which places one from its joint:
    the same product as pinocchio's `updateFramePlacements`, and the frame Jacobians do
    not depend on it either."""
    rng = np.random.default_rng(12)
    for _ in range(5):
        data = _random_state(mj_model, rng)
        robot.update(data.qpos, data.qvel)
        jac = robot.frame_jacobian("l_sole_site")
        on_demand = {n: robot.frame_pose(n).homogeneous for n in robot.frame_ids}
        pin.updateFramePlacements(robot.model, robot.data)
        for name, fid in robot.frame_ids.items():
            assert np.array_equal(on_demand[name], robot.data.oMf[fid].homogeneous), name
        assert np.array_equal(jac, robot.frame_jacobian("l_sole_site"))


def test_foot_jacobian_matches_mujoco(robot, mj_model):
    rng = np.random.default_rng(5)
    data = _random_state(mj_model, rng)
    robot.update(data.qpos, data.qvel)
    site = mj_model.site("l_sole_site").id
    jacp = np.zeros((3, mj_model.nv))
    jacr = np.zeros((3, mj_model.nv))
    mujoco.mj_jacSite(mj_model, data, jacp, jacr, site)
    jac = robot.frame_jacobian("l_sole_site")
    # Same site velocity from both, whatever the base-velocity conventions are.
    _, v_pin = Robot.to_pinocchio(data.qpos, data.qvel)
    np.testing.assert_allclose(jac[:3] @ v_pin, jacp @ data.qvel, atol=1e-9)
    np.testing.assert_allclose(jac[3:] @ v_pin, jacr @ data.qvel, atol=1e-9)


def test_com_jacobian_matches_mujoco(robot, mj_model):
    rng = np.random.default_rng(9)
    data = _random_state(mj_model, rng)
    robot.update(data.qpos, data.qvel)
    jac = np.zeros((3, mj_model.nv))
    mujoco.mj_jacSubtreeCom(mj_model, data, jac, mj_model.body("pelvis").id)
    _, v_pin = Robot.to_pinocchio(data.qpos, data.qvel)
    # Same CoM velocity from both Jacobians, whatever the base-velocity conventions are.
    np.testing.assert_allclose(robot.com_jacobian() @ v_pin, jac @ data.qvel, atol=1e-9)
    np.testing.assert_allclose(robot.com_jacobian() @ v_pin, robot.com_velocity(), atol=1e-9)
