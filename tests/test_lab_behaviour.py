"""What the live lab does, in-process, with the real loop thread: push outcomes (recovered,
fell, superseded) with their steps and step shifts, the auto reset after a fall, the pause
after repeated controller errors, `timing='ssp'` pushes landing in the requested phase, and
walking mode switches (velocity -> stop -> walk again).

Most tests drive a paused lab with StepCommand: the loop runs the ticks as fast as it can
(no pacing), so the runs are deterministic and cost less wall time than the sim time they
cover. The oracles are outside the lab's own bookkeeping: MuJoCo's data (contacts, applied
force, pelvis), and the episode's .rrd read back after it closed.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.core.session import Session
from app.lab.commands import (
    ConfigCommand,
    LabError,
    PlayCommand,
    PushCommand,
    ResetCommand,
    WalkCommand,
)
from app.lab.config import LabConfig
from app.lab.drive import run_paused
from app.lab.loop import Lab
from app.lab.push_log import CP_RECOVERED_M, PUSH_SETTLE_S
from controller.assets import CONTROL_DT_S
from tests.helpers import unlimited, wait_for

DT_S = CONTROL_DT_S


class PausedLab:
    """A started lab that never ticks unless told to (PlayCommand(False) is queued before
    the loop's first iteration)."""

    def __init__(self, tmp_path: Path, **config: Any) -> None:
        config.setdefault("recordings_dir", str(tmp_path / "rec"))
        self.lab = Lab(unlimited(**config))
        self.lab.submit(PlayCommand(False))
        self.lab.start()

    def run(self, seconds: float) -> None:
        """Advance the current episode by `seconds` of sim time and wait until it has."""
        run_paused(self.lab, seconds)

    def run_until(self, t_s: float) -> None:
        self.run(max(0.0, t_s - self.lab.session.time_s))

    def submit(self, command: Any) -> dict[str, Any]:
        ticket = self.lab.submit(command, source="test")
        assert ticket.wait(10.0), command
        assert ticket.error is None, ticket.error
        return ticket.result

    def state(self) -> dict[str, Any]:
        """/api/state as of now: the loop publishes a snapshot after every command it
        applies (else at 30 Hz of wall time), so a no-op command makes it current."""
        assert self.lab.submit(PlayCommand(False)).wait(5.0)
        return self.lab.state()

    def push_record(self, push_id: int) -> dict[str, Any]:
        return next(p for p in self.state()["pushes"] if p["id"] == push_id)

    def run_until_fallen(self, max_s: float) -> float:
        """Small steps until MuJoCo reports a fall (the auto reset counts wall time from it,
        so stepping must stop there); returns the wall time [s, perf_counter] just before the
        step in which it fell: the fall came after it."""
        sim = self.lab.session.sim
        t_end = sim.time_s + max_s
        before = time.perf_counter()
        while not sim.fallen and sim.time_s < t_end:
            before = time.perf_counter()
            self.run(0.02)
        return before

    def stop(self) -> None:
        self.lab.stop()


@pytest.fixture
def paused(tmp_path: Path):
    labs: list[PausedLab] = []

    def make(**config: Any) -> PausedLab:
        labs.append(PausedLab(tmp_path, **config))
        return labs[-1]

    yield make
    for p in labs:
        p.stop()


def _series(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(sim_time [s], values) of a scalar series, read back from a closed .rrd."""
    from rerun.chunk import RrdReader

    times, values = [], []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path != "/" + entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        times.append(batch.column("sim_time").cast("int64").to_numpy() * 1e-9)
        values.append(np.array([v[0] for v in batch.column("Scalars:scalars").to_pylist()]))
    t, v = np.concatenate(times), np.concatenate(values)
    order = np.argsort(t, kind="stable")
    return t[order], v[order]


def _event_texts(path: Path) -> list[str]:
    from rerun.chunk import RrdReader

    return [
        text
        for chunk in RrdReader(path).stream()
        if chunk.entity_path == "/events"
        for row in chunk.to_record_batch().column("TextLog:text").to_pylist()
        for text in row
    ]


def _close_episode(p: PausedLab) -> Path:
    """End the episode (its recording closes, complete) and return the file."""
    path = p.lab.recording_path
    assert path is not None
    p.submit(ResetCommand("test: close the episode"))
    return path


# --- push outcomes ----------------------------------------------------------------------------
@pytest.mark.slow
def test_a_push_that_is_ridden_out_is_recovered_with_the_steps_the_recording_shows(paused):
    """220 N x 0.2 s toward -x at 50 % of an SSP, proposed method: outcome 'recovered' once
    PUSH_SETTLE_S has passed after the push; steps_taken, max CP error and step shift agree
    with the episode's .rrd and the landings (not the lab's counters)."""
    p = paused()
    p.run_until(2.3)
    push = p.submit(PushCommand(220.0, 270.0, 0.2, "ssp", 0.5))["push"]
    start, end = push["start_s"], push["start_s"] + 0.2
    p.run_until(end + PUSH_SETTLE_S - 0.1)
    assert p.push_record(push["id"])["outcome"] == "settling"
    p.run_until(end + PUSH_SETTLE_S + 0.1)
    rec = p.push_record(push["id"])
    assert rec["outcome"] == "recovered"
    steps = p.lab.session.steps_report()
    path = _close_episode(p)

    t, ex = _series(path, "plots/cp/x/error")
    _, ey = _series(path, "plots/cp/y/error")
    ts, k = _series(path, "plots/phase/step_index")
    t_ssp, ssp = _series(path, "plots/phase/ssp_flag")
    err = np.hypot(ex, ey)
    after = t >= end
    assert err[after][0] >= CP_RECOVERED_M  # it was pushed off its reference
    # Recovered: back within 3 cm with both feet down (the SSP flag of the sample at or
    # before each CP sample is 0).
    in_ssp = ssp[np.maximum(np.searchsorted(t_ssp, t, side="right") - 1, 0)] == 1.0
    back = np.flatnonzero((err < CP_RECOVERED_M) & ~in_ssp & after)
    assert back.size  # and came back to it (measured: at 3.01 s, one step after)
    t_rec = t[back[0]]
    in_push = (t >= start) & (t <= end + PUSH_SETTLE_S)
    assert rec["max_cp_error_m"] == pytest.approx(err[in_push].max(), abs=3e-3)
    # Landings: the SSP flag falling from 1 to 0 between the push and the recovery.
    window = (t_ssp >= start) & (t_ssp <= t_rec)
    landings = int(np.count_nonzero(np.diff(ssp[window]) < 0))
    assert rec["steps_taken"] == landings >= 1
    # Step shift: the stepping QP's target (f_des, from the .rrd) against each step's plan,
    # over the SSPs from the push to the end of settling; the landings stay within it.
    _, fx = _series(path, "plots/step/f_des/x")
    _, fy = _series(path, "plots/step/f_des/y")
    planned = {s["index"]: s["planned_xy"] for s in steps}
    shifts = [
        np.hypot(fx[i] - planned[int(k[i])][0], fy[i] - planned[int(k[i])][1])
        for i in np.flatnonzero(in_push & (ssp == 1.0))
    ]
    assert rec["max_step_shift_m"] == pytest.approx(max(shifts), abs=2e-3)
    assert max(shifts) > 0.02  # it stepped: the target moved (measured 5.8 cm)
    landed = [
        np.hypot(*np.subtract(s["landed_xy"], s["planned_xy"]))
        for s in steps
        if s["landed_xy"] is not None and s["start_s"] + s["t_ssp_s"] + s["t_dsp_s"] > start
    ]
    assert 0.0 < max(landed) <= rec["max_step_shift_m"]


@pytest.mark.slow
def test_a_push_in_single_support_counts_the_landing_of_the_step_it_hit(paused):
    """200 N x 0.2 s sideways (90°) at 50 % of an SSP: the stepping QP moves that step 5 cm
    and the CP is back within 3 cm once it has landed. Counted by step-index changes (before
    2026-12-17) this read "0 steps" beside a 5 cm step shift; it is one landing. Measured:
    1 step, shift 5.0 cm, max CP error 5.0 cm."""
    p = paused()
    p.run_until(2.3)
    push = p.submit(PushCommand(200.0, 90.0, 0.2, "ssp", 0.5))["push"]
    p.run_until(push["start_s"] + 0.2 + PUSH_SETTLE_S + 0.1)
    rec = p.push_record(push["id"])
    assert rec["outcome"] == "recovered"
    assert rec["steps_taken"] == 1
    assert rec["max_step_shift_m"] == pytest.approx(0.05, abs=0.005)


@pytest.mark.slow
def test_without_stepping_a_recovered_push_shifts_no_step(paused):
    p = paused(method="fixed")
    p.run_until(2.3)
    push = p.submit(PushCommand(150.0, 270.0, 0.2, "ssp", 0.5))["push"]
    p.run_until(push["start_s"] + 0.2 + PUSH_SETTLE_S + 0.1)
    rec = p.push_record(push["id"])
    assert rec["outcome"] == "recovered"
    assert rec["max_step_shift_m"] == 0.0  # fixed: planned footsteps only


@pytest.mark.slow
def test_a_push_it_falls_from_is_fell_and_the_lab_resets_itself_after_fall_reset_s(paused):
    p = paused(method="fixed", fall_reset_s=0.5)
    lab = p.lab
    p.run_until(3.0)
    episode = lab.state()["episode"]
    push = p.submit(PushCommand(600.0, 270.0, 0.2))["push"]
    sim = lab.session.sim
    fell_after_wall = p.run_until_fallen(2.0)
    assert sim.fallen  # MuJoCo: the pelvis low or a non-foot geom on the floor
    assert push["start_s"] < sim.fell_at_s < push["start_s"] + 2.0
    fallen_recording = lab.recording_path
    info = wait_for(lambda: (s := lab.state())["episode"] == episode + 1 and s, timeout_s=20)
    assert time.perf_counter() - fell_after_wall >= 0.5  # not before fall_reset_s
    assert not info["fallen"] and info["time_s"] < 0.1
    (rec,) = [r for r in info["pushes"] if r["id"] == push["id"]]
    assert rec["outcome"] == "fell"  # kept through the reset, not turned into 'reset'
    assert any(e["kind"] == "reset" and "after a fall" in e["text"] for e in info["events"])
    texts = _event_texts(fallen_recording)
    assert any(t.startswith("[fall]") for t in texts), texts
    assert any("auto reset after a fall" in t for t in texts), texts


def test_a_push_before_the_last_settled_supersedes_it_and_a_reset_ends_the_last(paused):
    p = paused()
    p.run_until(2.3)
    first = p.submit(PushCommand(40.0, 90.0, 0.1))["push"]
    p.run(0.5)  # acting, then settling
    assert p.push_record(first["id"])["outcome"] == "settling"
    second = p.submit(PushCommand(40.0, 270.0, 0.1))["push"]
    assert second["id"] == first["id"] + 1
    assert p.push_record(first["id"])["outcome"] == "superseded"
    p.run(0.05)
    assert p.push_record(second["id"])["outcome"] == "acting"
    p.submit(ResetCommand("test"))
    assert p.push_record(second["id"])["outcome"] == "reset"
    assert p.push_record(first["id"])["outcome"] == "superseded"


# --- controller errors -----------------------------------------------------------------------
def test_repeated_controller_errors_pause_the_lab_until_play(tmp_path, monkeypatch):
    """Every session's tick raises: the lab resets after each error, and the third within
    error_window_s pauses it with the reason shown; after the fault is gone, play resumes."""
    lab = Lab(LabConfig(recordings_dir=str(tmp_path / "rec"), record=False))
    episode0 = lab.state()["episode"]

    def broken(self: Session) -> None:
        raise RuntimeError("injected controller failure")

    monkeypatch.setattr(Session, "tick", broken)
    lab.start()
    try:
        info = wait_for(lambda: (s := lab.state())["playing"] is False and s, timeout_s=30)
        assert info["episode"] == episode0 + 3  # a reset after each of the 3 errors
        assert "injected controller failure" in info["last_error"]
        assert "3 errors in a row: paused" in info["last_error"]
        errors = [e for e in info["events"] if e["kind"] == "error"]
        assert len(errors) == 3
        monkeypatch.undo()  # the fault is gone
        time.sleep(0.3)
        assert lab.state()["time_s"] == 0.0 and lab.session.ticks == 0  # paused: no tick
        assert lab.submit(PlayCommand(True)).wait(5.0)
        wait_for(lambda: lab.state()["time_s"] > 0.2)
        assert lab.state()["episode"] == episode0 + 3 and lab.state()["playing"]
    finally:
        lab.stop()


def test_a_single_controller_error_resets_without_pausing(tmp_path):
    lab = Lab(LabConfig(recordings_dir=str(tmp_path / "rec"), record=False))
    lab.start()
    try:
        wait_for(lambda: lab.state()["time_s"] > 0.1)
        episode = lab.state()["episode"]

        def boom() -> None:
            raise RuntimeError("one failure")

        lab.session.tick = boom  # type: ignore[method-assign]
        info = wait_for(lambda: (s := lab.state())["episode"] == episode + 1 and s)
        assert info["playing"] and "paused" not in info["last_error"]
        wait_for(lambda: lab.state()["time_s"] > 0.1)  # the new episode runs
    finally:
        lab.stop()


# --- timing='ssp' ------------------------------------------------------------------------------
@pytest.mark.parametrize("remaining", [0.7, 0.3])
def test_ssp_push_starts_when_that_fraction_of_the_single_support_is_left(paused, remaining):
    """Observed in MuJoCo (5 ms resolution): the push force appears while exactly one foot
    touches the floor, `remaining` x T_ssp before that foot's swing partner touches down;
    the push's support foot is the one on the floor."""
    p = paused(record=False)
    p.run_until(2.5)  # in step 0's SSP, 70 % already past at 30 % left: the next one is meant
    push = p.submit(PushCommand(30.0, 90.0, 0.1, "ssp", remaining))["push"]
    sim = p.lab.session.sim
    rows = []  # (time, left on floor, right on floor, force on)
    while sim.time_s < push["start_s"] + 0.8:
        p.run(0.005)
        left, right = sim.foot_contacts()
        rows.append((sim.time_s, left, right, sim.data.xfrc_applied[sim.pelvis_id, 0] != 0.0))
    t, left, right, on = (np.array(c) for c in zip(*rows, strict=True))
    i_on = int(np.argmax(on))
    assert on[i_on] and left[i_on] != right[i_on]  # single support when it starts
    i_down = i_on
    while left[i_down] != right[i_down]:
        i_down += 1
    down = t[i_down - 1]  # touchdown: the last sample before both feet are down
    # The fraction of the SSP (0.6 s nominal) left from the push to the observed touchdown.
    # (Lift-off is not used: in MuJoCo the swing foot leaves the floor ~0.1 s before the
    # planned SSP starts, during the DSP-in; touchdown is on plan to ~10 ms.)
    t_ssp = p.lab.session.config.t_ssp_s
    measured = (down - t[i_on - 1]) / t_ssp
    assert measured == pytest.approx(remaining, abs=0.05), (t[i_on], down)
    assert t[i_on - 1] - DT_S <= push["start_s"] < t[i_on]
    stance = "L" if left[i_on] else "R"
    rec = p.push_record(push["id"])
    assert rec["support_at_start"] == stance


# --- walking modes ---------------------------------------------------------------------------
@pytest.mark.slow
def test_velocity_then_stop_then_walk_again(paused):
    """vx 0.1 m/s: the pelvis goes forward about as far as commanded; stop: both feet come
    down and it stands still, and an ssp push is refused; walk again: a new episode that
    steps; a velocity change while walking is applied live (same episode)."""
    p = paused(record=False)
    lab = p.lab
    p.run_until(1.0)
    episode = lab.state()["episode"]
    out = p.submit(WalkCommand("velocity", 0.1))
    assert out["walking"] == "velocity" and "restarted" not in out  # live, same episode
    x0 = float(lab.session.sim.pelvis_position()[0])
    p.run_until(8.0)  # walking from 2 s; the planner takes the command at its next replan
    x1 = float(lab.session.sim.pelvis_position()[0])
    assert 0.5 * 0.1 * 6.0 < x1 - x0 < 1.5 * 0.1 * 6.0, x1 - x0
    info = p.state()
    assert info["walking"]["mode"] == "velocity" and info["episode"] == episode

    assert p.submit(WalkCommand("stop"))["walking"] == "stop"
    p.run(4.0)
    sim = lab.session.sim
    assert sim.foot_contacts() == (True, True) and not sim.fallen
    assert lab.session.walker is not None and lab.session.walker.walking_stopped
    x2 = float(sim.pelvis_position()[0])
    p.run(1.0)
    assert abs(float(sim.pelvis_position()[0]) - x2) < 0.005  # standing still
    ticket = lab.submit(PushCommand(30.0, 90.0, 0.1, "ssp", 0.5))
    assert ticket.wait(5.0) and "no single support ahead" in (ticket.error or "")

    out = p.submit(WalkCommand("in_place"))
    assert out["walking"] == "in_place" and out["restarted"] is True
    assert p.state()["episode"] == episode + 1
    p.run_until(4.0)
    assert p.state()["step_index"] >= 1  # stepping again, in the new episode
    out = p.submit(WalkCommand("velocity", 0.0, 0.05, 0.0))
    assert out["walking"] == "velocity" and "restarted" not in out
    assert p.state()["episode"] == episode + 1  # applied live
    assert lab.session.walker is not None
    planner = lab.session.walker.planner
    assert planner is not None and planner.command == (0.0, 0.05, 0.0)


def test_walk_commands_outside_the_limits_are_refused_with_the_range(paused):
    p = paused(record=False)
    with pytest.raises(LabError, match=r"vx_mps=0.3 .*\[-0.1, 0.2\]"):
        p.lab.submit(WalkCommand("velocity", 0.3))
    with pytest.raises(LabError, match=r"yaw_rate_radps=-1.0 .*\[-0.8, 0.8\]"):
        p.lab.submit(WalkCommand("velocity", 0.0, 0.0, -1.0))


def test_a_config_change_for_the_next_reset_waits_for_it(paused):
    p = paused(record=False)
    assert p.submit(ConfigCommand(method="krause", apply="reset"))["applied"] == "at next reset"
    assert p.submit(ConfigCommand(t_dsp_s=0.2, apply="reset"))["pending"] == {
        "method": "krause",
        "t_dsp_s": 0.2,
    }
    assert p.lab.session.config.method == "proposed"
    p.submit(ResetCommand("test"))
    info = p.lab.state()
    assert info["settings"] == {
        "method": "krause",
        "dsp_scaler": False,
        "t_dsp_s": 0.2,
        "overrides": {},
    }
    assert info["pending"] == {}
    assert p.lab.session.config.method == "krause" and p.lab.session.config.t_dsp_s == 0.2
