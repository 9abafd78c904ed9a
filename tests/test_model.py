"""The MuJoCo model against the TOCABI facts: it cannot drift from them unnoticed."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from tests.helpers import ROOT


def test_generator_reproduces_committed_model(facts, generator):
    draft = generator.build_xml(facts)
    z = round(generator.standing_pelvis_height(draft), 6)
    assert generator.build_xml(facts, pelvis_z=z) == (ROOT / "models" / "tocabi.xml").read_text()


def test_total_mass_matches_facts(mj_model, facts):
    total = float(mj_model.body_mass.sum())
    assert total == pytest.approx(facts["total_mass_kg"], rel=0.005)
    assert total == pytest.approx(95.62, abs=0.01)


def test_every_body_mass_and_com_equal_the_facts(mj_model, facts, generator):
    for body in facts["bodies"]:
        ours, _ = generator.NAMES[body["name"]]
        b = mj_model.body(ours)
        assert b.mass[0] == pytest.approx(body["mass"], abs=1e-9), ours
        # MuJoCo stores the CoM as body_ipos (in the body frame).
        np.testing.assert_allclose(b.ipos, body["com"], atol=1e-9, err_msg=ours)


def test_kinematic_tree_offsets_and_axes_equal_the_facts(mj_model, facts, generator):
    for body in facts["bodies"]:
        ours, joint = generator.NAMES[body["name"]]
        b = mj_model.body(ours)
        parent = "world" if body["parent"] == "world" else generator.NAMES[body["parent"]][0]
        assert mj_model.body(int(b.parentid[0])).name == parent
        if body["parent"] != "world":
            np.testing.assert_allclose(b.pos, body["pos_in_parent"], atol=1e-12, err_msg=ours)
        if joint is not None:
            fj = body["joints"][0]
            j = mj_model.joint(joint)
            np.testing.assert_allclose(j.axis, fj["axis"], atol=1e-12)
            np.testing.assert_allclose(j.range, fj["range"], atol=1e-12)
            assert j.damping[0] == pytest.approx(fj["damping"])
            assert j.frictionloss[0] == pytest.approx(fj["frictionloss"])


def test_every_inertia_is_physical(mj_model):
    # MuJoCo compiles body_inertia to principal moments: check the triangle inequality.
    for i in range(1, mj_model.nbody):
        a, b, c = sorted(mj_model.body_inertia[i])
        assert a > 0 and a + b >= c - 1e-12, mj_model.body(i).name


def test_rotor_inertia_moved_to_armature_not_lost(mj_model, facts, generator):
    """Link on-axis moment + joint armature = the facts' on-axis moment, for the legs."""
    thigh = next(b for b in facts["bodies"] if b["name"] == "L_Thigh_Link")
    yy_facts = thigh["fullinertia_xx_yy_zz_xy_xz_yz"][1]
    data = mujoco.MjData(mj_model)
    mujoco.mj_forward(mj_model, data)
    full = np.zeros((mj_model.nv, mj_model.nv))
    armature = mj_model.joint("l_hip_pitch").armature[0]
    assert armature == pytest.approx(yy_facts - 0.2987, abs=1e-9)
    # The rotor part shows in the joint's own diagonal entry of the mass matrix (MuJoCo 4 API).
    mujoco.mj_fullM(mj_model, data, full)
    dof = mj_model.joint("l_hip_pitch").dofadr[0]
    assert full[dof, dof] > armature + 0.1


def test_thigh_and_shank_are_035_m(mj_model):
    assert mj_model.body("l_shank").pos[2] == pytest.approx(-0.35)
    assert mj_model.body("l_ankle_pitch_link").pos[2] == pytest.approx(-0.35)
    assert mj_model.body("r_shank").pos[2] == pytest.approx(-0.35)
    assert mj_model.body("r_ankle_pitch_link").pos[2] == pytest.approx(-0.35)


