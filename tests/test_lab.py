"""The live lab's loop: commands are applied between ticks, pushes reach the simulation, bad
commands and controller errors never stop it, resets start a new episode (and recording), and
pacing never builds a backlog when the simulation is slower than real time."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import wait_for

from app.lab import (
    ConfigCommand,
    Lab,
    LabConfig,
    LabError,
    PlayCommand,
    PushCommand,
    ResetCommand,
    SpeedCommand,
    StepCommand,
)
from app.pushes import PushError

ROOT = Path(__file__).resolve().parents[1]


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
    # The force acts in the simulation, and the lab saw it (latency measured from submit).
    last = wait_for(lambda: (lab.state()["last_push"] or {}).get("latency_ms") is not None)
    assert last
    info = lab.state()
    assert info["last_push"]["latency_ms"] < 1000.0
    assert np.allclose(push.force_vector(), [120.0, 0.0, 0.0], atol=1e-9)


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
        [str(ROOT / ".venv" / "bin" / "rerun"), "rrd", "verify", str(lab.recording_file(first))],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_method_switch_now_restarts_with_the_new_method(lab):
    ticket = lab.submit(ConfigCommand(method="krause", dsp_scaler=True, apply="now"))
    assert ticket.wait(5.0) and ticket.error is None
    info = lab.state()
    assert info["settings"] == {"method": "krause", "dsp_scaler": True, "t_dsp_s": 0.3}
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
    cfg = lab.config
    time.sleep(2.0)
    info = lab.state()
    # Whatever the controller costs, the loop owes at most max_backlog_s (+ one tick).
    assert info["lag_ms_p99"] <= 1e3 * (cfg.max_backlog_s + 0.0005) + 1e-6
    # After a stall (paused 1 s) it does not race to catch up: sim time advances at most
    # at speed × wall time.
    assert lab.submit(PlayCommand(False)).wait(5.0)
    time.sleep(1.0)
    assert lab.submit(PlayCommand(True)).wait(5.0)
    s0, w0 = lab.session.time_s, time.perf_counter()
    time.sleep(1.0)
    advanced = lab.session.time_s - s0
    wall = time.perf_counter() - w0
    assert advanced <= wall * 1.0 + cfg.max_backlog_s + 0.01
    assert info["realtime_factor"] > 0.05
