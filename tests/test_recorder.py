"""EpisodeRecorder: a real walk becomes a valid .rrd whose plots hold the values we logged."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.bench.process_stats import process_sample
from app.core.recorder import POINTS, SERIES, EpisodeRecorder, episode_metadata
from app.core.session import Session, SessionConfig
from controller.telemetry import Telemetry

RERUN_CLI = Path(sys.executable).with_name("rerun")
WALK_S = 3.2  # the walk starts at 2 s; the first step lands at ~2.9 s
DECIMATION = 10
FLUSH_EVERY = 200  # samples: 1 s of sim time at 200 Hz


def _verify(path: Path) -> None:
    out = subprocess.run(
        [str(RERUN_CLI), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, f"rerun rrd verify {path} failed:\n{out.stdout}\n{out.stderr}"


def _series(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(sim_time [s], values) of a scalar entity, read back from the file."""
    from rerun.chunk import RrdReader

    times, values = [], []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path != "/" + entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        t_ns = batch.column("sim_time").cast("int64").to_numpy()
        times.append(t_ns * 1e-9)
        values.append(np.array([v[0] for v in batch.column("Scalars:scalars").to_pylist()]))
    assert times, f"no temporal data for {entity} in {path}"
    t, v = np.concatenate(times), np.concatenate(values)
    order = np.argsort(t, kind="stable")
    return t[order], v[order]


def _entities(path: Path) -> set[str]:
    from rerun.chunk import RrdReader

    return {chunk.entity_path for chunk in RrdReader(path).stream()}


