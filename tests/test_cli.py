"""`pushlab run` as a user calls it: JSON report fields, the .rrd, and clear input errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers import ROOT

RERUN = Path(sys.executable).parent / "rerun"


def _pushlab(*args: str, env_home: Path) -> subprocess.CompletedProcess[str]:
    env = {
        "HOME": str(env_home),
        "XDG_CONFIG_HOME": str(env_home / "config"),
        "XDG_DATA_HOME": str(env_home / "data"),
        "XDG_CACHE_HOME": str(env_home / "cache"),
        "PATH": "/usr/bin:/bin",
    }
    return subprocess.run(
        [sys.executable, "-m", "app.cli", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_stand_with_a_small_push_reports_json(tmp_path):
    out = tmp_path / "out.json"
    proc = _pushlab(
        "run", "--scenario", "stand", "--duration", "5", "--json", str(out),
        "--push-force", "60", "--push-direction", "90", "--push-start", "3",
        "--push-duration", "0.2",
        env_home=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    report = json.loads(out.read_text())
    assert report["scenario"] == "stand" and report["survived"] is True
    assert report["fell_at_s"] is None
    assert report["push"]["impulse_ns"] == pytest.approx(12.0)
    assert report["timing"]["realtime_factor"] > 0
    assert 0.003 < report["push_peak_displacement_m"] < 0.03


def test_walk_writes_a_recording_that_rerun_verifies(tmp_path):
    out, rrd = tmp_path / "walk.json", tmp_path / "walk.rrd"
    proc = _pushlab(
        "run", "--scenario", "walk-in-place", "--duration", "3.2",
        "--json", str(out), "--rrd", str(rrd),
        env_home=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    report = json.loads(out.read_text())
    assert report["method"] == "proposed" and report["survived"]
    assert report["steps"][0]["landed_xy"] is not None
    for key in ("realtime_factor", "mpc_solve_p50_ms", "mpc_solve_p99_ms", "control_tick_p50_us"):
        assert report["timing"][key] > 0
    verify = subprocess.run(
        [str(RERUN), "rrd", "verify", str(rrd)],
        capture_output=True,
        text=True,
        env={"HOME": str(tmp_path), "PATH": "/usr/bin:/bin"},
        timeout=120,
    )
    assert verify.returncode == 0, verify.stderr
    assert rrd.stat().st_size > 100_000


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--push-force", "-5", "--push-start", "1"], "force_n=-5.0 is outside the allowed range"),
        (["--push-force", "50", "--push-start", "1", "--push-duration", "0"], "duration_s=0.0"),
        (["--method", "magic"], "method='magic' is unknown; valid methods: proposed"),
        (["--scenario", "dance"], "scenario='dance' is unknown; valid scenarios: stand"),
        (["--t-dsp", "2"], "t_dsp_s=2.0 is outside the allowed range"),
    ],
)
def test_bad_input_is_refused_with_the_value_and_range(tmp_path, args, message):
    proc = _pushlab("run", "--duration", "0.1", *args, env_home=tmp_path)
    assert proc.returncode == 2
    assert message in proc.stderr
