"""Faults injected for real into the lab, which must run on and say what happened.

The recordings folder replaced by a file, writes refused by the kernel mid-episode (a file
size limit), the disk below the lab's free-space floor; a controller that raises every tick;
a browser killed while frames stream to it; SIGTERM and SIGINT while the loop closes a
recording; a flood of pushes. Servers are real (`pushlab serve` subprocesses, or uvicorn in
this process), the browser is Debian's Chromium, recordings are checked with `rerun rrd
verify`.
"""

from __future__ import annotations

import contextlib
import json
import os
import resource
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from app.bench.browser import CHROMIUM, launch_chromium
from app.lab.commands import PlayCommand, PushCommand, ResetCommand
from app.lab.config import LabConfig
from app.lab.loop import Lab
from app.lab.recordings import prune_recordings
from controller.walking import WalkingController
from tests.helpers import api_server, free_port, wait_for

RERUN = Path(sys.executable).with_name("rerun")


def call(base: str, method: str, path: str, body: Any = None) -> tuple[int, Any, Any]:
    """(status, JSON body, headers) of one request; never raises on an HTTP error."""
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(base + path, data=data, method=method)
    if data is not None:
        req.add_header("Content-Type", "application/json")
    try:
        with urllib.request.urlopen(req, timeout=30) as resp:
            return resp.status, json.loads(resp.read() or b"null"), resp.headers
    except urllib.error.HTTPError as err:
        payload = err.read()
        try:
            return err.code, json.loads(payload), err.headers
        except ValueError:
            return err.code, payload, err.headers


def verify(path: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120
    )


def advancing(base: str) -> None:
    """The loop is alive and sim time moves on."""
    _, s0, _ = call(base, "GET", "/api/state")
    wait_for(lambda: call(base, "GET", "/api/state")[1]["time_s"] > s0["time_s"] + 0.05, 30)
    assert call(base, "GET", "/api/state")[1]["loop_alive"]


def start_serve(tmp_path: Path, preexec: Any = None) -> tuple[subprocess.Popen[bytes], str]:
    """`pushlab serve` on free ports with recordings in tmp_path/rec, walking."""
    port = free_port()
    cmd = [sys.executable, "-m", "app.cli", "serve", "--port", str(port)]
    cmd += ["--viser-port", str(free_port()), "--recordings", str(tmp_path / "rec")]
    proc = subprocess.Popen(
        cmd,
        cwd=tmp_path,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        stdin=subprocess.DEVNULL,
        stdout=(tmp_path / "serve.out").open("wb"),
        stderr=(tmp_path / "serve.err").open("wb"),
        preexec_fn=preexec,
    )
    base = f"http://127.0.0.1:{port}"

    def walking() -> bool:
        assert proc.poll() is None, (tmp_path / "serve.err").read_text()
        try:
            return call(base, "GET", "/api/state")[1]["step_index"] >= 0
        except OSError:
            return False

    wait_for(walking, 120, 0.2)
    return proc, base


