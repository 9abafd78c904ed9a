"""Pushes beyond the paper's: on any body, at a point off its CoM, as a half-sine or as an
impulse given in Δv; checked against MuJoCo itself (mj_applyFT, the CoM velocity it reports),
and the paper's default push unchanged bit for bit."""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from app.core.pushes import IMPULSE_DURATION_S, MAX_FORCE_N, Push, PushError, direction_deg_of_xy
from app.core.robot_bodies import robot_body_names, robot_mass_kg
from app.core.session import Session, SessionConfig
from app.core.sim import Sim
from tests.helpers import ROOT

TICKS = 40


def _robot_com_velocity(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """Linear velocity of the whole robot's CoM now [m/s], from MuJoCo (the pelvis subtree),
    on a copy: after mj_step the data's velocities-derived fields are one step old."""
    d = copy.copy(data)
    mujoco.mj_forward(model, d)
    mujoco.mj_subtreeVel(model, d)
    return d.subtree_linvel[model.body("pelvis").id].copy()


def _floor_force_on_robot(model: mujoco.MjModel, data: mujoco.MjData, floor: int) -> np.ndarray:
    """The floor's force on the robot [N], world frame, over the contacts of the last step."""
    total = np.zeros(3)
    f6 = np.zeros(6)
    for i in range(data.ncon):
        con = data.contact[i]
        mujoco.mj_contactForce(model, data, i, f6)
        # The contact force acts from geom1 on geom2 along the frame's first row (normal).
        f = con.frame.reshape(3, 3).T @ f6[:3]
        total += f if con.geom2 != floor else -f
    return total


def test_robot_mass_and_bodies_come_from_the_model():
    sim = Sim()
    assert robot_mass_kg() == pytest.approx(mujoco.mj_getTotalmass(sim.model))
    assert robot_mass_kg() == pytest.approx(95.62, abs=0.01)
    assert "torso" in robot_body_names() and "world" not in robot_body_names()
    assert Push(100, 90, 0, body="chest").body == "torso"


def test_an_off_centre_push_is_mj_applyft_at_that_point():
    """Our push at a point of the torso vs. an independent mj_applyFT of the same force at
    the same body point, tick by tick (the lever arm turns with the body): same motion; and
    the same force at the CoM moves the robot differently (the torque about the CoM)."""
    point = (0.12, -0.15, 0.2)
    push = Push(400.0, 30.0, 0.0, 0.2, body="torso", point_m=point)
    ours, ref, at_com = Sim(), Sim(), Sim()
    ours.add_push(push)
    at_com.add_push(Push(400.0, 30.0, 0.0, 0.2, body="torso"))
    b = ref.model.body("torso").id
    torque0 = None
    zero = np.zeros(ours.model.nu)
    for tick in range(TICKS):
        # Independent: the point from fresh kinematics, the force through mj_applyFT (its
        # Jacobian needs the CoM-based quantities of this pose too).
        mujoco.mj_kinematics(ref.model, ref.data)
        mujoco.mj_comPos(ref.model, ref.data)
        p = ref.data.xipos[b] + ref.data.xmat[b].reshape(3, 3) @ np.array(point)
        ref.data.qfrc_applied[:] = 0.0
        mujoco.mj_applyFT(
            ref.model, ref.data, push.force_vector(), np.zeros(3), p, b, ref.data.qfrc_applied
        )
        ref.step(zero)
        ours.step(zero)
        at_com.step(zero)
        if tick == 0:
            torque0 = ours.data.xfrc_applied[b, 3:].copy()
    np.testing.assert_allclose(ours.data.qvel, ref.data.qvel, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ours.data.qpos, ref.data.qpos, rtol=1e-9, atol=1e-12)
    # The torque about the CoM is there, r × F with |r| ~ 0.28 m: ~100 N m.
    assert torque0 is not None and np.linalg.norm(torque0) > 50.0
    # Same force at the CoM: the same CoM acceleration, a different rotation.
    w_ours, w_com = ours.data.qvel[3:6], at_com.data.qvel[3:6]
    assert np.linalg.norm(w_ours - w_com) > 0.1 * max(np.linalg.norm(w_com), 1e-3)


def test_a_half_sine_delivers_two_over_pi_of_its_box():
    sim = Sim()
    push = Push(600.0, 90.0, 0.0, 0.1, body="torso", profile="half-sine")
    sim.add_push(push)
    delivered = 0.0
    b = sim.model.body("torso").id
    for _ in range(int(round(0.12 / sim.dt_s))):
        sim.step(np.zeros(sim.model.nu))
        delivered += sim.data.xfrc_applied[b, 0] * sim.dt_s
    assert push.impulse_ns == pytest.approx(2.0 / math.pi * 60.0)
    assert delivered == pytest.approx(push.impulse_ns, rel=1e-4)


@pytest.mark.parametrize(("body", "direction_deg"), [("pelvis", 90.0), ("torso", 0.0)])
def test_a_delta_v_push_gives_the_robot_mass_times_delta_v(body, direction_deg):
    """Standing (the standing controller holds it), an impulse of Δv = 0.3 m/s: the change of
    the robot's momentum as MuJoCo computes it (mass × CoM velocity), less what the floor
    gave meanwhile (its contact forces), is mass × Δv along the push over its 50 ms."""
    session = Session(SessionConfig(scenario="stand"))
    for _ in range(400):  # settle 0.2 s
        session.tick()
    sim = session.sim
    m = robot_mass_kg()
    v0 = _robot_com_velocity(sim.model, sim.data)
    push = Push.from_delta_v(0.3, direction_deg, session.time_s + sim.dt_s / 2, body=body)
    assert push.duration_s == IMPULSE_DURATION_S
    assert push.impulse_ns == pytest.approx(m * 0.3)
    assert push.delta_v_mps == pytest.approx(0.3)
    session.add_push(push)
    floor_impulse = np.zeros(3)
    ticks = 0
    while session.time_s < push.end_s:
        session.tick()
        ticks += 1
        floor_impulse += _floor_force_on_robot(sim.model, sim.data, sim.floor_geom) * sim.dt_s
    assert ticks == 101  # the half-tick start: 100 pushed ticks after the first
    u = push.force_vector() / push.force_n
    dv_along = float((_robot_com_velocity(sim.model, sim.data) - v0) @ u)
    delivered_ns = m * dv_along - float(floor_impulse @ u)
    # Measured: 0.29999 (pelvis), 0.30000 (torso) m/s of the 0.3 m/s.
    assert delivered_ns == pytest.approx(m * 0.3, rel=0.005)
    # The robot's CoM itself gains less (measured 0.215 m/s pushed at the pelvis, 0.283 at
    # the torso): the feet's friction holds it back; Δv as the field quotes it is
    # impulse / mass.
    assert 0.1 < dv_along < 0.3


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"body": "nose"}, "body='nose' is not a body of the robot; allowed: pelvis, "),
        ({"body": "world"}, "body='world' is not a body of the robot"),
        ({"point_m": (0.0, 0.0, 0.9)}, "point_m z=0.9 is outside the allowed range [-0.5, 0.5] m"),
        ({"point_m": (0.0, 0.1)}, "point_m=(0.0, 0.1) has 2 values; allowed: three"),
        ({"point_m": "here"}, "point_m='here' is not three numbers"),
        ({"point_m": (0.0, math.nan, 0.0)}, "point_m y=nan is outside"),
        (
            {"profile": "square"},
            "profile='square' is unknown; allowed: constant, half-sine, impulse",
        ),
        (
            {"profile": "impulse"},
            "duration_s=0.2 with profile='impulse'; an impulse push lasts 0.05 s",
        ),
    ],
)
def test_bad_bodies_points_and_profiles_are_refused(kwargs, fragment):
    with pytest.raises(PushError) as err:
        Push(**({"force_n": 100.0, "direction_deg": 90.0, "start_s": 1.0} | kwargs))
    assert fragment in str(err.value)


