"""The robot in a .rrd (app/core/recorder_robot.py): a recorded walk holds every geom once,
every body's pose at 50 Hz equal to the simulation's, the floor's force on the soles (their
sum is the robot's weight while it stands), the capture region in single support, and the
real-time budget; and the file verifies."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from app.core.contact_forces import sole_contact_forces
from app.core.episode import EpisodeConfig, run_episode
from app.core.recorder_robot import CONTACT_ARROW_M_PER_N, ROBOT_HZ
from app.core.session import Session, SessionConfig

RERUN_CLI = Path(sys.executable).with_name("rerun")
WALK_S = 3.6  # standing until 2 s, then the first steps (step 1's SSP from ~3.05 s)


def _chunks(path: Path, entity: str, static: bool | None = None) -> list[Any]:
    from rerun.chunk import RrdReader

    out = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == "/" + entity and (static is None or chunk.is_static == static):
            out.append(chunk.to_record_batch())
    return out


def _column(path: Path, entity: str, column: str) -> tuple[np.ndarray, list[Any]]:
    """(sim_time [s], values) of a temporal component, sorted by time."""
    times, values = [], []
    for batch in _chunks(path, entity, static=False):
        times.append(batch.column("sim_time").cast("int64").to_numpy() * 1e-9)
        values += batch.column(column).to_pylist()
    t = np.concatenate(times)
    order = np.argsort(t, kind="stable")
    return t[order], [values[i] for i in order]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    path = tmp_path_factory.mktemp("robot") / "walk.rrd"
    config = SessionConfig(scenario="walk-in-place")
    run_episode(EpisodeConfig(session=config, duration_s=WALK_S, rrd_path=str(path)))
    return {"path": path, "config": config}


def test_the_recording_verifies(recorded: dict[str, Any]) -> None:
    out = subprocess.run(
        [str(RERUN_CLI), "rrd", "verify", str(recorded["path"])],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_every_robot_geom_is_logged_once_static_in_its_body(recorded: dict[str, Any]) -> None:
    model = Session(recorded["config"]).sim.model
    n = 0
    for b in range(1, model.nbody):
        name = model.body(b).name
        for kind in ("boxes", "cylinders"):
            batches = _chunks(recorded["path"], f"world/robot/body/{name}/{kind}")
            assert all(batch.num_rows == 1 for batch in batches)
            for batch in batches:
                col = "Boxes3D:half_sizes" if kind == "boxes" else "Cylinders3D:radii"
                n += len(batch.column(col).to_pylist()[0])
    assert n == int(np.sum(model.geom_bodyid > 0))


def test_body_poses_at_50_hz_are_the_simulations(recorded: dict[str, Any]) -> None:
    """The pelvis and the left foot, read back, against a second run of the same walk
    (deterministic: the same ticks give the same state bit for bit)."""
    t, trans = _column(recorded["path"], "world/robot/body/pelvis", "Transform3D:translation")
    _, quat = _column(recorded["path"], "world/robot/body/l_foot", "Transform3D:quaternion")
    assert abs(len(t) - WALK_S * ROBOT_HZ) <= 2
    np.testing.assert_allclose(np.diff(t), 1.0 / ROBOT_HZ, atol=1e-6)
    session = Session(recorded["config"])
    sim = session.sim
    checked = 0
    for k in (5, len(t) // 2, len(t) - 1):
        while sim.data.time < t[k] - 1e-9:
            session.tick()
        np.testing.assert_allclose(trans[k][0], sim.data.xpos[sim.pelvis_id], atol=1e-6)
        wxyz = sim.data.xquat[sim.foot_body["l"]]
        np.testing.assert_allclose(quat[k][0], [*wxyz[1:], wxyz[0]], atol=1e-6)
        checked += 1
    assert checked == 3


def test_sole_forces_carry_the_robots_weight_while_it_stands(recorded: dict[str, Any]) -> None:
    model = Session(recorded["config"]).sim.model
    weight_n = mujoco.mj_getTotalmass(model) * -model.opt.gravity[2]
    t, left = _column(recorded["path"], "world/robot/contact/left", "Arrows3D:vectors")
    _, right = _column(recorded["path"], "world/robot/contact/right", "Arrows3D:vectors")
    standing = (t > 1.0) & (t < 1.9)
    fz = np.array([lv[0][2] + rv[0][2] for lv, rv in zip(left, right, strict=True)])
    fz /= CONTACT_ARROW_M_PER_N
    assert standing.sum() >= 40
    np.testing.assert_allclose(fz[standing], weight_n, rtol=0.02)
    # In single support one sole carries it all: the other's arrow is zero.
    lz = np.array([v[0][2] for v in left])
    rz = np.array([v[0][2] for v in right])
    assert np.any((lz == 0.0) & (rz > 0.9 * weight_n * CONTACT_ARROW_M_PER_N)) or np.any(
        (rz == 0.0) & (lz > 0.9 * weight_n * CONTACT_ARROW_M_PER_N)
    )


def test_sole_forces_balance_gravity_and_act_inside_the_soles(recorded: dict[str, Any]) -> None:
    """Against physics: standing still, the floor's total force is the robot's weight,
    upward, and each sole's centre of pressure lies inside that sole."""
    session = Session(recorded["config"])
    sim = session.sim
    while sim.data.time < 1.5:
        session.tick()
    forces = sole_contact_forces(sim.model, sim.data, (sim.foot_body["l"], sim.foot_body["r"]))
    total = forces[:, 1].sum(axis=0)
    weight_n = mujoco.mj_getTotalmass(sim.model) * -sim.model.opt.gravity[2]
    assert total[2] == pytest.approx(weight_n, rel=0.02)
    assert abs(total[0]) < 0.05 * weight_n and abs(total[1]) < 0.05 * weight_n
    for side, name in enumerate(("l_sole", "r_sole")):
        gid = sim.model.geom(name).id
        centre, half = sim.data.geom_xpos[gid], sim.model.geom_size[gid]
        assert np.all(np.abs(forces[side, 0, :2] - centre[:2]) <= half[:2] + 1e-3)


def test_capture_region_in_single_support_and_the_budget_series(recorded: dict[str, Any]) -> None:
    t, strips = _column(recorded["path"], "world/capture/region", "LineStrips3D:strips")
    drawn = np.array([np.all(np.isfinite(np.array(s[0], dtype=float))) for s in strips])
    _, ssp = _column(recorded["path"], "plots/phase/ssp_flag", "Scalars:scalars")
    assert drawn.any() and not drawn[t < 2.0].any()  # standing: no swing, no region
    t_tick, share = _column(recorded["path"], "plots/budget/tick_mean", "Scalars:scalars")
    share = np.array([v[0] for v in share])
    assert np.all(np.isfinite(share)) and np.all(share > 0.0)
    _, rtf = _column(recorded["path"], "plots/budget/rtf", "Scalars:scalars")
    assert len(rtf) >= 3 and all(v[0] > 0 for v in rtf)
    assert len(ssp) == len(t_tick)