def test_sole_size_and_place(mj_model):
    for s in ("l", "r"):
        g = mj_model.geom(f"{s}_sole")
        assert g.type[0] == mujoco.mjtGeom.mjGEOM_BOX
        np.testing.assert_allclose(2 * g.size, [0.30, 0.13, 0.027], atol=1e-12)
        np.testing.assert_allclose(g.pos, [0.03, 0.0, -0.145], atol=1e-12)
        # toe +0.18, heel -0.12, bottom 0.1585 below the ankle
        assert g.pos[0] + g.size[0] == pytest.approx(0.18)
        assert g.pos[0] - g.size[0] == pytest.approx(-0.12)
        assert g.pos[2] - g.size[2] == pytest.approx(-0.1585)


def test_33_torque_motors_with_the_facts_limits(mj_model, facts, generator):
    assert mj_model.nu == 33
    upstream_to_ours = {
        fj["name"]: generator.NAMES[b["name"]][1]
        for b in facts["bodies"]
        for fj in b["joints"]
        if fj["type"] == "hinge"
    }
    for act in facts["actuators_torque_limits_Nm"]:
        ours = upstream_to_ours[act["joint"]]
        a = mj_model.actuator(ours)
        assert mj_model.joint(int(a.trnid[0])).name == ours
        np.testing.assert_allclose(a.ctrlrange, act["ctrlrange"])
        assert a.gear[0] == 1.0


def test_sensors_present(mj_model):
    names = {mj_model.sensor(i).name for i in range(mj_model.nsensor)}
    assert {"l_foot_force", "l_foot_torque", "r_foot_force", "r_foot_torque"} <= names
    assert {"imu_gyro", "imu_accel", "imu_quat"} <= names
    np.testing.assert_allclose(mj_model.site("l_foot_ft").pos, [0, 0, -0.09])


def test_stand_keyframe_com_height_and_pose(mj_model):
    data = mujoco.MjData(mj_model)
    mujoco.mj_resetDataKeyframe(mj_model, data, mj_model.key("stand").id)
    mujoco.mj_forward(mj_model, data)
    com = data.subtree_com[mj_model.body("pelvis").id]
    assert com[2] == pytest.approx(0.886, abs=0.02)
    ankle_z = data.xpos[mj_model.body("l_ankle_roll_link").id][2]
    assert ankle_z == pytest.approx(0.1585, abs=1e-4)
    assert com[2] - ankle_z == pytest.approx(0.728, abs=0.02)
    for s in ("l", "r"):
        q = [data.joint(f"{s}_{j}").qpos[0] for j in ("hip_pitch", "knee", "ankle_pitch")]
        np.testing.assert_allclose(q, [-0.24, 0.6, -0.36])
    assert mj_model.opt.timestep == 0.0005


def test_scene_steps_one_second_of_random_controls_without_warnings(mj_model):
    data = mujoco.MjData(mj_model)
    mujoco.mj_resetDataKeyframe(mj_model, data, mj_model.key("stand").id)
    rng = np.random.default_rng(0)
    lo, hi = mj_model.actuator_ctrlrange[:, 0], mj_model.actuator_ctrlrange[:, 1]
    for _ in range(2000):
        data.ctrl[:] = rng.uniform(lo, hi) * 0.3
        mujoco.mj_step(mj_model, data)
    assert all(w.number == 0 for w in data.warning), [
        (mujoco.mjtWarning(i).name, w.number) for i, w in enumerate(data.warning) if w.number
    ]
    assert np.isfinite(data.qpos).all()


def test_sim_step_applies_torques_within_the_motor_limits() -> None:
    from app.core.sim import Sim

    sim = Sim()
    hi = sim.model.actuator_ctrlrange[:, 1]
    torque = np.where(np.arange(sim.model.nu) % 2 == 0, 10.0 * hi, -10.0 * hi)
    sim.step(torque)
    # MuJoCo clamps to ctrlrange (Sim.step relies on it instead of clipping in numpy).
    np.testing.assert_allclose(sim.data.actuator_force, np.sign(torque) * hi)