def test_bad_delta_v_names_the_range():
    top = MAX_FORCE_N * IMPULSE_DURATION_S / robot_mass_kg()
    with pytest.raises(PushError) as err:
        Push.from_delta_v(2.0, 90.0, 1.0)
    assert f"delta_v_mps=2.0 is outside the allowed range [0, {top:g}]" in str(err.value)
    with pytest.raises(PushError, match="delta_v_mps=-0.1 is outside"):
        Push.from_delta_v(-0.1, 90.0, 1.0)


def test_direction_of_xy_inverts_the_paper_convention():
    for theta in (0.0, 45.0, 90.0, 200.0, 359.0):
        x, y, _ = Push(1.0, theta, 0.0).force_vector()
        assert direction_deg_of_xy(x, y) == pytest.approx(theta)
    with pytest.raises(PushError, match="has no angle"):
        direction_deg_of_xy(0.0, 0.0)


# `pushlab run --scenario paper-fig3a` with the default push (pelvis, at its CoM, constant),
# pinned by its numbers. Until 2026-12-22 by its final state's hash (dc08c22f...), which the
# push forms (issue 18) left unchanged bit for bit, and which the compiled kernels (issue 16)
# moved by < 4e-8 m. That hash is of one machine: on this one (AMD EPYC, AVX2 without
# AVX-512) the same code, dependencies and inputs give af4705a6..., with every discrete
# outcome below identical — the libraries pick their SIMD and BLAS kernels by CPU, which
# rounds differently. Bits are pinned where they are a property of the code: a run against
# the same run on the same machine (the fork, what-if and replay tests). Here: the discrete
# outcome exactly, the landings and timings within 1e-6 m / 1e-6 s (a code change that moves
# them is a finding to explain; rounding moved them by < 4e-8). On 2026-12-22 the MPCs'
# exact active-set solver (controller/box_qp.py) replaced piqp's interior point, which stops
# at its tolerance (its ΔF up to 4.4 mm from the optimum): landings moved by up to 7.4e-5 m,
# T_ssp by up to 7.1e-6 s, the max CP error by 5.3e-6 m, the discrete outcome not at all;
# `--set cp_mpc.solver=piqp` still gives the old numbers bit for bit (measured).
FIG3A_LANDINGS_XY = (
    (0.10143725870500354, -0.11459091847257995),
    (0.10089909722598936, 0.12357690182830446),
    (0.10057602918911394, -0.12340862792384877),
    (0.10062478447323042, 0.12328070650456628),
    (0.048698725756976424, -0.12557396092995454),  # step 4: the pushed one, 5 cm back
    (0.0980308513861102, 0.12413706798629556),
    (0.1030364675357399, -0.12289314239545282),
    (0.10086760583183058, 0.12368565702459791),
    (0.1004642272539091, -0.12372531624637163),
    (0.10065350130624161, 0.12367907878496114),
    (0.10068753080743624, -0.12370247118553812),
    (0.10068475739740361, 0.12371650179072174),
    (0.10066274400589001, -0.12366299122892181),
    (0.10108375104279156, 0.12462417481695455),
)
FIG3A_T_SSP_S = (
    0.6,
    0.6000277314511347,
    0.5999857677657788,
    0.5999661701758516,
    0.5925423365075528,  # the pushed step, shortened
    0.5998186095427869,
    0.5999664364666873,
    0.5998841656192745,
    0.599898151776242,
    0.5998970897926498,
    0.5998968452139527,
    0.5998950938087059,
    0.5999075722798146,
    0.6,
)