@pytest.fixture(scope="module")
def walk(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A 3.2 s in-place walk recorded at 200 Hz, with the per-call costs and flush counts."""
    root = tmp_path_factory.mktemp("walk")
    config = SessionConfig(scenario="walk-in-place", method="proposed")
    session = Session(config)
    path = root / "walk.rrd"
    recorder = EpisodeRecorder(
        path, episode_metadata(config), decimation=DECIMATION, flush_every_samples=FLUSH_EVERY
    )
    counts = {"flush": 0, "send_columns": 0}
    flush_s: list[float] = []
    inner_flush, inner_send = recorder.flush, recorder._rec.send_columns

    def counting_flush() -> None:
        counts["flush"] += 1
        t0 = time.perf_counter()
        inner_flush()
        flush_s.append(time.perf_counter() - t0)

    def counting_send(*args: Any, **kwargs: Any) -> None:
        counts["send_columns"] += 1
        inner_send(*args, **kwargs)

    recorder.flush = counting_flush  # type: ignore[method-assign]
    recorder._rec.send_columns = counting_send  # type: ignore[method-assign]

    logged: list[tuple[float, float]] = []
    call_s: list[float] = []
    for _ in range(int(round(WALK_S / session.sim.dt_s))):
        session.tick()
        tel = session.telemetry
        if tel is None:
            continue
        logged.append((tel.time_s, float(tel.cp_xy[0])))
        t0 = time.perf_counter()
        recorder.log_tick(tel)
        call_s.append(time.perf_counter() - t0)
    recorder.log_footsteps(session.steps_report())
    recorder.close()
    return {
        "path": path,
        "logged": np.array(logged),
        "call_s": np.array(call_s),
        "flush_s": np.array(flush_s),
        "counts": counts,
        "recorder": recorder,
    }


def test_recording_of_a_walk_passes_rerun_verify(walk: dict[str, Any]) -> None:
    _verify(walk["path"])


def test_cp_x_series_holds_the_sampled_telemetry_values(walk: dict[str, Any]) -> None:
    t, v = _series(walk["path"], "plots/cp/x/measured")
    expected = walk["logged"][::DECIMATION]  # the recorder samples the 1st, 11th, ... call
    assert abs(len(t) - WALK_S * 200) <= 5
    assert len(t) == len(expected)
    np.testing.assert_allclose(t, expected[:, 0], atol=1e-9)  # durations are stored in ns
    np.testing.assert_array_equal(v, expected[:, 1])  # Scalars are float64: exact


def test_every_series_and_the_world_are_in_the_file(walk: dict[str, Any]) -> None:
    from rerun.chunk import RrdReader

    entities = _entities(walk["path"])
    missing = {"/" + s.path for s in SERIES} - entities
    missing |= {"/" + p[0] for p in POINTS} - entities
    missing |= {"/episode", "/world/footsteps/planned", "/world/footsteps/landed"} - entities
    assert not missing, f"entities missing from the recording: {sorted(missing)}"
    assert RrdReader(walk["path"]).blueprints(), "the default blueprint was not saved"
    _, ssp = _series(walk["path"], "plots/phase/ssp_flag")
    assert set(np.unique(ssp)) == {0.0, 1.0}, "the walk has both SSP and DSP samples"


def test_flushes_follow_the_flush_period_not_the_tick_rate(walk: dict[str, Any]) -> None:
    """3.2 s at 2 kHz is 6400 ticks, 640 samples at every 10th: three full blocks of 200
    and the rest (40) at close, so 4 flushes; and the file holds, for every series, exactly
    those 4 chunks of 200, 200, 200 and 40 rows (read back from the .rrd)."""
    from rerun.chunk import RrdReader

    n_samples = round(WALK_S * 2000) // DECIMATION
    assert n_samples == 640
    blocks = [FLUSH_EVERY] * (n_samples // FLUSH_EVERY) + [n_samples % FLUSH_EVERY]
    assert blocks == [200, 200, 200, 40]
    counts = walk["counts"]
    assert counts["flush"] == len(blocks)  # periodic flushes plus the one in close()
    assert counts["send_columns"] == len(blocks) * (len(SERIES) + len(POINTS))
    rows: dict[str, list[int]] = {}
    for chunk in RrdReader(walk["path"]).stream():
        if not chunk.is_static and chunk.entity_path.startswith("/plots/"):
            rows.setdefault(chunk.entity_path, []).append(chunk.to_record_batch().num_rows)
    assert set(rows) == {"/" + s.path for s in SERIES}
    for path, sizes in rows.items():
        assert sorted(sizes, reverse=True) == blocks, path
    call_us = walk["call_s"] * 1e6
    sampled = np.arange(len(call_us)) % DECIMATION == 0
    flushing = np.zeros(len(call_us), dtype=bool)
    flushing[np.argsort(call_us)[-counts["flush"] :]] = True
    # Printed, not asserted: timing assertions are flaky on shared machines.
    print(
        f"\nlog_tick (incl. ~0.1 µs timer): {call_us[~flushing].mean():.2f} µs mean when "
        f"buffering; {np.median(call_us[~sampled]):.2f} µs skipped ticks, "
        f"{np.median(call_us[sampled & ~flushing]):.2f} µs sampled ticks; flush of "
        f"{FLUSH_EVERY} samples {np.median(walk['flush_s']) * 1e3:.1f} ms; "
        f"file {walk['path'].stat().st_size / 1e3:.0f} kB for {WALK_S} s"
    )


def test_close_twice_and_logging_after_close_are_harmless(tmp_path: Path) -> None:
    path = tmp_path / "twice.rrd"
    with EpisodeRecorder(path, {"scenario": "stand"}, decimation=1) as recorder:
        recorder.log_tick(Telemetry.empty())
        recorder.close()
        recorder.close()
        recorder.log_tick(Telemetry.empty())
        recorder.log_event(0.1, "fall", "after close")
    assert recorder.closed
    _verify(path)


def test_nan_and_inf_telemetry_do_not_raise_and_are_stored_as_nan(tmp_path: Path) -> None:
    path = tmp_path / "nan.rrd"
    recorder = EpisodeRecorder(path, {"scenario": "walk-in-place"}, decimation=1)
    good = Telemetry.empty()
    bad = replace(
        good,
        time_s=0.0005,
        cp_xy=np.array([math.nan, math.inf]),
        zmp_meas_xy=np.array([math.nan, math.nan]),
        f_opt_xy=np.array([-math.inf, 0.1]),
        t_ssp_opt_s=math.nan,
        dsp_s=math.inf,
    )
    no_time = replace(good, time_s=math.nan)
    for tel in (good, bad, no_time, replace(good, time_s=0.001)):
        recorder.log_tick(tel)
    recorder.log_push(0.001, [math.nan, 0.0, 0.0], [0.0, 0.0, 0.9])
    recorder.log_push(0.001, [-225.0, 0.0, 0.0], [math.inf, 0.0, 0.9])
    recorder.log_event(math.nan, "solver_failure", "time unknown")
    recorder.log_footsteps([{"index": 0, "support": "L", "planned_xy": [math.nan, 0.0]}])
    recorder.close()
    _verify(path)
    t, cp_x = _series(path, "plots/cp/x/measured")
    np.testing.assert_allclose(t, [0.0, 0.0005, 0.001], atol=1e-9)  # the NaN-time row is dropped
    assert cp_x[0] == 0.0 and math.isnan(cp_x[1])
    _, cp_y = _series(path, "plots/cp/y/measured")
    assert math.isnan(cp_y[1]), "inf is stored as NaN"


def test_push_arrow_events_and_solver_failures_are_recorded(tmp_path: Path) -> None:
    path = tmp_path / "push.rrd"
    with EpisodeRecorder(path, {"scenario": "paper-fig3a", "pushes": []}, decimation=1) as rec:
        rec.log_event(0.0, "push_start", "225 N toward -x (270°) for 0.2 s")
        for i in range(5):
            tel = replace(Telemetry.empty(), time_s=i * 0.005, mpc_found=i != 3)
            rec.log_push(tel.time_s, [-225.0, 0.0, 0.0], [0.0, 0.0, 0.93])
            rec.log_tick(tel)
        rec.log_tick(replace(Telemetry.empty(), time_s=0.1))  # no push since: arrow cleared
        rec.log_event(0.2, "push_end", "")
    _verify(path)
    entities = _entities(path)
    assert {"/world/push", "/events"} <= entities
    from rerun.chunk import RrdReader

    texts = [
        text
        for chunk in RrdReader(path).stream()
        if chunk.entity_path == "/events"
        for text in chunk.to_record_batch().column("TextLog:text").to_pylist()
    ]
    flat = [t for row in texts for t in row]
    assert any("[solver_failure] CP-MPC failed" in t for t in flat), flat
    assert any(t.startswith("[push_start]") for t in flat), flat


def test_closed_recorders_leave_no_rerun_threads_behind(tmp_path: Path) -> None:
    """rerun 0.41 keeps a closed stream (2 threads, its buffers) in a registry, and
    `send_blueprint`'s temporary blueprint stream alive through its memory sink: +4 threads
    per recording before app/core/recorder.py freed both (release_streams, send_blueprint)."""
    EpisodeRecorder(tmp_path / "warm.rrd", {"scenario": "stand"}).close()  # rerun's own start
    before = process_sample().threads
    for i in range(5):
        rec = EpisodeRecorder(tmp_path / f"{i}.rrd", {"scenario": "stand"}, decimation=1)
        rec.log_tick(Telemetry.empty())
        rec.close()
        assert rec.error is None
    assert process_sample().threads == before
    _verify(tmp_path / "4.rrd")


def _blueprint_paths(path: Path) -> set[str]:
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    (store,) = reader.blueprints()
    return {chunk.entity_path for chunk in reader.stream(store=store)}


def test_every_recording_logs_the_same_blueprint_entity_paths(tmp_path: Path) -> None:
    """Read back from two files: the blueprint's views and containers are logged under the
    same ids (`/view/<uuid>`) in every recording of a process. rerun interns entity path
    parts for good, so fresh ids per episode cost the live lab ~20 kB per episode that never
    came back (docs/soak/README.md)."""
    paths = []
    for i in range(2):
        rec = EpisodeRecorder(tmp_path / f"{i}.rrd", {"scenario": "stand", "episode": i})
        rec.close()
        paths.append(_blueprint_paths(tmp_path / f"{i}.rrd"))
    views = {p for p in paths[0] if p.startswith(("/view/", "/container/"))}
    assert len(views) >= 10, paths[0]  # the blueprint is there
    assert paths[0] == paths[1]
