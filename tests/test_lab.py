"""The live lab's loop: commands are applied between ticks, pushes reach the simulation, bad
commands and controller errors never stop it, resets start a new episode (and recording), and
pacing never builds a backlog when the simulation is slower than real time."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from app.core.pushes import PushError
from app.core.session import Session
from app.lab.commands import (
    ConfigCommand,
    LabError,
    PlayCommand,
    PushCommand,
    ResetCommand,
    SpeedCommand,
    StepCommand,
)
from app.lab.config import LabConfig
from app.lab.loop import Lab
from tests.helpers import unlimited, wait_for

# The rerun CLI of the Python running the tests (whatever venv or prefix that is).
RERUN_CLI = shutil.which("rerun", path=str(Path(sys.executable).parent)) or "rerun"


@pytest.fixture
def lab(tmp_path):
    lab = Lab(LabConfig(recordings_dir=str(tmp_path / "rec")))
    lab.start()
    yield lab
    lab.stop()


def test_push_is_applied_between_ticks_and_reaches_the_sim(lab):
    ticket = lab.submit(PushCommand(120.0, 90.0, 0.1), source="test")
    assert ticket.wait(5.0) and ticket.error is None
    dt = lab.session.sim.dt_s
    # Applied at a tick boundary: the push starts exactly at the sim time of that boundary.
    start = ticket.result["push"]["start_s"]
    assert start == pytest.approx(ticket.result["applied_tick"] * dt, abs=1e-9)
    assert start == ticket.result["applied_time_s"]
    push = lab.session.sim.pushes[-1]
    assert push.force_n == 120.0 and push.direction_deg == 90.0
    # The lab saw the force act, after it was submitted.
    last = wait_for(lambda: (lab.state()["last_push"] or {}).get("latency_ms") is not None)
    assert last
    assert lab.state()["last_push"]["latency_ms"] >= 0.0


def test_push_force_acts_in_mujoco_from_its_tick_and_moves_the_robot():
    """Stepped tick by tick (paused lab): MuJoCo's applied force on the pelvis, read back
    from its data, is 120 N along +x (θ = 90°) from the push's tick for its 0.1 s, and
    the robot's CoM moves along +x against an unpushed twin session (same config, same
    ticks: bit-identical until the push)."""
    lab = Lab(unlimited(record=False))
    assert lab.submit(PlayCommand(False)).wait(0.0) is False  # queued before the loop starts
    lab.start()
    try:
        sim = lab.session.sim
        twin = Session(lab.session.config)

        def step(n: int) -> None:
            target = lab.session.ticks + n
            assert lab.submit(StepCommand(n)).wait(5.0)
            wait_for(lambda: lab.session.ticks >= target, period_s=0.0005)
            assert lab.session.ticks == target
            for _ in range(n):
                twin.tick()

        step(2000)  # 1 s standing before the walk
        assert np.array_equal(sim.data.qpos, twin.sim.data.qpos)
        ticket = lab.submit(PushCommand(120.0, 90.0, 0.1))
        assert ticket.wait(5.0) and ticket.error is None
        assert ticket.result["push"]["start_s"] == pytest.approx(1.0, abs=1e-9)
        pelvis = sim.pelvis_id
        assert np.all(sim.data.xfrc_applied[pelvis] == 0.0)
        for _ in range(200):  # the push's 0.1 s
            step(1)
            np.testing.assert_allclose(
                sim.data.xfrc_applied[pelvis], [120, 0, 0, 0, 0, 0], atol=1e-9
            )
        others = np.delete(sim.data.xfrc_applied, pelvis, axis=0)
        assert np.all(others == 0.0)  # on the pelvis only
        # One tick more at most (see test_a_lab_push_acts_for_exactly_its_duration), then off.
        step(2)
        assert np.all(sim.data.xfrc_applied == 0.0)
        step(198)
        dx, dy, _ = sim.data.subtree_com[pelvis] - twin.sim.data.subtree_com[pelvis]
        # 12 N s on 95.6 kg: a free body would be 1.9 cm further at 0.2 s; the feet's
        # friction holds most of it back (measured 4.9 mm), but only along x.
        mass = float(sim.model.body_subtreemass[pelvis])
        free = 0.5 * (120.0 / mass) * 0.1**2 + (12.0 / mass) * 0.1
        assert 0.001 < dx < free, (dx, free)
        assert abs(dy) < 0.1 * dx
    finally:
        lab.stop()


@pytest.mark.xfail(
    strict=True,
    reason="known: a lab push acts one 0.5 ms tick longer than its duration (its end is "
    "start + duration against MuJoCo's accumulated time, which runs a few 1e-14 s behind the "
    "tick grid); the fork-at-push history cut relies on the same comparison",
)
def test_a_lab_push_acts_for_exactly_its_duration():
    lab = Lab(unlimited(record=False))
    lab.submit(PlayCommand(False))
    lab.start()
    try:
        assert lab.submit(StepCommand(2000)).wait(5.0)
        wait_for(lambda: lab.session.ticks >= 2000)
        assert lab.submit(PushCommand(120.0, 90.0, 0.1)).wait(5.0)
        sim, ticks_on = lab.session.sim, 0
        for k in range(1, 260):
            assert lab.submit(StepCommand(1)).wait(5.0)
            wait_for(lambda k=k: lab.session.ticks >= 2000 + k, period_s=0.0005)
            ticks_on += bool(sim.data.xfrc_applied[sim.pelvis_id, 0] != 0.0)
        assert ticks_on == 200  # 0.1 s at 2 kHz
    finally:
        lab.stop()


def test_bad_push_is_refused_with_the_value_and_range_and_the_loop_runs_on(lab):
    with pytest.raises(PushError, match=r"force_n=5000.*\[0, 2000\]"):
        lab.submit(PushCommand(5000.0, 90.0, 0.2))
    with pytest.raises(PushError, match="duration_s"):
        lab.submit(PushCommand(100.0, 90.0, 0.0))
    with pytest.raises(LabError, match="remaining_fraction=1.5"):
        lab.submit(PushCommand(100.0, 90.0, 0.2, "ssp", 1.5))
    with pytest.raises(LabError, match="method='nope'.*valid methods: proposed"):
        lab.submit(ConfigCommand(method="nope"))
    with pytest.raises(LabError, match=r"speed=4.0 .*\[0.125, 1.0\]"):
        lab.submit(SpeedCommand(4.0))
    t0 = lab.state()["time_s"]
    wait_for(lambda: lab.state()["time_s"] > t0 + 0.2)
    assert lab.alive and lab.session.sim.pushes == []


def test_controller_exception_is_shown_and_the_lab_resets(lab):
    episode = lab.state()["episode"]

    def boom() -> None:
        raise RuntimeError("injected controller failure")

    lab.session.tick = boom  # type: ignore[method-assign]  # the next tick raises
    info = wait_for(lambda: (s := lab.state())["episode"] > episode and s)
    assert "injected controller failure" in info["last_error"]
    assert lab.alive
    t0 = lab.state()["time_s"]
    wait_for(lambda: lab.state()["time_s"] > t0 + 0.1)


def test_reset_starts_a_new_episode_and_closes_a_complete_recording(lab, tmp_path):
    wait_for(lambda: lab.state()["time_s"] > 0.3)
    first = lab.state()["recording"]
    ticket = lab.submit(ResetCommand("test"))
    assert ticket.wait(5.0) and ticket.error is None
    info = wait_for(lambda: (s := lab.state())["episode"] == 2 and s)
    assert info["time_s"] < 1.0 and info["recording"] != first
    names = [r["name"] for r in lab.recordings()]
    assert first in names and info["recording"] in names
    out = subprocess.run(
        [RERUN_CLI, "rrd", "verify", str(lab.recording_file(first))],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_method_switch_now_restarts_with_the_new_method(lab):
    ticket = lab.submit(ConfigCommand(method="krause", dsp_scaler=True, apply="now"))
    assert ticket.wait(5.0) and ticket.error is None
    info = lab.state()
    assert info["settings"] == {
        "method": "krause",
        "dsp_scaler": True,
        "t_dsp_s": 0.3,
        "overrides": {},
    }
    assert lab.session.config.method == "krause" and lab.session.config.dsp_scaler
    ticket = lab.submit(ConfigCommand(method="fixed", apply="reset"))
    assert ticket.wait(5.0)
    assert lab.state()["pending"] == {"method": "fixed"}
    assert lab.session.config.method == "krause"


def test_pause_step_and_speed(lab):
    assert lab.submit(PlayCommand(False)).wait(5.0)
    time.sleep(0.1)
    t0 = lab.session.time_s
    time.sleep(0.3)
    assert lab.session.time_s == t0  # paused: no ticks
    assert lab.submit(StepCommand(20)).wait(5.0)
    wait_for(lambda: lab.session.time_s >= t0 + 20 * 0.0005 - 1e-9)
    assert lab.session.time_s == pytest.approx(t0 + 0.01, abs=1e-9)
    assert lab.submit(SpeedCommand(0.125)).wait(5.0)
    assert lab.submit(PlayCommand(True)).wait(5.0)
    s0, w0 = lab.session.time_s, time.perf_counter()
    time.sleep(2.0)
    rate = (lab.session.time_s - s0) / (time.perf_counter() - w0)
    assert 0.08 < rate < 0.15  # ×1/8 is within reach even of the slow controller


def test_pacing_builds_no_backlog_when_slower_than_real_time(lab):
    """Every tick is made 2 ms slower (4x its 0.5 ms of sim time): the sim runs at <= 1/4 of
    real time; the loop drops what it cannot do (dropped_sim_s accounts for it, within the
    max_backlog_s it may still owe), the lag stays within max_backlog_s, and once the sim is
    fast again it does not race to catch up the dropped time."""
    cfg = lab.config
    wait_for(lambda: lab.state()["time_s"] > 0.3)
    session = lab.session
    real_tick = session.tick

    def slow_tick() -> None:
        time.sleep(0.002)
        real_tick()

    session.tick = slow_tick  # type: ignore[method-assign]
    try:
        time.sleep(0.3)  # the owed budget reaches its cap
        s0, d0, w0 = session.time_s, lab.state()["dropped_sim_s"], time.perf_counter()
        time.sleep(1.5)
        info = lab.state()
        s1, d1, w1 = info["time_s"], info["dropped_sim_s"], time.perf_counter()
    finally:
        del session.tick  # the real method again
    wall, advanced, dropped = w1 - w0, s1 - s0, d1 - d0
    assert advanced < 0.3 * wall  # the premise: slower than real time
    # Wall time owed = done + dropped + the change of what is still owed (<= max_backlog_s);
    # a loop that kept the backlog would drop nothing and owe ~1.1 s here.
    tol = 0.05  # snapshot staleness (30 Hz) and the burst in progress
    assert abs(wall * lab.speed - advanced - dropped) <= cfg.max_backlog_s + tol
    assert info["lag_ms_p99"] <= 1e3 * (cfg.max_backlog_s + 0.0005) + 1e-6
    # Fast again: sim time advances at most speed x wall time + what it may owe (the cap,
    # plus the wall time of the burst the cap is applied after). The wall clock brackets the
    # two sim-time reads (read before the first, after the last): a GIL hand-over between a
    # read and its clock would let the loop advance sim time the wall window does not hold
    # (~3x real time while it catches up: 5 ms of wall, 15 ms of sim).
    w0 = time.perf_counter()
    s0 = session.time_s
    time.sleep(1.0)
    advanced = session.time_s - s0
    wall = time.perf_counter() - w0
    # The burst ends after the tick that crosses its end: one slow tick (2 ms + ~0.5 ms) past
    # it; 10 ms for the iteration's snapshot and housekeeping. (Measured margins without the
    # slow tick's term: 0.8-6.8 ms, and one CI run over by 0.3 ms.)
    owed = cfg.max_backlog_s + (cfg.max_burst_wall_s + 0.0025) * lab.speed + 0.01
    assert advanced <= wall * lab.speed + owed
    assert info["realtime_factor"] > 0.0


def test_the_lab_runs_its_episodes_at_the_whole_body_rate_it_is_given(tmp_path):
    """`pushlab serve --wholebody-hz 2000`: the paper's rate for every episode (a reset and
    paper mode too), reported in /api/state; a rate the controller has not is refused."""
    from app.lab.commands import PaperCommand

    lab = Lab(unlimited(recordings_dir=str(tmp_path), wholebody_hz=2000.0))
    lab.start()
    try:
        wait_for(lambda: lab.state()["time_s"] > 0.2, 30)
        assert lab.state()["wholebody_hz"] == 2000.0
        assert lab.session.config.wholebody_hz == 2000.0
        for cmd in (ResetCommand("rate test"), PaperCommand("4a")):
            ticket = lab.submit(cmd)
            assert ticket.wait(30) and ticket.error is None
            assert lab.session.config.wholebody_hz == 2000.0
        assert lab.state()["paper"] == "4a" and lab.last_error is None
    finally:
        lab.stop()
    proc = subprocess.run(
        [sys.executable, "-m", "app.cli", "serve", "--wholebody-hz", "250"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "wholebody_hz=250.0 is not allowed" in proc.stderr
    assert "2000, 1000, 500 Hz" in proc.stderr