@pytest.mark.slow
def test_the_default_push_leaves_fig3a_as_pinned(tmp_path):
    out = tmp_path / "fig3a.json"
    subprocess.run(
        [sys.executable, "-m", "app.cli", "run", "--scenario", "paper-fig3a", "--json", str(out)],
        cwd=ROOT,
        check=True,
        capture_output=True,
    )
    result = json.loads(out.read_text())
    assert result["survived"] and result["mpc_failures"] == 0
    # 16.6 s at 50 Hz, every solve the active set's own (no hand-over to piqp)
    assert result["mpc_solve_statuses"] == {"ACTIVE_SET_SOLVED": 830}
    assert result["stepping_failures"] == 0
    assert result["limits_bound_s"] == {"step_x": 0.174, "step_y": 0.106, "zmp_x": 0.28}
    assert result["limits_bound_pushed_step_s"] == {"step_x": 0.174, "zmp_x": 0.264}
    steps = result["steps"]
    assert len(steps) == len(FIG3A_LANDINGS_XY)
    landed = np.array([s["landed_xy"] for s in steps])
    assert np.abs(landed - np.array(FIG3A_LANDINGS_XY)).max() < 1e-6
    t_ssp = np.array([s["t_ssp_s"] for s in steps])
    assert np.abs(t_ssp - np.array(FIG3A_T_SSP_S)).max() < 1e-6
    assert result["max_cp_error_m"] == pytest.approx(0.09204893124036834, abs=1e-6)
    assert result["push"]["body"] == "pelvis" and result["push"]["profile"] == "constant"
    assert result["push"]["point_m"] == [0.0, 0.0, 0.0]
    assert result["push"]["impulse_ns"] == pytest.approx(45.0)
    assert result["push"]["delta_v_mps"] == pytest.approx(45.0 / robot_mass_kg())


