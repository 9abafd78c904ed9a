"""pushlab sweep: real episodes on a local pool and on a real Dask cluster give the same DPs.

The tiny sweep (one method, one timing case, three directions, 800 N cap at 80 N s
resolution, one monotonicity re-check at half the answer, 1 s survive window) is three rounds
(probe the cap, one bisection, the re-check): ~9 real episodes per engine, each forked from
its worker's pre-push history (tests/test_fork_at_push.py shows forked = full, bit for bit).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import pytest

from app.batch.engines import DaskEngine, EngineError, LocalPoolEngine, make_engine
from app.batch.polygons import PolygonError, dp_area_ns2, dp_vertices_xy, percent_larger
from app.batch.sweep import SweepConfig, SweepError, run_sweep
from app.batch.trials import TrialCache, TrialOutcome
from app.cli.sweep import add_sweep_parser
from controller.methods import method_names

TINY = SweepConfig(
    methods=("proposed",),
    remaining_fractions=(0.7,),
    n_directions=3,
    resolution_ns=80.0,
    max_force_n=800.0,
    check_fractions=(0.5,),
    survive_after_s=1.0,
)


def _engine_independent(result_dict: dict) -> dict:
    return {k: v for k, v in result_dict.items() if k != "run"}


def _final_states(cache_path: Path) -> dict[str, str]:
    """Trial key -> hash of its final qpos/qvel bytes, from a sweep's cache file."""
    recs = [json.loads(line) for line in cache_path.read_text().splitlines()]
    assert all(r["forked"] for r in recs)
    return {r["key"]: r["state_sha256"] for r in recs}


@pytest.fixture(scope="module")
def local_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp("local")
    engine = LocalPoolEngine(workers=2)
    try:
        result = run_sweep(TINY, engine, TrialCache(out / "cache.jsonl"))
    finally:
        engine.close()
    return result.to_dict(), out


@pytest.mark.slow
def test_local_pool_bisects_every_direction_and_rechecks_below(local_run) -> None:
    res, _ = local_run
    assert [d["direction_deg"] for d in res["directions"]] == [0.0, 120.0, 240.0]
    assert res["run"]["trials_run"] == len(res["episodes"]) > 3
    # One history (one method, one case), simulated at most once by each of the 2 workers.
    assert res["run"]["forked"] and 1 <= res["run"]["histories_simulated"] <= 2
    for d in res["directions"]:
        eps = [e for e in res["episodes"] if e["direction_deg"] == d["direction_deg"]]
        assert eps[-1]["force_n"] == max(e["force_n"] for e in eps)  # sorted by force
        # The answer is a survived force (or 0 N, assumed), and every answer below 400 N has
        # a failure within one resolution step above it.
        survived = {e["force_n"] for e in eps if e["survived"]}
        failed = {e["force_n"] for e in eps if not e["survived"]}
        assert d["force_n"] == 0.0 or d["force_n"] in survived
        if not d["at_cap"]:
            assert min(f for f in failed if f > d["force_n"]) - d["force_n"] <= TINY.resolution_n
        assert d["non_monotonic"] == any(f < d["force_n"] for f in failed)
        assert d["impulse_ns"] == pytest.approx(d["force_n"] * 0.2)  # 0.2 s pushes
        # The bracketing trials carry their limit logs: the episode's own, and a push that
        # felled the robot used up at least the ankle (P₀ on its box) before it fell.
        at = {e["force_n"]: e["limits_bound_s"] for e in eps}
        assert d["limits_bound_s_at_answer"] == at.get(d["force_n"], {})
        fall = d["limits_bound_s_first_fall_above"]
        if not d["at_cap"]:
            assert fall == at[min(f for f in failed if f > d["force_n"])]
            assert fall.get("zmp_x", 0.0) + fall.get("zmp_y", 0.0) > 0.0, fall
        # The pushed step's log: the same trials', a part of the whole log's time.
        steps_at = {e["force_n"]: e["limits_bound_pushed_step_s"] for e in eps}
        assert d["limits_bound_pushed_step_s_at_answer"] == steps_at.get(d["force_n"], {})
        for f, step in steps_at.items():
            for name, t in step.items():
                assert 0.0 < t <= at[f][name] + 1e-9, (f, name)
    # Three directions 120° apart: a triangle of three sectors ½ r_i r_j sin 120° (closed
    # form, not app/batch/polygons.py).
    (area,) = res["areas"]
    r = [d["impulse_ns"] for d in res["directions"]]
    triangle = math.sqrt(3.0) / 4.0 * (r[0] * r[1] + r[1] * r[2] + r[2] * r[0])
    assert area["area_ns2"] == pytest.approx(triangle, rel=1e-12)
    assert area["area_ns2"] > 0.0


@pytest.mark.slow
def test_dask_cluster_gives_bit_identical_results(local_run, tmp_path: Path) -> None:
    from distributed import LocalCluster

    local, out = local_run
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        engine = make_engine("dask", address=cluster.scheduler_address)
        try:
            assert isinstance(engine, DaskEngine) and engine.workers == 2
            result = run_sweep(TINY, engine, TrialCache(tmp_path / "cache.jsonl"))
        finally:
            engine.close()
    dask = result.to_dict()
    assert dask["run"]["trials_run"] == local["run"]["trials_run"]
    assert json.dumps(_engine_independent(dask)) == json.dumps(_engine_independent(local))
    # Forked in a Dask worker's task thread or in a pool process: the same final states.
    assert _final_states(tmp_path / "cache.jsonl") == _final_states(out / "cache.jsonl")


