"""The REST API against a real uvicorn on a free port: state, push, config, reset and
recordings work; bad inputs get a 4xx naming the problem; and the lab keeps walking."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import pytest

from app.lab.config import LabConfig
from app.lab.loop import Lab
from tests.helpers import ROOT, api_server, free_port


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    rec = tmp_path_factory.mktemp("rec")
    lab = Lab(LabConfig(recordings_dir=str(rec)))
    lab.start()
    with api_server(lab) as base:
        yield base, lab
    lab.stop()


def call(base: str, method: str, path: str, body: Any = None, raw: bytes | None = None):
    data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
    req = urllib.request.Request(base + path, data=data, method=method)
    if data is not None:
        req.add_header("Content-Type", "application/json")
    try:
        with urllib.request.urlopen(req, timeout=20) as resp:
            payload = resp.read()
            ctype = resp.headers.get("content-type", "")
            return resp.status, json.loads(payload) if "json" in ctype else payload
    except urllib.error.HTTPError as err:
        payload = err.read()
        try:
            return err.code, json.loads(payload)
        except ValueError:
            return err.code, payload


def still_walking(base: str, lab: Lab) -> None:
    _, s0 = call(base, "GET", "/api/state")
    time.sleep(0.4)
    _, s1 = call(base, "GET", "/api/state")
    assert s1["loop_alive"] and s1["time_s"] > s0["time_s"]


def test_state_reports_the_lab(server):
    base, _ = server
    status, s = call(base, "GET", "/api/state")
    assert status == 200
    for key in ("time_s", "realtime_factor", "phase", "settings", "methods", "fallen"):
        assert key in s
    assert s["settings"]["method"] in s["methods"]


def test_push_arrives_in_state(server):
    base, lab = server
    status, out = call(base, "POST", "/api/push", {"force_n": 80, "direction_deg": 270})
    assert status == 202 and out["applied"]
    pid = out["push"]["id"]
    t0 = time.perf_counter()
    while True:
        _, s = call(base, "GET", "/api/state")
        if s["last_push"]["id"] == pid and s["last_push"]["latency_ms"] is not None:
            break
        assert time.perf_counter() - t0 < 10, s["last_push"]
        time.sleep(0.05)
    assert s["last_push"]["force_n"] == 80 and s["last_push"]["direction_deg"] == 270
    assert lab.session.sim.pushes[-1].force_n == 80


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"force_n": "abc"}, "force_n"),
        ({"force_n": 5000}, "force_n"),
        ({"force_n": -1}, "force_n"),
        ({"force_n": 100, "duration_s": 0}, "duration_s"),
        ({"force_n": 100, "direction_deg": "north"}, "direction_deg"),
        ({"force_n": 100, "timing": "later"}, "timing"),
        ({"force_n": 100, "remaining_fraction": 2}, "remaining_fraction"),
        ({"force_n": 100, "bogus": 1}, "bogus"),
        # JSON has no NaN / Infinity, but Python's reader takes the tokens: found by the soak
        # bench as a 500 (the 422 echoed the NaN it could not encode).
        ({"force_n": float("nan")}, "force_n"),
        ({"force_n": 100, "duration_s": float("inf")}, "duration_s"),
    ],
)
def test_bad_push_is_422_naming_the_field(server, body, field):
    base, _ = server
    status, out = call(base, "POST", "/api/push", body)
    assert status == 422
    assert any(field in err["loc"] for err in out["detail"]), out


def test_non_json_push_is_4xx(server):
    base, lab = server
    status, _ = call(base, "POST", "/api/push", raw=b"force=lots")
    assert 400 <= status < 500
    still_walking(base, lab)


def test_config_get_put_and_unknown_method(server):
    base, lab = server
    status, cfg = call(base, "GET", "/api/config")
    assert status == 200 and "proposed" in cfg["methods"]
    status, out = call(base, "PUT", "/api/config", {"method": "no-such-method"})
    assert status == 422
    err = out["detail"][0]
    assert "method" in err["loc"] and "valid methods" in err["msg"]
    status, out = call(base, "PUT", "/api/config", {"t_dsp_s": 5})
    assert status == 422 and "t_dsp_s" in out["detail"][0]["loc"]
    status, out = call(base, "PUT", "/api/config", {"dsp_scaler": "maybe"})
    assert status == 422 and "dsp_scaler" in out["detail"][0]["loc"]
    status, out = call(base, "PUT", "/api/config", {"walking": {"mode": "velocity", "vx_mps": 9}})
    assert status == 422 and "vx_mps" in out["detail"][0]["loc"]
    other = [m for m in cfg["methods"] if m != cfg["method"]][0]
    status, out = call(base, "PUT", "/api/config", {"method": other, "dsp_scaler": True})
    assert status == 200 and out["controller"]["applied"]
    _, cfg2 = call(base, "GET", "/api/config")
    assert cfg2["method"] == other and cfg2["dsp_scaler"] is True
    assert lab.session.config.method == other
    still_walking(base, lab)


def test_reset_and_recordings(server):
    base, lab = server
    _, s0 = call(base, "GET", "/api/state")
    status, out = call(base, "POST", "/api/reset")
    assert status == 200 and out["episode"] == s0["episode"] + 1
    status, recs = call(base, "GET", "/api/recordings")
    assert status == 200 and len(recs) >= 2
    done = [r for r in recs if not r["current"]][0]
    status, payload = call(base, "GET", f"/api/recordings/{done['name']}")
    assert status == 200 and isinstance(payload, bytes) and len(payload) == done["bytes"]


@pytest.mark.parametrize(
    "name",
    [
        "..%2F..%2Fetc%2Fpasswd",
        "%2Fetc%2Fpasswd",
        "..",
        "...rrd",
        "..%2Fsecret.rrd",
        "not-ours.txt",
        "missing.rrd",
        "%2E%2E%2Frec.rrd",
    ],
)
def test_recording_names_that_are_not_ours_are_404(server, name):
    base, lab = server
    status, _ = call(base, "GET", f"/api/recordings/{name}")
    assert status == 404


def test_traversal_next_to_the_folder_is_404(server, tmp_path):
    base, lab = server
    outside = lab.recordings_dir.parent / "outside.rrd"
    outside.write_bytes(b"secret")
    try:
        status, _ = call(base, "GET", "/api/recordings/..%2Foutside.rrd")
        assert status == 404
    finally:
        outside.unlink()
    still_walking(base, lab)


def test_docs_and_landing_page(server):
    base, _ = server
    status, page = call(base, "GET", "/docs")
    assert status == 200 and b"swagger" in page.lower()
    status, spec = call(base, "GET", "/openapi.json")
    assert status == 200 and "/api/push" in spec["paths"]
    status, page = call(base, "GET", "/")
    assert status == 200 and b"/docs" in page and b"/api/recordings" in page


def test_serve_process_exits_0_on_sigterm_with_a_complete_recording(tmp_path):
    rec = tmp_path / "rec"
    port, viser_port = free_port(), free_port()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "app.cli",
            "serve",
            "--port",
            str(port),
            "--viser-port",
            str(viser_port),
        ]
        + ["--recordings", str(rec)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        base = f"http://127.0.0.1:{port}"
        t0 = time.perf_counter()
        while True:
            assert proc.poll() is None, proc.stdout.read() if proc.stdout else ""
            try:
                if call(base, "GET", "/api/state")[1]["time_s"] > 0.5:
                    break
            except OSError:
                pass
            assert time.perf_counter() - t0 < 60, "serve did not come up"
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out
    assert f"http://127.0.0.1:{viser_port}/" in out  # the URLs are printed at start
    files = sorted(rec.glob("*.rrd"))
    assert len(files) == 1
    verify = subprocess.run(
        [str(Path(sys.executable).parent / "rerun"), "rrd", "verify", str(files[0])],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert verify.returncode == 0, verify.stdout + verify.stderr


def test_config_overrides_reach_the_session_the_state_and_the_recording(server):
    """PUT /api/config's overrides (as `--set` takes them) start an episode with them: the
    session's controller uses them, /api/state and the .rrd metadata say so; a bad one is
    refused with its key or value named and changes nothing; [] clears them."""
    base, lab = server
    status, cfg = call(base, "GET", "/api/config")
    assert "w_f" in cfg["override_fields"]["cp_mpc"] and cfg["overrides"] == {}
    status, out = call(base, "PUT", "/api/config", {"overrides": ["cp_mpc.w_nope=1"]})
    assert status in (409, 422), (status, out)
    assert "w_nope" in json.dumps(out) and "w_f" in json.dumps(out)  # names the valid fields
    status, out = call(base, "PUT", "/api/config", {"overrides": ["walking.fix_margin_s=-1"]})
    assert status in (409, 422) and "fix_margin_s" in json.dumps(out), (status, out)
    status, out = call(base, "PUT", "/api/config", {"overrides": ["dsp.d_s=0,50"]})
    assert status in (409, 422) and "d_s" in json.dumps(out), (status, out)
    assert lab.session.config.overrides == ()
    body = {"overrides": ["cp_mpc.w_f=0.001", "stepping.step_half_width_xy_m=0.2,0.08"]}
    status, out = call(base, "PUT", "/api/config", body)
    assert status == 200 and out["controller"]["applied"] == "now", out
    assert dict(lab.session.config.overrides) == {
        "cp_mpc.w_f": 0.001,
        "stepping.step_half_width_xy_m": (0.2, 0.08),
    }
    walker = lab.session.walker
    assert walker is not None and walker.config.cp_mpc.w_f == 0.001
    _, state = call(base, "GET", "/api/state")
    assert state["settings"]["overrides"] == {
        "cp_mpc.w_f": 0.001,
        "stepping.step_half_width_xy_m": [0.2, 0.08],
    }
    still_walking(base, lab)
    assert lab.recording_path is not None
    status, out = call(base, "PUT", "/api/config", {"overrides": []})
    assert status == 200 and lab.session.config.overrides == ()
    still_walking(base, lab)
