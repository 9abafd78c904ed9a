"""Many clients at once, through a real uvicorn on 127.0.0.1: concurrent pushes, controller
switches and resets. Nothing is lost or applied twice, and every answer agrees with
/api/state afterwards.

Each request is answered either as applied (with what the loop did) or refused with a 4xx
that says why (a lab with command rate limits answers 429): a refused command must leave no
trace, an applied one exactly one.
"""

from __future__ import annotations

import json
import threading
import time
import urllib.error
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import pytest

from app.lab.config import LabConfig
from app.lab.loop import Lab
from tests.helpers import api_server, wait_for


@pytest.fixture
def server(tmp_path):
    lab = Lab(LabConfig(recordings_dir=str(tmp_path / "rec")))
    lab.start()
    with api_server(lab) as base:
        yield base, lab
    lab.stop()


def call(base: str, method: str, path: str, body: Any = None) -> tuple[int, Any]:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(base + path, data=data, method=method)
    if data is not None:
        req.add_header("Content-Type", "application/json")
    try:
        with urllib.request.urlopen(req, timeout=30) as resp:
            return resp.status, json.loads(resp.read())
    except urllib.error.HTTPError as err:
        return err.code, json.loads(err.read())


def all_at_once(requests: list[tuple[str, str, Any]], base: str) -> list[tuple[int, Any]]:
    """Send every request from its own thread, released together."""
    gate = threading.Barrier(len(requests))

    def send(req: tuple[str, str, Any]) -> tuple[int, Any]:
        gate.wait()
        return call(base, *req)

    with ThreadPoolExecutor(len(requests)) as pool:
        return list(pool.map(send, requests))


def _refused(status: int, out: Any) -> bool:
    return 400 <= status < 500 and isinstance(out.get("detail"), str) and bool(out["detail"])


def test_concurrent_pushes_are_each_applied_once_and_all_reach_the_sim(server):
    base, lab = server
    wait_for(lambda: call(base, "GET", "/api/state")[1]["time_s"] > 0.3)
    n_before = call(base, "GET", "/api/state")[1]["n_pushes_in_sim"]
    forces = [1.0 + i for i in range(12)]  # 78 N in all: a nudge
    answers = all_at_once(
        [("POST", "/api/push", {"force_n": f, "direction_deg": 90.0}) for f in forces], base
    )
    applied = [out["push"] for status, out in answers if status == 202]
    assert all(status == 202 or _refused(status, out) for status, out in answers), answers
    assert all(out["applied"] for status, out in answers if status == 202)
    assert applied, answers
    ids = sorted(p["id"] for p in applied)
    assert len(set(ids)) == len(ids) and ids == list(range(ids[0], ids[0] + len(ids)))
    # Each answer's force is the one sent (no mix-up between concurrent requests).
    sent = {f for f, (status, _) in zip(forces, answers, strict=True) if status == 202}
    assert {p["force_n"] for p in applied} == sent
    time.sleep(0.1)
    state = call(base, "GET", "/api/state")[1]
    assert state["n_pushes_in_sim"] == n_before + len(applied)
    sim_forces = sorted(p.force_n for p in lab.session.sim.pushes[-len(applied) :])
    assert sim_forces == sorted(sent)
    listed = {p["id"]: p for p in state["pushes"]}
    for p in applied:
        assert listed[p["id"]]["force_n"] == p["force_n"]
        assert listed[p["id"]]["start_s"] == p["start_s"]  # the start the answer promised
    last = max(ids)
    assert all(listed[i]["outcome"] == "superseded" for i in ids if i != last)
    assert listed[last]["outcome"] in ("scheduled", "acting", "settling", "recovered")
    assert state["last_push"]["id"] == last


def test_concurrent_switches_and_resets_apply_once_each_and_the_state_agrees(server):
    base, lab = server
    _, s0 = call(base, "GET", "/api/state")
    e0 = s0["episode"]
    configs = [
        {"method": "krause", "t_dsp_s": 0.2},
        {"method": "fixed", "dsp_scaler": False},
        {"method": "zmp-mpc", "t_dsp_s": 0.25, "dsp_scaler": True},
        {"method": "instant-cp"},
        {"method": "proposed", "t_dsp_s": 0.3, "dsp_scaler": True},
    ]
    requests = [("PUT", "/api/config", c) for c in configs] + [("POST", "/api/reset", None)] * 3
    answers = all_at_once(requests, base)
    episodes = []  # (episode, settings changes or None for a reset)
    for (_, path, body), (status, out) in zip(requests, answers, strict=True):
        if status >= 400:
            assert _refused(status, out), out
            continue
        assert status == 200, out
        if path == "/api/reset":
            episodes.append((out["episode"], None))
        else:
            ctl = out["controller"]
            assert ctl["applied"] == "now", ctl
            episodes.append((ctl["episode"], body))
    assert episodes
    # One new episode per applied command, numbered without gaps or repeats.
    numbers = sorted(e for e, _ in episodes)
    assert numbers == list(range(e0 + 1, e0 + 1 + len(episodes))), numbers
    # Fold the applied changes in the order the loop applied them (= episode order).
    expected = dict(s0["settings"])
    for _, change in sorted(episodes, key=lambda e: e[0]):
        if change is not None:
            expected.update(change)
    state = call(base, "GET", "/api/state")[1]
    assert state["episode"] == numbers[-1]
    assert state["settings"] == expected and state["pending"] == {}
    assert lab.session.config.method == expected["method"]
    assert lab.session.config.t_dsp_s == expected["t_dsp_s"]
    assert lab.session.config.dsp_scaler == expected["dsp_scaler"]
    # ... and it walks on in the last episode.
    t0 = state["time_s"]
    wait_for(lambda: (s := call(base, "GET", "/api/state")[1])["time_s"] > t0 + 0.2 and s)
    assert call(base, "GET", "/api/state")[1]["episode"] == numbers[-1]


def test_concurrent_changes_for_the_next_reset_are_all_kept(server):
    base, lab = server
    _, s0 = call(base, "GET", "/api/state")
    changes = [
        {"method": "krause", "apply": "reset"},
        {"dsp_scaler": True, "apply": "reset"},
        {"t_dsp_s": 0.2, "apply": "reset"},
    ]
    answers = all_at_once([("PUT", "/api/config", c) for c in changes], base)
    assert all(status == 200 for status, _ in answers), answers
    assert all(out["controller"]["applied"] == "at next reset" for _, out in answers)
    state = call(base, "GET", "/api/state")[1]
    assert state["pending"] == {"method": "krause", "dsp_scaler": True, "t_dsp_s": 0.2}
    assert state["episode"] == s0["episode"] and state["settings"] == s0["settings"]
    status, out = call(base, "POST", "/api/reset")
    assert status == 200 and out["episode"] == s0["episode"] + 1
    state = call(base, "GET", "/api/state")[1]
    assert state["settings"] == {
        "method": "krause",
        "dsp_scaler": True,
        "t_dsp_s": 0.2,
        "overrides": {},
    }
    assert state["pending"] == {}