@pytest.mark.slow
def test_resume_from_cache_runs_no_trial(local_run) -> None:
    local, out = local_run
    engine = LocalPoolEngine(workers=1)
    try:
        # Forked trials were cached; a run from scratch finds them under the same keys.
        again = run_sweep(TINY, engine, TrialCache(out / "cache.jsonl"), fork=False).to_dict()
    finally:
        engine.close()
    assert again["run"]["trials_run"] == 0
    assert again["run"]["rounds"] == 0
    assert again["run"]["trials_cached"] == local["run"]["trials_run"]
    assert _engine_independent(again) == _engine_independent(local)


def test_cache_lines_from_before_forking_still_load(tmp_path: Path) -> None:
    path = tmp_path / "cache.jsonl"
    old = {"key": "k1", "survived": False, "fell_at_s": 6.5, "wall_s": 9.0, "trial": "..."}
    path.write_text(json.dumps(old) + "\n" + '{"key": "k2", "surv')  # + a torn last line
    cache = TrialCache(path)
    assert cache.known == {"k1": TrialOutcome(False, 6.5, 9.0, "", False, False)}


def test_dp_area_of_a_known_polygon() -> None:
    # A square of half-diagonal 10 N s at 0/90/180/270°: area 2 * 10² = 200 (N s)².
    assert dp_area_ns2([0, 90, 180, 270], [10, 10, 10, 10]) == pytest.approx(200.0)
    # Order of the input does not matter; vertices go around by θ.
    assert dp_area_ns2([270, 0, 180, 90], [10, 10, 10, 10]) == pytest.approx(200.0)
    # Twelve directions, unit impulse: a regular dodecagon, area 3 r².
    assert dp_area_ns2([30 * k for k in range(12)], [1.0] * 12) == pytest.approx(3.0)
    # Paper convention: θ = 90° points toward +x, θ = 0° toward −y.
    v = dp_vertices_xy([0, 90, 180], [1, 2, 3])
    assert v[1] == pytest.approx([2.0, 0.0]) and v[0] == pytest.approx([0.0, -1.0])
    # A kite: triangles (0,-1),(2,0),(0,3) and (0,3),(-1,0),(0,-1) → (4*2 + 4*1)/2 = 6.
    assert dp_area_ns2([0, 90, 180, 270], [1, 2, 3, 1]) == pytest.approx(6.0)
    assert percent_larger(110.9, 100.0) == pytest.approx(10.9)
    with pytest.raises(PolygonError, match="at least 3"):
        dp_area_ns2([0, 90], [1, 1])
    with pytest.raises(PolygonError, match=r"\(0, inf\)"):
        percent_larger(1.0, 0.0)
    assert not math.isnan(dp_area_ns2([0, 120, 240], [0, 0, 0]))


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pushlab")
    add_sweep_parser(parser.add_subparsers(dest="command", required=True))
    return parser


def test_cli_refuses_an_unknown_method_listing_the_valid_ones(capsys, tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        _parser().parse_args(["sweep", "--methods", "proposed,bogus", "--out", str(tmp_path)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "'bogus'" in err
    for name in method_names():
        assert name in err


def test_cli_defaults_are_the_paper_protocol(tmp_path: Path) -> None:
    args = _parser().parse_args(["sweep", "--out", str(tmp_path)])
    assert args.methods == ("proposed", "krause", "instant-cp", "zmp-mpc")
    assert args.remaining == (0.7, 0.5, 0.3) and args.directions == 12
    assert args.engine is None and args.address is None  # local pool unless an address is given
    assert args.no_fork is False  # trials fork from the shared pre-push history by default
    assert args.func.__name__ == "cmd_sweep"


def test_cli_wholebody_rate_reaches_every_trial_and_its_cache_key(tmp_path: Path) -> None:
    from app.batch.sweep import Cell, _trial
    from app.cli.sweep import config_from_args

    default = config_from_args(_parser().parse_args(["sweep", "--out", str(tmp_path)]))
    fast = config_from_args(
        _parser().parse_args(["sweep", "--out", str(tmp_path), "--wholebody-hz", "2000"])
    )
    assert default.wholebody_hz == 500.0 and fast.wholebody_hz == 2000.0
    trials = []
    for cfg in (default, fast):
        variant = cfg.variants()[0]
        assert variant.base().wholebody_hz == cfg.wholebody_hz
        trials.append(_trial(cfg, Cell(variant, 0.7, 90.0), 300.0))
    assert trials[0].key() != trials[1].key()  # a 2 kHz result never answers a 500 Hz query


def test_bad_settings_name_the_value_and_the_range() -> None:
    with pytest.raises(SweepError, match=r"remaining fraction 1.5 .*\(0, 1\]"):
        SweepConfig(remaining_fractions=(1.5,))
    with pytest.raises(SweepError, match=r"max_force_n=5000.0 .*\[1, 2000\]"):
        SweepConfig(max_force_n=5000.0)
    with pytest.raises(SweepError, match="valid methods: proposed"):
        SweepConfig(methods=("nope",))
    with pytest.raises(EngineError, match=r"workers=0 .*\[1, 1024\]"):
        LocalPoolEngine(workers=0)
    with pytest.raises(EngineError, match="valid engines: local, dask"):
        make_engine("ray")
    with pytest.raises(EngineError, match="needs engine 'dask'"):
        make_engine("local", address="tcp://127.0.0.1:8786")