def stop_serve(proc: subprocess.Popen[bytes], sig: int = signal.SIGTERM) -> int:
    proc.send_signal(sig)
    try:
        return proc.wait(30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(10)
        raise


# --- the recordings folder ---------------------------------------------------------------------
def test_recordings_folder_unwritable_the_lab_runs_without_recording_and_says_so(tmp_path):
    """The recordings folder is a regular file, so creating it or anything in it fails for
    every user, root included (a chmod'ed folder would not stop root). The lab walks and
    takes pushes without recording, /api/state and the UI say why, and once the folder can
    be made again the next episode records."""
    from app.lab.ui import LabUi

    blocker = tmp_path / "rec"
    blocker.write_text("a file where the recordings folder should be\n")
    lab = Lab(LabConfig(recordings_dir=str(blocker)))
    lab.start()
    ui = LabUi(lab, port=free_port())
    ui.start()
    try:
        with api_server(lab) as base:
            _, state, _ = call(base, "GET", "/api/state")
            assert state["recording"] is None
            assert state["recording_error"].startswith("recording not started")
            assert str(blocker) in state["recording_error"]
            status, answer, _ = call(base, "POST", "/api/push", {"force_n": 80.0})
            assert status == 202 and answer["applied"]
            advancing(base)
            wait_for(lambda: "**Not recording**" in ui.status.content, 20)
            assert "recording not started" in ui.status.content
            wait_for(lambda: "not recording (recording not started" in ui.recording_md.content)

            blocker.unlink()
            assert call(base, "POST", "/api/reset")[0] == 200
            _, state, _ = call(base, "GET", "/api/state")
            assert state["recording_error"] is None and state["recording"] is not None
            assert (blocker / state["recording"]).is_file()
            wait_for(lambda: "**Not recording**" not in ui.status.content, 20)
    finally:
        ui.stop()
        lab.stop()
    assert verify(blocker / state["recording"]).returncode == 0


def test_below_the_free_disk_floor_the_lab_stops_recording_with_a_complete_file(tmp_path):
    """The lab's floor against the real file system's free space (statvfs): raised above
    what this disk has, the current recording is closed (complete: it verifies and stays
    listed) and the next episode does not start one, with the free MB and the floor named."""
    lab = Lab(LabConfig(recordings_dir=str(tmp_path / "rec")))
    lab.start()
    try:
        wait_for(lambda: lab.state()["time_s"] > 0.3)
        name = lab.state()["recording"]
        assert name is not None and lab.state()["recording_error"] is None
        lab.config = replace(lab.config, min_free_disk_mb=1e12)  # 1 EB: no disk has that
        state = wait_for(lambda: (s := lab.state())["recording_error"] and s, 20)
        assert state["recording"] is None
        assert state["recording_error"].startswith("recording stopped: only ")
        assert "min_free_disk_mb=1e+12" in state["recording_error"]
        assert verify(tmp_path / "rec" / name).returncode == 0
        assert name in [r["name"] for r in lab.recordings()]
        assert lab.submit(PushCommand(50.0, 90.0)).wait(5.0)
        t0 = lab.state()["time_s"]
        wait_for(lambda: lab.state()["time_s"] > t0 + 0.1)
    finally:
        lab.stop()
    assert [p.name for p in (tmp_path / "rec").iterdir()] == [name]


@pytest.mark.slow
def test_disk_full_mid_episode_the_recording_stops_and_the_lab_runs_on(tmp_path):
    """Writes refused by the kernel, for real: the server runs under RLIMIT_FSIZE (set in the
    child before exec), so writing past 300 kB of any file fails with EFBIG, as a full disk
    fails with ENOSPC, for root too. (Python ignores SIGXFSZ, so the write fails instead of
    killing the process; a small tmpfs or loop device would need mount privileges.) rerun's
    writer thread dies and tells Python nothing; the lab notices at its next flush, keeps the
    bytes written as *.rrd.incomplete (not listed), says so in /api/state, and runs on."""
    limit_b = 300_000

    def limit_file_size() -> None:
        _, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_b, hard))

    proc, base = start_serve(tmp_path, preexec=limit_file_size)
    try:
        state = wait_for(
            lambda: (s := call(base, "GET", "/api/state")[1])["recording_error"] and s, 90
        )
        assert state["recording_error"].startswith("recording failed: writing lab-")
        assert "disk full or folder unwritable" in state["recording_error"]
        assert state["recording"] is None
        advancing(base)
        assert call(base, "POST", "/api/push", {"force_n": 60.0})[0] == 202
        _, listed, _ = call(base, "GET", "/api/recordings")
        assert all(not r["name"].endswith(".incomplete") for r in listed)
    finally:
        assert stop_serve(proc) == 0, (tmp_path / "serve.err").read_text()[-3000:]
    broken = sorted((tmp_path / "rec").glob("*.rrd.incomplete"))
    assert broken and broken[0].stat().st_size <= limit_b
    assert verify(broken[0]).returncode != 0, "the fault was not real: the file is complete"


def test_retention_keeps_the_newest_lab_recordings_and_nothing_else_is_touched(tmp_path):
    rec = tmp_path / "rec"
    rec.mkdir()
    (rec / "mine.rrd").write_bytes(b"a user's own file")
    lab = Lab(LabConfig(recordings_dir=str(rec), max_recordings=3, max_resets_per_s=100.0))
    lab.start()
    try:
        names = [lab.state()["recording"]]
        for _ in range(5):
            assert lab.submit(PushCommand(30.0, 0.0)).wait(5.0)
            ticket = lab.submit(ResetCommand("retention test"))
            assert ticket.wait(30.0) and ticket.error is None
            names.append(lab.state()["recording"])
    finally:
        lab.stop()
    left = sorted(p.name for p in rec.iterdir())
    assert left == sorted([*names[-3:], "mine.rrd"])
    for name in names[-3:]:
        assert verify(rec / name).returncode == 0


