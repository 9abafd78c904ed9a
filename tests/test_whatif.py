"""What-ifs and replays (app/lab/whatif.py, app/lab/whatif_worker.py, app/core/inputs.py):
real MuJoCo in a real second process, no mocks.

- A what-if's ghost is `pushlab run` of the other method with the same push and pre-push
  history, bit for bit (report and final state); with the live settings it is the live robot.
- A replay re-runs an earlier push from its pre-push state, the live robot untouched.
- Bad input is refused naming the value and the allowed set; a crashing ghost or worker is
  reported and the live loop walks on.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from app.batch.fork_at_push import run_full
from app.core.episode import EpisodeConfig, EpisodeRun
from app.core.inputs import History, PushInput
from app.core.pushes import Push
from app.core.session import Session, SessionConfig
from app.lab.commands import CompareWith, LabError, PlayCommand, PushCommand, ReplayCommand
from app.lab.loop import Lab
from app.lab.whatif_worker import FAULT_ENV
from tests.helpers import ROOT, api_server, unlimited, wait_for
from tests.test_api import call
from tests.test_recorder import _entities, _series, _verify


def _report(result: dict) -> dict:
    return {k: v for k, v in result.items() if k != "timing"}


# --- fast: the pieces --------------------------------------------------------------------------


def test_compare_with_parses_the_short_forms_and_builds_the_variant() -> None:
    base = SessionConfig(scenario="walk", method="proposed", dsp_scaler=False)
    assert CompareWith.text("krause").variant(base).method == "krause"
    flipped = CompareWith.text("dsp-flipped").variant(base)
    assert (flipped.method, flipped.dsp_scaler) == ("proposed", True)
    cw = CompareWith.text("zmp-mpc+stepping.w_step=300")
    v = cw.variant(base)
    assert v.method == "zmp-mpc" and v.overrides == (("stepping.w_step", 300.0),)
    assert CompareWith().variant(base) == base  # the live settings: a self-check


def test_compare_with_refuses_unknown_methods_and_overrides_by_name() -> None:
    with pytest.raises(LabError, match=r"method='kraus' is unknown; valid methods: .*krause"):
        CompareWith.text("kraus").validate()
    with pytest.raises(LabError, match=r"compare_with overrides: .*nonsense"):
        CompareWith.text("krause+stepping.nonsense=1").validate()
    with pytest.raises(LabError, match=r"unknown; valid methods"):
        PushCommand(100.0, 90.0, compare_with=CompareWith(method="nope")).validate()
    with pytest.raises(LabError, match=r"push_id=.* is not a push id"):
        ReplayCommand("3").validate()  # type: ignore[arg-type]


def test_a_history_replaying_a_push_input_is_the_full_run_bit_for_bit() -> None:
    """A push that came in at tick 200 (0.1 s), replayed: the run of the config with the push
    from the start (as `pushlab run` and the sweep run it)."""
    base = SessionConfig(scenario="walk", method="proposed")
    push = Push(400.0, 90.0, 0.1 + 1e-9, 0.1)
    history = History(base, [PushInput(200, push, 1)])
    history.advance_to(200)
    history.apply_due()
    run = history.run
    run.n_ticks = 800
    run.advance()
    full = run_full(
        EpisodeConfig(session=SessionConfig(scenario="walk", pushes=(push,)), duration_s=0.4)
    )
    assert run.result().final_state_sha256 == full.result.final_state_sha256
    assert _report(run.result().to_dict()) == _report(full.result.to_dict())
    assert run.final_qpos_qvel() == (full.qpos, full.qvel)


def test_a_push_arriving_after_its_start_is_refused() -> None:
    run = EpisodeRun(
        EpisodeConfig(session=SessionConfig(), duration_s=1.0), Session(SessionConfig())
    )
    run.advance(until_tick=10)
    with pytest.raises(ValueError, match="would have acted on the tick"):
        run.add_push(Push(10.0, 0.0, 0.001, 0.1))


@pytest.fixture(scope="module")
def api(tmp_path_factory):
    """The REST API on a real uvicorn (the worker is never needed: every request is bad)."""
    lab = Lab(unlimited(recordings_dir=str(tmp_path_factory.mktemp("rec")), record=False))
    lab.start()
    with api_server(lab) as base:
        yield base, lab
    lab.stop()


@pytest.mark.parametrize(
    ("body", "words"),
    [
        ({"force_n": 50, "compare_with": "kraus"}, "method='kraus' is unknown; valid methods"),
        (
            {"force_n": 50, "compare_with": {"method": "krause", "overrides": ["stepping.x=1"]}},
            "compare_with overrides",
        ),
        ({"force_n": 50, "compare_with": {"metod": "krause"}}, "metod"),
        ({"force_n": 50, "compare_with": "fixed+cp_mpc.w_f=-1"}, "w_f"),
    ],
)
def test_api_refuses_a_bad_compare_with_naming_it(api, body, words) -> None:
    base, lab = api
    status, out = call(base, "POST", "/api/push", body)
    assert status == 422 and words in json.dumps(out, ensure_ascii=False), out
    assert not lab.whatif.started  # nothing reached the worker


def test_api_replay_of_an_unknown_push_is_a_404_listing_the_episodes_pushes(api) -> None:
    base, _ = api
    status, out = call(base, "POST", "/api/pushes/4242/replay", {"compare_with": "krause"})
    assert status == 404 and "push_id=4242 is not a push of this episode" in out["detail"]
    status, out = call(base, "POST", "/api/pushes/1/replay", {"compare_with": "nope"})
    assert status == 422 and "valid methods" in out["detail"]
    status, out = call(base, "GET", "/api/whatif/77")
    assert status == 404 and "no what-if with id=77" in out["detail"]
    status, out = call(base, "POST", "/api/paper", {"figure": "5b"})
    assert status == 422 and "figure" in json.dumps(out)
    status, state = call(base, "GET", "/api/state")
    assert status == 200 and state["loop_alive"] and state["whatif"]["current"] is None


# --- slow: the live lab and its worker ------------------------------------------------------


@pytest.fixture
def lab(tmp_path):
    lab = Lab(unlimited(recordings_dir=str(tmp_path), whatif_warm=True, whatif_nice=0))
    lab.start()
    lab.submit(PlayCommand(False)).wait()
    yield lab
    lab.stop()


def _step(lab: Lab, seconds: float) -> None:
    from app.lab.drive import run_paused

    run_paused(lab, seconds)


def _ghost_done(lab: Lab, ghost_id: int, timeout_s: float = 120.0):
    ghost = wait_for(lambda: (g := lab.whatif.get(ghost_id)) and g.finished and g, timeout_s)
    return ghost


@pytest.mark.slow
def test_whatif_ghost_is_pushlab_run_of_the_other_method_bit_for_bit(lab, tmp_path) -> None:
    _step(lab, 2.6)
    ticket = lab.submit(PushCommand(180.0, 270.0, compare_with=CompareWith(method="krause")))
    assert ticket.wait(10) and ticket.error is None
    push = ticket.result["push"]
    ghost_id = push["ghosts"][0]
    ghost = _ghost_done(lab, ghost_id)
    assert ghost.status == "done", ghost.error
    info = ghost.to_dict()
    assert info["label"] == "krause" and info["same_as_live"] is None
    # The same push, method and pre-push history, headless, through the CLI.
    end_s = push["start_s"] + push["duration_s"] + 2.05
    out = tmp_path / "run.json"
    cmd = [
        sys.executable, "-m", "app.cli", "run", "--scenario", "walk", "--method", "krause",
        "--push-force", repr(push["force_n"]), "--push-direction", repr(push["direction_deg"]),
        "--push-start", repr(push["start_s"]), "--push-duration", repr(push["duration_s"]),
        "--duration", repr(end_s), "--json", str(out),
    ]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode in (0, 1), proc.stderr
    headless = json.loads(out.read_text())
    assert ghost.result is not None
    assert _report(ghost.result) == _report(headless)
    assert ghost.result["final_state_sha256"] == headless["final_state_sha256"]
    # ...and the outcome the panel shows is the ghost's own (same definitions as the live).
    assert ghost.outcome is not None and ghost.outcome["outcome"] in ("recovered", "fell")
    # The episode's .rrd holds both runs, the ghost under its own entity path.
    wait_for(lambda: ghost.logged, 10)
    path = lab.recording_path
    lab.stop()
    _verify(path)
    entity = f"ghost/{ghost.id}-krause/plots/cp/x/measured"
    assert "/plots/cp/x/measured" in _entities(path) and "/" + entity in _entities(path)
    t, cp_x = _series(path, entity)
    assert t[0] >= push["start_s"] - 1e-3 and t[-1] <= end_s + 1e-3
    assert cp_x[:5].tolist() == [row[1] for row in ghost.samples[:5]]


@pytest.mark.slow
def test_whatif_and_replay_with_the_live_settings_start_from_the_live_bytes(lab) -> None:
    """The live method as the "other" controller: the worker's history of the episode is the
    live run (same_as_live); a replay of that push with krause and another force runs from
    the saved pre-push state while the live robot walks on untouched. A walking command
    before the push is one of the episode's inputs, replayed on its tick."""
    from app.lab.commands import WalkCommand

    _step(lab, 1.5)
    walk = lab.submit(WalkCommand("velocity", 0.1, 0.02, 0.1))
    assert walk.wait(10) and walk.error is None and "restarted" not in walk.result
    _step(lab, 1.3)
    t1 = lab.submit(PushCommand(120.0, 90.0, compare_with=CompareWith()))
    assert t1.wait(10) and t1.error is None
    first = _ghost_done(lab, t1.result["push"]["ghosts"][0])
    assert first.status == "done" and first.same_as_live is True, first.to_dict()
    # Live to the ghost's end: the same final state, bit for bit.
    end_tick = first.result["timing"]["ticks"]
    _step(lab, (end_tick - lab.session.ticks) * lab.session.sim.dt_s)
    assert lab.session.ticks == end_tick
    qpos, qvel = lab.session.sim.data.qpos.tobytes(), lab.session.sim.data.qvel.tobytes()
    assert (first.final_qpos, first.final_qvel) == (qpos, qvel)

    push_id = t1.result["push"]["id"]
    before = lab.session.ticks
    t2 = lab.submit(ReplayCommand(push_id, CompareWith(method="krause"), force_n=150.0))
    assert t2.wait(10) and t2.error is None, t2.error
    replay = _ghost_done(lab, t2.result["ghost"]["id"])
    assert replay.status == "done", replay.error
    assert replay.to_dict()["kind"] == "replay" and replay.job.push.force_n == 150.0
    assert replay.job.push.start_s == first.job.push.start_s
    assert lab.session.ticks == before  # paused: the live robot did not move meanwhile
    state = lab.state()
    assert {g["id"] for g in state["whatif"]["ghosts"]} >= {first.id, replay.id}

    t3 = lab.submit(ReplayCommand(999))
    assert t3.wait(10)
    assert t3.error is not None and "push_id=999 is not a push of this episode" in t3.error
    assert f"[{push_id}]" in t3.error


