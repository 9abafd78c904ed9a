"""Leg IK round-trips pinocchio's forward kinematics of the real model."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from controller.ik import ankle_pose_for_sole, leg_ik
from controller.robot import LEG_JOINTS, Robot


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot()


def _fk(robot: Robot, pelvis_pos, pelvis_rot, legs: dict[str, np.ndarray]):
    q = pin.neutral(robot.model)
    q[:3] = pelvis_pos
    q[3:7] = pin.Quaternion(pelvis_rot).coeffs()
    for side, angles in legs.items():
        for name, value in zip(LEG_JOINTS, angles, strict=True):
            q[7 + robot.joint_index(f"{side}_{name}")] = value
    pin.framesForwardKinematics(robot.model, robot.data, q)
    return {s: robot.data.oMf[robot.frame_ids[f"{s}_ankle"]] for s in legs}


@pytest.mark.parametrize("side", ["l", "r"])
def test_ik_round_trips_fk_on_random_reachable_poses(robot, side):
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(200):
        angles = np.array(
            [
                rng.uniform(-0.5, 0.5),
                rng.uniform(-0.4, 0.4),
                rng.uniform(-1.0, 0.5),
                rng.uniform(0.1, 1.8),
                rng.uniform(-0.8, 0.8),
                rng.uniform(-0.4, 0.4),
            ]
        )
        pelvis_pos = rng.uniform(-0.5, 0.5, 3)
        pelvis_rot = pin.rpy.rpyToMatrix(*rng.uniform(-0.3, 0.3, 3))
        ankle = _fk(robot, pelvis_pos, pelvis_rot, {side: angles})[side]
        solved = leg_ik(side, pelvis_pos, pelvis_rot, ankle.translation, ankle.rotation)
        np.testing.assert_allclose(solved, angles, atol=1e-8)
        again = _fk(robot, pelvis_pos, pelvis_rot, {side: solved})[side]
        worst = max(worst, float(np.linalg.norm(again.translation - ankle.translation)))
        np.testing.assert_allclose(again.rotation, ankle.rotation, atol=1e-9)
    assert worst < 1e-6


def test_stand_pose_is_recovered_from_the_flat_feet(robot, mj_model):
    import mujoco

    data = mujoco.MjData(mj_model)
    mujoco.mj_resetDataKeyframe(mj_model, data, mj_model.key("stand").id)
    mujoco.mj_forward(mj_model, data)
    pelvis_pos = data.xpos[1].copy()
    for side in ("l", "r"):
        sole = data.site_xpos[mj_model.site(f"{side}_sole_site").id].copy()
        pos, rot = ankle_pose_for_sole(sole, 0.0)
        q = leg_ik(side, pelvis_pos, np.eye(3), pos, rot)
        np.testing.assert_allclose(q, [0, 0, -0.24, 0.6, -0.36, 0], atol=1e-6)


def test_unreachable_target_gives_a_straight_leg_not_nan():
    q = leg_ik("l", np.array([0, 0, 1.5]), np.eye(3), np.array([0.11, 0.1025, 0.0]), np.eye(3))
    assert np.isfinite(q).all()
    assert q[3] == pytest.approx(0.0, abs=1e-3)


@pytest.mark.parametrize("side", ["l", "r"])
def test_leg_geometry_read_from_the_model_matches_pinocchios_joint_placements(robot, side):
    """controller/assets.py parses tocabi.xml itself; pinocchio's MJCF parser is the
    independent reading: the hip point, the knee 0.35 m below it, the ankle 0.35 m below that,
    the sole centre 0.1585 m below the ankle."""
    from controller.assets import HIP_IN_PELVIS_M, SHANK_M, SOLE_IN_ANKLE_M, THIGH_M

    m = robot.model

    def placement(joint: str) -> np.ndarray:
        return m.jointPlacements[m.getJointId(f"{side}_{joint}")].translation

    np.testing.assert_allclose(placement("hip_yaw"), HIP_IN_PELVIS_M[side], atol=1e-12)
    np.testing.assert_allclose(placement("knee"), (0.0, 0.0, -THIGH_M), atol=1e-12)
    np.testing.assert_allclose(placement("ankle_pitch"), (0.0, 0.0, -SHANK_M), atol=1e-12)
    sole = m.frames[m.getFrameId(f"{side}_sole_site")].placement.translation
    np.testing.assert_allclose(sole, SOLE_IN_ANKLE_M, atol=1e-12)