def test_retention_by_size_deletes_the_oldest_lab_files_first(tmp_path):
    """Real files of known sizes and ages; the one being written is kept whatever it holds."""
    for i, size in enumerate((400_000, 300_000, 200_000, 100_000)):
        path = tmp_path / f"lab-2026-ep{i:03d}-proposed.rrd"
        path.write_bytes(b"x" * size)
        os.utime(path, (1_000_000 + i, 1_000_000 + i))
    (tmp_path / "notes.rrd").write_bytes(b"y" * 900_000)  # not the lab's: never counted
    # 1 MB of lab files over a 0.35 MB cap: the oldest go first, the protected one stays.
    removed = prune_recordings(
        tmp_path, keep_newest=10, max_total_mb=0.35, protect={"lab-2026-ep001-proposed.rrd"}
    )
    assert removed == [f"lab-2026-ep{i:03d}-proposed.rrd" for i in (0, 2, 3)]
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == ["lab-2026-ep001-proposed.rrd", "notes.rrd"]


# --- the controller -----------------------------------------------------------------------------
def test_controller_raising_every_tick_resets_then_pauses_with_its_error_window(
    tmp_path, monkeypatch
):
    """The walking controller raises on every tick (a real exception in the real loop): each
    error ends the episode (its recording closed, complete) and starts a new one; the third
    within LabConfig.error_window_s pauses the lab with the message; once the fault is gone,
    play runs it again."""
    lab = Lab(LabConfig(recordings_dir=str(tmp_path / "rec"), max_errors=3, error_window_s=60))
    lab.start()
    try:
        wait_for(lambda: lab.state()["step_index"] >= 0, 60)
        episode = lab.state()["episode"]

        def broken_tick(self: WalkingController, meas: Any) -> Any:
            raise RuntimeError("injected controller failure")

        monkeypatch.setattr(WalkingController, "tick", broken_tick)
        state = wait_for(lambda: not (s := lab.state())["playing"] and s, 60)
        assert state["episode"] == episode + 3
        assert "RuntimeError" in state["last_error"]
        assert "injected controller failure" in state["last_error"]
        assert "3 errors in a row: paused, press play or reset" in state["last_error"]
        assert lab.alive
        monkeypatch.undo()
        assert lab.submit(PlayCommand(True)).wait(5.0)
        t0 = lab.state()["time_s"]
        wait_for(lambda: lab.state()["time_s"] > t0 + 0.2, 30)
        assert lab.state()["episode"] == episode + 3
    finally:
        lab.stop()
    files = sorted((tmp_path / "rec").glob("*.rrd"))
    assert len(files) == 4
    for path in files:
        assert verify(path).returncode == 0, path.name


# --- the browser -------------------------------------------------------------------------------
def _chromium_pids(profile: Path) -> list[int]:
    """The processes of the Chromium started with this profile folder (from /proc)."""
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            cmdline = Path(f"/proc/{entry}/cmdline").read_bytes()
        except OSError:
            continue
        if str(profile).encode() in cmdline:
            pids.append(int(entry))
    return pids


@pytest.mark.slow
@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason=f"{CHROMIUM} is absent")
def test_browser_killed_mid_frame_leaves_the_ui_and_the_lab_running(tmp_path, caplog):
    """A real Chromium on the viser page is SIGKILLed while the UI streams frames to it (no
    websocket close: the socket just dies). The UI thread and the loop run on without an
    error logged, viser forgets the client, and a new browser gets the scene."""
    from playwright.sync_api import sync_playwright

    from app.lab.ui import LabUi

    lab = Lab(LabConfig(recordings_dir=str(tmp_path / "rec")))
    lab.start()
    ui = LabUi(lab, port=free_port())
    ui.start()
    url = f"http://127.0.0.1:{ui.port}/"
    caplog.set_level("WARNING", logger="app")
    try:
        with sync_playwright() as p:
            first = tmp_path / "profile-1"
            ctx = launch_chromium(p, first)
            page = ctx.new_page()
            page.goto(url)
            page.wait_for_selector("canvas", timeout=60000)
            wait_for(lambda: len(ui.server.get_clients()) == 1, 60)
            seq = lab.snapshot.seq
            wait_for(lambda: ui._last_seq > seq + 20, 30)  # frames are being sent
            pids = _chromium_pids(first)
            assert pids
            for pid in pids:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
            wait_for(lambda: len(ui.server.get_clients()) == 0, 60)
            with contextlib.suppress(Exception):  # its browser is gone
                ctx.close()
            status = ui.status.content
            wait_for(lambda: ui.status.content != status, 20)  # the status still updates
            assert ui._thread is not None and ui._thread.is_alive() and lab.alive

            ctx = launch_chromium(p, tmp_path / "profile-2")
            page = ctx.new_page()
            page.goto(url)
            page.wait_for_selector("canvas", timeout=60000)
            wait_for(lambda: len(ui.server.get_clients()) == 1, 60)
            seq = ui._last_seq
            wait_for(lambda: ui._last_seq > seq + 20, 30)
            ctx.close()
    finally:
        ui.stop()
        lab.stop()
    errors = [r for r in caplog.records if r.levelname in ("ERROR", "CRITICAL")]
    assert not errors, [r.getMessage() for r in errors]