@pytest.mark.slow
def test_a_crashing_ghost_is_reported_and_the_live_loop_walks_on(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv(FAULT_ENV, "child-raise")
    lab = Lab(unlimited(recordings_dir=str(tmp_path), whatif_warm=True, whatif_nice=0))
    lab.start()
    try:
        wait_for(lambda: lab.whatif.ready.is_set(), 60)
        wait_for(lambda: lab.state()["step_index"] >= 0, 30)
        t = lab.submit(PushCommand(100.0, 90.0, compare_with=CompareWith(method="krause")))
        assert t.wait(10) and t.error is None
        ghost = _ghost_done(lab, t.result["push"]["ghosts"][0])
        assert ghost.status == "failed" and "injected what-if fault" in (ghost.error or "")
        time0 = lab.state()["time_s"]
        wait_for(lambda: lab.state()["time_s"] > time0 + 0.5, 20)
        assert lab.alive and lab.last_error is None
        assert lab.state()["whatif"]["current"]["error"] == ghost.error
    finally:
        lab.stop()


@pytest.mark.slow
def test_a_dead_worker_is_reported_restarted_and_the_live_loop_walks_on(
    tmp_path, monkeypatch
) -> None:
    monkeypatch.setenv(FAULT_ENV, "worker-exit")
    lab = Lab(unlimited(recordings_dir=str(tmp_path), whatif_warm=True, whatif_nice=0))
    lab.start()
    try:
        wait_for(lambda: lab.whatif.ready.is_set(), 60)
        pid = lab.whatif.worker_pid
        t = lab.submit(PushCommand(100.0, 90.0, compare_with=CompareWith(method="krause")))
        assert t.wait(10) and t.error is None
        ghost = _ghost_done(lab, t.result["push"]["ghosts"][0], 30)
        assert ghost.status == "failed" and "died (exit code 3)" in (ghost.error or "")
        wait_for(lambda: lab.whatif.restarts == 1 and lab.whatif.worker_pid != pid, 30)
        time0 = lab.state()["time_s"]
        wait_for(lambda: lab.state()["time_s"] > time0 + 0.5, 20)
        assert lab.alive and lab.last_error is None
    finally:
        lab.stop()


_GHOST_IMPORTS = """
import os, sys, threading
from app.core.inputs import History, PushInput
from app.core.pushes import Push
from app.core.session import SessionConfig
from app.lab.whatif_worker import Job, run_ghost
base = SessionConfig(scenario="walk", method="krause")
push = Push(150.0, 90.0, 0.1 + 1e-9, 0.05)
h = History(base, [PushInput(200, push, 1)])
h.advance_to(200)
h.apply_due()
r, w = os.pipe()
threading.Thread(target=lambda: [None for _ in iter(lambda: os.read(r, 1 << 16), b"")],
                 daemon=True).start()
run_ghost(h, Job(1, 0, base, 200, push, 1, 0.3, "what-if"), w, None)
print("rerun" in sys.modules)
"""


def test_a_ghost_run_imports_nothing_of_rerun() -> None:
    """A ghost run (whatif_worker.run_ghost, as the forked child runs it) leaves rerun out:
    importing it in the child cost each ghost 0.6-1.1 s of CPU before its first frame."""
    out = subprocess.run(
        [sys.executable, "-c", _GHOST_IMPORTS], cwd=ROOT, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "False"


@pytest.mark.slow
def test_the_worker_starts_from_a_folder_with_an_app_package_of_its_own(
    tmp_path, monkeypatch
) -> None:
    """`pushlab serve` run from a web project's folder: its `app/` is not the worker's."""
    from app.lab.whatif import WhatIfPool

    (tmp_path / "app").mkdir()
    (tmp_path / "app" / "__init__.py").write_text("raise SystemExit('the wrong app package')\n")
    monkeypatch.chdir(tmp_path)
    pool = WhatIfPool()
    pool.start()
    try:
        assert wait_for(lambda: pool.ready.is_set(), 60)
        assert pool.restarts == 0 and pool.last_error is None, pool.last_error
    finally:
        pool.stop()


@pytest.mark.slow
def test_the_worker_runs_in_a_session_of_its_own_niced_as_a_session() -> None:
    """Across sessions only the autogroup's nice counts (app/lab/whatif.py): the worker's own
    session carries its nice where the kernel has autogroups, its process nice everywhere."""
    import os
    from pathlib import Path

    from app.lab.whatif import WhatIfPool

    pool = WhatIfPool(nice=7)
    pool.start()
    try:
        wait_for(lambda: pool.ready.is_set(), 60)
        pid = pool.worker_pid
        assert pid is not None and os.getsid(pid) == pid != os.getsid(0)
        own = os.getpriority(os.PRIO_PROCESS, 0)
        assert os.getpriority(os.PRIO_PROCESS, pid) == min(19, own + 7)
        autogroup = Path(f"/proc/{pid}/autogroup")
        if Path("/proc/self/autogroup").exists():
            assert autogroup.read_text().split()[-1] == "7", autogroup.read_text()
        else:
            assert not autogroup.exists()
    finally:
        pool.stop()


@pytest.mark.slow
def test_paper_mode_runs_fig4a_as_pushlab_run_does_with_the_scaler_off_ghost(lab, tmp_path):
    """Paper mode's episode is `pushlab run --scenario paper-fig4a --dsp-scaler on`, and its
    default ghost `... --dsp-scaler off`, both bit for bit."""
    from app.lab.commands import PaperCommand

    t = lab.submit(PaperCommand("4a"))
    assert t.wait(10) and t.error is None
    ghost = _ghost_done(lab, lab.state()["whatif"]["current"]["id"], 240)
    assert ghost.status == "done" and ghost.label == "proposed, DSP scaler off", ghost.error
    end_tick = ghost.result["timing"]["ticks"]
    _step(lab, (end_tick - lab.session.ticks) * lab.session.sim.dt_s)
    assert lab.session.ticks == end_tick and lab.state()["paper"] == "4a"
    live = lab.session.sim.data.qpos.tobytes() + lab.session.sim.data.qvel.tobytes()
    reports = {}
    for scaler in ("on", "off"):
        out = tmp_path / f"{scaler}.json"
        cmd = [sys.executable, "-m", "app.cli", "run", "--scenario", "paper-fig4a"]
        cmd += ["--dsp-scaler", scaler, "--json", str(out)]
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert proc.returncode in (0, 1), proc.stderr
        reports[scaler] = json.loads(out.read_text())
    assert _report(ghost.result) == _report(reports["off"])
    import hashlib

    assert hashlib.sha256(live).hexdigest() == reports["on"]["final_state_sha256"]
    assert lab.session.steps_report() == reports["on"]["steps"]
    push = next(p for p in lab.state()["pushes"] if p["source"] == "paper")
    assert push["start_s"] == reports["on"]["push"]["start_s"]
    # The DSP the scaler shortened (the paper: 0.14 s) against the nominal without it.
    assert push["min_dsp_s"] < 0.2 and ghost.outcome["min_dsp_s"] == pytest.approx(0.3)


@pytest.mark.slow
def test_paper_mode_runs_fig3a_as_pushlab_run_does(lab, tmp_path):
    """Paper mode's Fig. 3(a) is `pushlab run --scenario paper-fig3a` bit for bit (no ghost
    unless one is asked for: the paper shows the proposed method alone)."""
    from app.lab.commands import PaperCommand

    out = tmp_path / "fig3a.json"
    cmd = [sys.executable, "-m", "app.cli", "run", "--scenario", "paper-fig3a"]
    proc = subprocess.run(
        [*cmd, "--json", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr  # survived
    report = json.loads(out.read_text())
    t = lab.submit(PaperCommand("3a"))
    assert t.wait(10) and t.error is None
    state = lab.state()
    assert state["paper"] == "3a" and state["whatif"]["current"] is None
    assert state["episode_settings"]["scenario"] == "paper-fig3a"
    _step(lab, (report["timing"]["ticks"] - lab.session.ticks) * lab.session.sim.dt_s)
    assert lab.session.ticks == report["timing"]["ticks"]
    import hashlib

    live = lab.session.sim.data.qpos.tobytes() + lab.session.sim.data.qvel.tobytes()
    assert hashlib.sha256(live).hexdigest() == report["final_state_sha256"]
    assert lab.session.steps_report() == report["steps"]
    push = next(p for p in lab.state()["pushes"] if p["source"] == "paper")
    assert push["start_s"] == report["push"]["start_s"] and push["force_n"] == 225.0
    assert push["outcome"] == "recovered"