# The same run on piqp alone (`--set cp_mpc.solver=piqp`): the numbers pinned above until
# 2026-12-22, when the active set became the MPCs' solver. Pinned so "piqp gives the old
# results" stays true.
FIG3A_PIQP_LANDINGS_XY = (
    (0.10143725727816545, -0.11459091650613572),
    (0.10089692536647821, 0.12356257160510566),
    (0.1005738040300644, -0.1233638575680653),
    (0.10060192776985977, 0.12326255880601457),
    (0.04865263313510018, -0.12554461271814618),  # step 4: the pushed one, 5 cm back
    (0.09800383089535859, 0.12408009988680348),
    (0.10302567286954095, -0.12283720833167044),
    (0.10084433985455286, 0.1236306633984502),
    (0.10050179014071574, -0.12365117467017436),
    (0.10064755840728243, 0.12367565719877296),
    (0.10068487615429068, -0.12366685171509564),
    (0.10068010394481934, 0.123661142366771),
    (0.10065604181876547, -0.12361147159683508),
    (0.10111329886524348, 0.12462242908506313),
)
FIG3A_PIQP_T_SSP_S = (
    0.6,
    0.6000284403787388,
    0.599990531051548,
    0.5999654969650561,
    0.5925447879220885,  # the pushed step, shortened
    0.599823966632017,
    0.599970993092515,
    0.5998897435114338,
    0.5999052604175177,
    0.5998965356926648,
    0.5998948311412663,
    0.5998996589191607,
    0.5999112797673782,
    0.6,
)


@pytest.mark.slow
def test_fig3a_on_piqp_alone_gives_the_numbers_of_before_the_active_set(tmp_path):
    out = tmp_path / "fig3a_piqp.json"
    subprocess.run(
        [sys.executable, "-m", "app.cli", "run", "--scenario", "paper-fig3a", "--json", str(out)]
        + ["--set", "cp_mpc.solver=piqp"],
        cwd=ROOT,
        check=True,
        capture_output=True,
    )
    result = json.loads(out.read_text())
    assert result["overrides"] == {"cp_mpc.solver": "piqp"}
    assert result["survived"] and result["mpc_failures"] == 0
    assert result["mpc_solve_statuses"] == {"PIQP_SOLVED": 830}
    landed = np.array([s["landed_xy"] for s in result["steps"]])
    assert np.abs(landed - np.array(FIG3A_PIQP_LANDINGS_XY)).max() < 1e-6
    t_ssp = np.array([s["t_ssp_s"] for s in result["steps"]])
    assert np.abs(t_ssp - np.array(FIG3A_PIQP_T_SSP_S)).max() < 1e-6
    assert result["max_cp_error_m"] == pytest.approx(0.09205423912050817, abs=1e-6)
    # and the two solvers' runs differ, by less than the tolerance the active set is held to
    assert 1e-7 < np.abs(landed - np.array(FIG3A_LANDINGS_XY)).max() < 1e-3


def test_the_rrd_events_name_the_body_point_and_profile(tmp_path):
    """`pushlab run --rrd`: the push_start / push_end events carry the push's body, point,
    profile, impulse and Δv; the arrow is logged while it acts."""
    from rerun.chunk import RrdReader

    from app.core.episode import EpisodeConfig, run_episode

    push = Push(300.0, 0.0, 0.5, 0.1, body="chest", point_m=(0.1, 0.0, 0.2), profile="half-sine")
    path = tmp_path / "torso.rrd"
    run_episode(
        EpisodeConfig(
            SessionConfig(scenario="stand", pushes=(push,)), duration_s=1.0, rrd_path=path
        )
    )
    texts = [
        t
        for chunk in RrdReader(path).stream()
        if chunk.entity_path == "/events"
        for row in chunk.to_record_batch().column("TextLog:text").to_pylist()
        for t in row
    ]
    start = next(t for t in texts if t.startswith("[push_start]"))
    assert "300 N half-sine at 0 deg for 0.1 s on torso at (+0.100, +0.000, +0.200) m" in start
    assert f"Δv {push.delta_v_mps:.3f} m/s" in start
    end = next(t for t in texts if t.startswith("[push_end]"))
    assert f"{push.impulse_ns:g} N s" in end and "to the torso" in end
    entities = {chunk.entity_path for chunk in RrdReader(path).stream()}
    assert "/world/push" in entities