# --- signals -----------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize(
    "signals", [(signal.SIGTERM,), (signal.SIGINT, signal.SIGINT)], ids=["SIGTERM", "SIGINTx2"]
)
def test_signal_while_the_loop_closes_a_recording_exits_0_with_every_file_complete(
    tmp_path, signals
):
    """The signal is sent the moment the server logs that an episode ends, i.e. while the
    loop closes that episode's recording (flush, footer) and opens the next; a second SIGINT
    (an impatient Ctrl-C) lands during the shutdown's own flush. The process must exit 0 and
    every recording verify. (The what-if runs do not exist yet: not tested.)"""
    proc, base = start_serve(tmp_path)
    err = tmp_path / "serve.err"
    try:
        assert call(base, "POST", "/api/push", {"force_n": 100.0})[0] == 202
        wait_for(lambda: call(base, "GET", "/api/state")[1]["time_s"] > 1.0, 30)
        seen = err.read_text().count("ends: reset from the API")
        threading.Thread(target=call, args=(base, "POST", "/api/reset"), daemon=True).start()
        wait_for(lambda: err.read_text().count("ends: reset from the API") > seen, 30, 0.001)
        for sig in signals:
            proc.send_signal(sig)
            time.sleep(0.05)
        rc = proc.wait(60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    log_text = err.read_text()
    assert rc == 0, log_text[-3000:]
    assert "lab loop stopped" in log_text
    files = sorted((tmp_path / "rec").glob("*.rrd"))
    assert len(files) >= 1 and not list((tmp_path / "rec").glob("*.incomplete"))
    for path in files:
        out = verify(path)
        assert out.returncode == 0, f"{path.name}: {out.stdout}{out.stderr}"


# --- floods ------------------------------------------------------------------------------------
@pytest.mark.slow
def test_push_flood_is_refused_with_429_beyond_the_rate_and_the_loop_runs_on(tmp_path):
    """40 connections send pushes as fast as they are answered for 3 s (hundreds per second
    offered) at a real `pushlab serve`. Beyond LabConfig.max_pushes_per_s (20/s, burst 20)
    each gets a 429 with Retry-After and the rate in its message; what got through is within
    what the bucket allows; no 5xx; the simulation holds only the pushes still to act; the
    loop runs on, not starved: its real-time factor over the flood is at least half the one
    over the 3 s before it, measured the same way on the same (shared) machine, so what
    other jobs take is in both. (Before pushes over the
    rate were refused ahead of FastAPI, a flood from 4 connections dropped it to 0.6-0.8;
    `pushlab bench --soak` measures 0.98-1.02 over its floods.)"""
    proc, base = start_serve(tmp_path)
    port = int(base.rsplit(":", 1)[1])
    try:
        from app.bench.soak_user import ApiClient

        # The what-if worker warms up (a second process, ~1 core for a few seconds) just after
        # the server is up: measure both windows after it, so they compare the flood only.
        deadline = time.monotonic() + 60.0
        while not call(base, "GET", "/api/state")[1]["whatif"]["worker"]["ready"]:
            assert time.monotonic() < deadline, "the what-if worker never got ready"
            time.sleep(0.2)
        _, sb, _ = call(base, "GET", "/api/state")
        wb = time.monotonic()
        time.sleep(3.0)
        _, s0, _ = call(base, "GET", "/api/state")
        rtf_before = (s0["sim_total_s"] - sb["sim_total_s"]) / (time.monotonic() - wb)
        clients = [ApiClient("127.0.0.1", port) for _ in range(40)]
        details: list[str] = []
        retry_after: set[str] = set()
        w0 = time.monotonic()
        stop_at = w0 + 3.0

        def hammer(c: ApiClient) -> None:
            while time.monotonic() < stop_at:
                status, payload, headers = c.request(
                    "POST", "/api/push", {"force_n": 10.0, "duration_s": 0.05}
                )
                if status == 429 and len(details) < 5:
                    details.append(json.loads(payload)["detail"])
                    retry_after.add(headers.get("retry-after", ""))

        threads = [threading.Thread(target=hammer, args=(c,)) for c in clients]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        w1 = time.monotonic()
        _, s1, _ = call(base, "GET", "/api/state")
        answers: dict[str, int] = {}
        for c in clients:
            for (_, _, code), n in c.answers.items():
                answers[code] = answers.get(code, 0) + n
        offered = sum(answers.values()) / (w1 - w0)
        rtf = (s1["sim_total_s"] - s0["sim_total_s"]) / (w1 - w0)
        print(
            f"\nflood: {answers} in {w1 - w0:.2f} s ({offered:.0f}/s); lab RTF over it "
            f"{rtf:.3f}, over the 3 s before it {rtf_before:.3f}"
        )
        assert offered > 100.0  # hundreds per second
        # The loop is not starved: a flood the rate limits did not stop would take it far
        # below half its pace. Not a speed target (the machine is shared: one run in four
        # measured 0.72 of the pace before the flood while a soak ran beside it; alone
        # 0.99-1.00; the benchmark has the figures).
        assert rtf >= 0.5 * rtf_before, (rtf, rtf_before)
        assert set(answers) == {"202", "429"}, answers
        assert answers["202"] <= 20.0 + 20.0 * (w1 - w0) + 1
        assert answers["429"] > answers["202"]
        assert retry_after == {"1"}
        assert "at most 20 per second (LabConfig.max_pushes_per_s)" in details[0]
        assert s1["pushes_total"] - s0["pushes_total"] == answers["202"]
        # The sim keeps only pushes still to act (0.05 s each, a few at a time; 4 seen here),
        # not every one accepted.
        assert s1["n_pushes_in_sim"] < 20 < answers["202"]
        assert len(s1["pushes"]) == 20
        advancing(base)
        # Resets have their own, lower rate (each builds a new robot): 2/s, burst 2. Sent at
        # once: one after the other, each waits for its new robot, and on a loaded machine
        # that took over 0.5 s a reset, so the bucket refilled between them (all 200).
        codes: list[int] = []
        resets = [
            threading.Thread(target=lambda: codes.append(call(base, "POST", "/api/reset")[0]))
            for _ in range(5)
        ]
        for t in resets:
            t.start()
        for t in resets:
            t.join()
        assert codes.count(429) >= 2, codes
        assert 1 <= codes.count(200) <= 3 and set(codes) <= {200, 429}, codes
        advancing(base)
    finally:
        assert stop_serve(proc) == 0
    for path in sorted((tmp_path / "rec").glob("*.rrd")):
        assert verify(path).returncode == 0, path.name


# --- /api/state --------------------------------------------------------------------------------
def test_state_stays_the_same_size_however_many_pushes_an_episode_holds(tmp_path):
    lab = Lab(LabConfig(recordings_dir=str(tmp_path / "rec"), record=False, max_pushes_per_s=1e4))
    lab.start()
    try:
        sizes = {}
        for n in range(1, 301):
            ticket = lab.submit(PushCommand(5.0, float(n % 360), 0.002))
            assert ticket.wait(5.0) and ticket.error is None, ticket.error
            if n in (20, 300):
                time.sleep(0.05)  # a snapshot after the last push
                state = lab.state()
                sizes[n] = len(json.dumps(state))
        assert state["pushes_in_episode"] == 300 and state["pushes_total"] == 300
        assert len(state["pushes"]) == 20 and state["pushes_not_listed"] == 280
        assert [p["id"] for p in state["pushes"]] == list(range(281, 301))
        # The sim forgets finished pushes: only those submitted within the last few ms of
        # sim time are left (6 here; all 300 without forgetting).
        assert state["n_pushes_in_sim"] < 30
        assert sizes[300] <= 1.05 * sizes[20], sizes
    finally:
        lab.stop()
