"""`pushlab bench --soak`: the lab server left running, with a scripted user, for `minutes`.

One `pushlab serve` subprocess (free ports, a tmp recordings folder with a small retention
limit so retention runs too, HOME/XDG in a tmp dir) and app/bench/soak_user.py's scripted user
over the REST API: a push every `push_every_s`, switches, resets, walking commands, pauses,
speed changes, downloads, bad requests and a request flood now and then. Every
`sample_every_s` this process reads the server's resident memory, threads and open file
descriptors from /proc, and the lab's episode, real-time factor and dropped sim time from
/api/state. At the end: SIGTERM (exit code and time checked), then `rerun rrd verify` on
every recording left in the folder.

Figures: RSS first/last/max and its slope per hour and per episode with standard errors and
95 % intervals (app/bench/soak_stats.py: all samples with a Newey-West error, each minute's lowest
RSS, the second half), fitted to the samples after `warmup_s` and `warmup_episodes`
(start-up allocations are not growth), the aim judged against the interval, not the bare
slope; threads and fds first, last and max; the lab's RTF at x1 while playing (median and
5th percentile of its 2 s windows) and the sim time it dropped; every API answer by route
and status; the floods; the recordings verified. The issue's aims (RSS slope < 5 MB/h at a
push every 5 s, no 5xx, every recording verifies) are printed beside the figures. A
benchmark, not a test: the machine is shared, so nothing here fails; the report says what
it saw.

`server_src` runs the server from another source tree (e.g. `git archive` of an older commit)
with this venv, to measure before and after a change with the same user.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from app.bench.process_stats import MEMORY_KINDS, process_sample, resident_by_kind
from app.bench.server_proc import log_tail, start_server
from app.bench.soak_stats import fit_slope_hac, slope_report
from app.bench.soak_user import ApiClient, SoakUser, UserLog

AIM_RSS_MB_PER_H = 5.0
STARTUP_TIMEOUT_S = 180.0
SHUTDOWN_TIMEOUT_S = 30.0
RERUN_CLI = Path(sys.executable).with_name("rerun")


@dataclass(frozen=True)
class SoakConfig:
    """minutes: wall time of the scripted use; push_every_s: mean time between pushes;
    action_every_s: mean time between other actions; flood_every_s: time between floods;
    sample_every_s: period of the RSS/fd/thread samples; warmup_s, warmup_episodes: samples
    before both are left out of the slope fits; keep_recordings: the server's retention
    (--keep-recordings); server_src: run `app` from this source tree instead (PYTHONPATH),
    for a before/after."""

    minutes: float = 10.0
    push_every_s: float = 5.0
    action_every_s: float = 3.0
    flood_every_s: float = 150.0
    flood_s: float = 1.0
    sample_every_s: float = 5.0
    # The slope fits start after both: the first episodes' allocations are start-up, not
    # growth (measured: +33 MB over the first 10 resets, then flat), as the issue counted.
    warmup_s: float = 60.0
    warmup_episodes: int = 15
    keep_recordings: int = 60
    seed: int = 0
    server_src: str | None = None

    def __post_init__(self) -> None:
        if not self.minutes > 0:
            raise ValueError(f"minutes={self.minutes} must be > 0")
        if not (self.push_every_s > 0 and self.action_every_s > 0 and self.sample_every_s > 0):
            raise ValueError("push_every_s, action_every_s and sample_every_s must be > 0")


@dataclass
class Sample:
    wall_s: float  # since the user started
    rss_mb: float
    threads: int
    fds: int
    episode: int | None
    rtf: float | None
    dropped_sim_s: float | None
    playing_at_x1: bool
    # Resident MB by kind of mapping (app/process_stats.MEMORY_KINDS): which allocator grew.
    by_kind: dict[str, float] = field(default_factory=dict)


@dataclass
class SoakResult:
    config: SoakConfig
    samples: list[Sample] = field(default_factory=list)
    answers: collections.Counter[tuple[str, str, str]] = field(default_factory=collections.Counter)
    user: UserLog = field(default_factory=UserLog)
    startup_s: float = float("nan")
    exit_code: int | None = None
    shutdown_s: float = float("nan")
    recordings: list[tuple[str, int, bool, str]] = field(default_factory=list)
    incomplete: list[str] = field(default_factory=list)
    server_log_tail: str = ""
    samples_path: Path | None = None
    load_avg: tuple[float, float] = (float("nan"), float("nan"))


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _start_server(
    cfg: SoakConfig, tmp: Path, api_port: int, viser_port: int
) -> subprocess.Popen[bytes]:
    home = tmp / "home"
    env = dict(os.environ)
    env["HOME"] = str(home)
    for var in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME", "XDG_STATE_HOME"):
        env[var] = str(home / var.lower())
        Path(env[var]).mkdir(parents=True, exist_ok=True)
    env["PYTHONUNBUFFERED"] = "1"
    cmd = [sys.executable, "-m", "app.cli", "serve"]
    cmd += ["--port", str(api_port), "--viser-port", str(viser_port)]
    cmd += ["--recordings", str(tmp / "recordings")]
    if cfg.server_src is not None:
        env["PYTHONPATH"] = str(Path(cfg.server_src).resolve())
    else:  # an older tree may not know the flag
        cmd += ["--keep-recordings", str(cfg.keep_recordings)]
    return start_server(cmd, tmp, env)


def _log_tail(tmp: Path, n: int = 15) -> str:
    return log_tail(tmp, n)


def _wait_ready(proc: subprocess.Popen[bytes], client: ApiClient, tmp: Path) -> None:
    deadline = time.perf_counter() + STARTUP_TIMEOUT_S
    while time.perf_counter() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"pushlab serve exited with {proc.returncode}:\n{_log_tail(tmp)}")
        status, state = client.json("GET", "/api/state")
        if status == 200 and state and state.get("step_index", -1) >= 0:
            return
        time.sleep(0.2)
    raise RuntimeError(f"the lab did not start walking in {STARTUP_TIMEOUT_S:g} s")


class _Sampler(threading.Thread):
    """Every `period_s`: the server process from /proc, and the lab from /api/state."""

    def __init__(self, pid: int, client: ApiClient, period_s: float, t0: float) -> None:
        super().__init__(name="soak-sampler", daemon=True)
        self.pid, self.client, self.period_s, self.t0 = pid, client, period_s, t0
        self.samples: list[Sample] = []
        self.stop_event = threading.Event()

    def run(self) -> None:
        while not self.stop_event.is_set():
            try:
                proc = process_sample(self.pid)
                by_kind = resident_by_kind(self.pid)
            except OSError:
                return  # the server is gone
            status, state = self.client.json("GET", "/api/state")
            state = state if status == 200 and isinstance(state, dict) else {}
            self.samples.append(
                Sample(
                    wall_s=time.perf_counter() - self.t0,
                    rss_mb=proc.rss_mb,
                    threads=proc.threads,
                    fds=proc.fds,
                    episode=state.get("episode"),
                    rtf=state.get("realtime_factor"),
                    dropped_sim_s=state.get("dropped_sim_s"),
                    playing_at_x1=bool(state.get("playing")) and state.get("speed") == 1.0,
                    by_kind=by_kind,
                )
            )
            self.stop_event.wait(self.period_s)


def _verify(path: Path) -> tuple[bool, str]:
    out = subprocess.run(
        [str(RERUN_CLI), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120
    )
    text = (out.stdout + out.stderr).strip().splitlines()
    return out.returncode == 0, (text[-1] if text else "")


def run_soak(cfg: SoakConfig) -> SoakResult:
    """Run the server and the scripted user for cfg.minutes; everything measured."""
    tmp = Path(tempfile.mkdtemp(prefix="pushlab-soak-"))
    api_port, viser_port = _free_port(), _free_port()
    result = SoakResult(cfg)
    t_start = time.perf_counter()
    proc = _start_server(cfg, tmp, api_port, viser_port)
    client = ApiClient("127.0.0.1", api_port)
    sampler: _Sampler | None = None
    try:
        _wait_ready(proc, client, tmp)
        result.startup_s = time.perf_counter() - t_start
        t0 = time.perf_counter()
        sampler = _Sampler(proc.pid, ApiClient("127.0.0.1", api_port), cfg.sample_every_s, t0)
        sampler.start()
        user = SoakUser(
            "127.0.0.1",
            api_port,
            random.Random(cfg.seed),
            push_every_s=cfg.push_every_s,
            action_every_s=cfg.action_every_s,
            flood_every_s=cfg.flood_every_s,
            flood_s=cfg.flood_s,
        )
        user.run(until_s=t0 + 60.0 * cfg.minutes)
        result.user = user.log
        result.answers.update(user.answers)
        result.load_avg = os.getloadavg()[:2]
    finally:
        if sampler is not None:
            sampler.stop_event.set()
            sampler.join(10.0)
            result.samples = sampler.samples
            result.answers.update(sampler.client.answers)
        t_stop = time.perf_counter()
        proc.send_signal(signal.SIGTERM)
        try:
            result.exit_code = proc.wait(SHUTDOWN_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)
        result.shutdown_s = time.perf_counter() - t_stop
        result.server_log_tail = _log_tail(tmp)
    rec_dir = tmp / "recordings"
    for path in sorted(rec_dir.glob("*.rrd")):
        ok, last = _verify(path)
        result.recordings.append((path.name, path.stat().st_size, ok, last))
    result.incomplete = sorted(p.name for p in rec_dir.glob("*.incomplete"))
    result.samples_path = tmp / "samples.json"
    result.samples_path.write_text(json.dumps([dataclasses.asdict(x) for x in result.samples]))
    return result


def _kind_slope(t: np.ndarray, s: list[Sample], keep: np.ndarray, kind: str, every_s: float) -> str:
    y = np.array([x.by_kind.get(kind, 0.0) for x in s])
    f = fit_slope_hac(t[keep] / 3600.0, y[keep], max(1, round(120.0 / every_s)))
    return f"{f.slope:+7.1f} ± {f.se:5.1f} MB/h"


def soak_report(r: SoakResult) -> str:
    """The figures of one soak run, and the issue's aims beside them."""
    cfg = r.config
    s = r.samples
    lines = [
        f"pushlab bench --soak: {cfg.minutes:g} min of scripted use, a push every "
        f"{cfg.push_every_s:g} s (seed {cfg.seed}); server from "
        f"{cfg.server_src or 'this checkout'}; started in {r.startup_s:.1f} s; load average "
        f"{r.load_avg[0]:.2f} / {r.load_avg[1]:.2f} (1 / 5 min) on {os.cpu_count()} cores",
    ]
    if not s:
        return "\n".join([*lines, "no samples: the server did not run", r.server_log_tail])
    t = np.array([x.wall_s for x in s])
    rss = np.array([x.rss_mb for x in s])
    ep_all = np.array([x.episode or 0 for x in s])
    late = (t >= cfg.warmup_s) & (ep_all >= cfg.warmup_episodes)
    warm_why = (
        f">= {cfg.warmup_s:g} s and episode >= {cfg.warmup_episodes}: start-up allocations are "
        "not growth"
    )
    if late.sum() < 3:  # a short run: fit the second half
        late = t >= float(t[-1]) / 2
        warm_why = "a run too short for the warm-up: its first half"
    warm_s = float(t[int(np.argmax(late))])
    fits = slope_report(t, rss, ep_all, late, cfg.sample_every_s, AIM_RSS_MB_PER_H)
    slope_h = fits.all_samples.slope
    episodes = max((x.episode or 0) for x in s)
    first_late = int(np.argmax(late))
    eps_h = (ep_all[late].max() - ep_all[late].min()) / max(1e-9, np.ptp(t[late]) / 3600.0)
    lines += [
        "",
        f"memory (resident set, MB of 2^20 bytes), {len(s)} samples every "
        f"{cfg.sample_every_s:g} s over {t[-1] / 60:.1f} min, {episodes} episodes:",
        f"  first {rss[0]:.1f}, at {t[first_late]:.0f} s (end of warm-up) "
        f"{rss[first_late]:.1f}, last {rss[-1]:.1f}, min {rss.min():.1f}, max {rss.max():.1f}",
        f"  warm-up left out of the fits: the first {warm_s:.0f} s ({warm_why}); "
        f"{late.sum()} samples fitted, {eps_h:.0f} episodes per hour after it",
        f"  slope, all samples (Newey-West SE over 120 s): "
        f"{fits.all_samples.text('MB/h')} (plain SE {fits.all_samples.se_ols:.2f})",
        f"  slope of each complete minute's lowest RSS: {fits.minima.text('MB/h')}",
        f"  slope of the second half only: {fits.second_half.text('MB/h')}",
        f"  per episode: {fits.per_episode.text('MB/episode', 3)}",
        f"  aim < {AIM_RSS_MB_PER_H:g} MB/h: {fits.verdict.upper()} ({fits.why}; ratio of the "
        f"fit to the aim {slope_h / AIM_RSS_MB_PER_H:.2f})",
        "  by kind of mapping (/proc/PID/smaps), end of warm-up -> last sample, and slope:",
        *(
            f"    {s[first_late].by_kind.get(kind, 0.0):7.1f} -> "
            f"{s[-1].by_kind.get(kind, 0.0):7.1f} MB, "
            f"{_kind_slope(t, s, late, kind, cfg.sample_every_s)}: {kind}"
            for kind in MEMORY_KINDS
            if s[-1].by_kind
        ),
        "  by minute (RSS at the first sample of each, episode): "
        + ", ".join(
            f"{x.wall_s / 60:.0f}: {x.rss_mb:.0f} (ep {x.episode})"
            for i, x in enumerate(s)
            if i == 0 or int(x.wall_s // 60) != int(s[i - 1].wall_s // 60)
        ),
        f"threads: first {s[0].threads}, last {s[-1].threads}, max {max(x.threads for x in s)}"
        f"; open fds: first {s[0].fds}, last {s[-1].fds}, max {max(x.fds for x in s)}",
    ]
    rtf = np.array([x.rtf for x in s if x.playing_at_x1 and x.rtf is not None])
    dropped = [x.dropped_sim_s for x in s if x.dropped_sim_s is not None]
    if len(rtf):
        lines.append(
            f"lab real-time factor at x1 while playing ({len(rtf)} samples of its 2 s window):"
            f" median {np.median(rtf):.3f}, 5th percentile {np.percentile(rtf, 5):.3f}, "
            f"min {rtf.min():.3f}; sim time dropped {dropped[-1] if dropped else float('nan'):.2f}"
            f" s in {t[-1]:.0f} s"
        )
    u = r.user
    lines += [
        "",
        f"user: {u.pushes_sent} pushes sent ({u.pushes_accepted} accepted), "
        + ", ".join(f"{k} {v}" for k, v in sorted(u.actions.items())),
        f"  bad requests {u.bad_requests}, answered otherwise than expected: "
        f"{len(u.bad_request_surprises)}"
        + "".join(f"\n    {x}" for x in u.bad_request_surprises[:5]),
        f"  downloads {u.downloads} ({u.download_bytes / 1e6:.1f} MB), size mismatches "
        f"{len(u.download_mismatches)}" + "".join(f"\n    {x}" for x in u.download_mismatches[:5]),
        f"  /api/state at most {u.state_bytes_max} bytes",
    ]
    for f in u.floods:
        answers = ", ".join(f"{k}: {v}" for k, v in sorted(f.answers.items()))
        rtf_txt = "n/a" if f.rtf is None else f"{f.rtf:.2f}"
        lines.append(
            f"  flood: {f.requests} pushes in {f.seconds:.2f} s ({f.requests / f.seconds:.0f}/s)"
            f" -> {answers}; accepted bound {f.accepted_bound:.0f}; lab RTF over it {rtf_txt}"
        )
    by_status: collections.Counter[str] = collections.Counter()
    for (_, _, code), n in r.answers.items():
        by_status[code] += n
    lines += ["", "API answers by route and status:"]
    routes = sorted({(m, p) for m, p, _ in r.answers})
    for m, p in routes:
        codes = {c: n for (mm, pp, c), n in r.answers.items() if (mm, pp) == (m, p)}
        counts = ", ".join(f"{c}: {n}" for c, n in sorted(codes.items()))
        lines.append(f"  {m:6s} {p:26s} {counts}")
    n5xx = sum(n for c, n in by_status.items() if c.startswith("5"))
    errors = by_status.get("error", 0)
    lines.append(
        "  total "
        + ", ".join(f"{c}: {n}" for c, n in sorted(by_status.items()))
        + f"; 5xx: {n5xx}; no answer: {errors}"
    )
    verified = sum(1 for _, _, ok, _ in r.recordings if ok)
    size_mb = sum(b for _, b, _, _ in r.recordings) / 1e6
    lines += [
        "",
        f"recordings: {len(r.recordings)} files, {size_mb:.1f} MB (retention: the newest "
        f"{cfg.keep_recordings}); rerun rrd verify: {verified}/{len(r.recordings)} ok; "
        f"incomplete (*.incomplete): {len(r.incomplete)}",
    ]
    lines += [f"  FAILED {n}: {last}" for n, _, ok, last in r.recordings if not ok][:10]
    lines.append(f"shutdown: SIGTERM -> exit code {r.exit_code} in {r.shutdown_s:.1f} s")
    meets = (
        n5xx == 0,
        verified == len(r.recordings) and len(r.recordings) > 0,
    )
    lines += [
        "",
        f"aims: RSS slope {slope_h:+.2f} MB/h < {AIM_RSS_MB_PER_H:g} (95 % interval): "
        f"{fits.verdict}; 5xx {n5xx} == 0: {'yes' if meets[0] else 'NO'}; "
        f"recordings verified {verified}/{len(r.recordings)}: {'yes' if meets[1] else 'NO'}",
    ]
    if r.samples_path is not None:
        lines.append(f"samples (JSON): {r.samples_path}")
    if r.exit_code != 0:
        lines += ["server log (tail):", r.server_log_tail]
    return "\n".join(lines)


def run_soak_bench(cfg: SoakConfig | None = None) -> str:
    return soak_report(run_soak(cfg or SoakConfig()))


def add_soak_args(bench: Any) -> None:
    """`pushlab bench --soak` and its options, on the bench subparser (argparse)."""
    d = SoakConfig()
    bench.add_argument(
        "--soak",
        action="store_true",
        help="instead: pushlab serve left running with a scripted user (pushes, switches, "
        "resets, walking, pauses, speeds, downloads, bad requests, floods): RSS over time "
        "(slope per hour and per episode), fds, threads, RTF, API answers by status, every "
        "recording verified",
    )
    bench.add_argument(
        "--minutes", type=float, default=d.minutes, help="--soak: wall minutes (default 10)"
    )
    bench.add_argument(
        "--push-every",
        type=float,
        default=d.push_every_s,
        metavar="S",
        help="--soak: mean seconds between pushes (default 5)",
    )
    bench.add_argument("--seed", type=int, default=d.seed, help="--soak: the user's seed")
    bench.add_argument(
        "--warmup-minutes",
        type=float,
        default=d.warmup_s / 60.0,
        metavar="M",
        help=f"--soak: minutes left out of the slope fits (default {d.warmup_s / 60:g}; "
        f"and the first {d.warmup_episodes} episodes)",
    )
    bench.add_argument(
        "--server-src",
        default=None,
        metavar="DIR",
        help="--soak: run the server from this source tree (e.g. `git archive` of an older "
        "commit) with this venv, to compare before and after a change",
    )


def soak_config_from(args: Any) -> SoakConfig:
    return SoakConfig(
        minutes=args.minutes,
        push_every_s=args.push_every,
        seed=args.seed,
        warmup_s=60.0 * args.warmup_minutes,
        server_src=args.server_src,
    )
