"""`pushlab bench --lab`: the live lab measured end to end, the way a user runs it.

One `pushlab serve` subprocess (free ports, a tmp recordings folder, HOME/XDG in a tmp dir),
one headless Chromium (Playwright) kept connected to the viser page for the whole window, and
this process sampling the lab over HTTP at ~10 Hz for `seconds` of wall time, pushing the robot
a few times from the GUI's Push button and from POST /api/push. The server is then stopped
with SIGTERM and its exit code checked. A benchmark, not a test: numbers and their ratios to
the issue's targets, no pass/fail (the machine is shared).

Definitions (all wall times on CLOCK_MONOTONIC, which Python's perf_counter reads in this
process and in the server alike):

* Sim-time probe: a no-op command, PUT /api/config {"speed": <current speed>}. The loop applies
  commands between ticks and replies with `applied_time_s`, the sim time at that instant; the
  instant is bracketed by the request's send and reply, so w = their midpoint (error <= half
  the round trip, reported). /api/state's `time_s` is not used for this: it is the ~30 Hz
  snapshot's, 0-33 ms old when read, which would measure the snapshot rate, not the lag.
* Real-time factor over the window = sim time advanced / wall time elapsed, first probe to
  last (summed over episodes if the lab reset in between; the reset's gap is left out).
* Lag of sim time behind wall time, per probe i: speed * (w_i - w_0) - (s_i - s_0), with 0 the
  first probe of the window (of the episode, after a reset). It includes every bit of sim
  time the lab dropped (it never catches up), so it only grows when the sim falls behind.
  The lab's own `lag_ms_p50/p99` (the sim time owed at the end of each burst) is reported
  beside it, but it cannot exceed LabConfig.max_backlog_s (0.1 s) by construction: what is
  owed beyond that is dropped (`dropped_sim_s`, also reported).
* Push latency (observed): from the click or from sending POST /api/push, to the first
  GET /api/state reply (polled every ~5 ms by a watcher started before the click/request)
  whose `last_push` is the new push with `push_active` true. The click is a mouse click at
  the Push button's box (page.mouse.click, as a user's; Playwright's actionability waits take
  seconds on a software-rendered page), timed by the page's click event (`performance.timeOrigin
  + event.timeStamp`, the system clock, mapped to perf_counter here; the page clock is checked
  against the system clock once and reported). Beside it: the lab's own `latency_ms` (from the
  command's submission inside the server to the end of the first tick that applied the force),
  the time the page took from the click event to its click handler, and the polling gap.
* With what-ifs (`--whatif krause`): the GUI's "Compare with" is set (a click in the page, as a
  user) and the lab reset, so the worker's history of the other controller starts with the
  episode; every push (GUI and API) then also runs on that controller. Time to the ghost's
  first frame (observed): from the click / POST to the first /api/state reply whose what-if
  of that push has a first frame (polled every 50 ms once the push is seen); beside it the
  server's own `first_frame_ms` (from the push applied in the loop to the ghost's first frame
  received from the worker).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from app.bench.browser import CHROMIUM, launch_chromium
from app.bench.server_proc import log_tail, start_server

TARGET_RTF = 0.99
TARGET_LAG_P99_MS = 20.0
TARGET_PUSH_MS = 50.0
SAMPLE_HZ = 10.0
# The GUI's Push tab defaults (app/lab/ui.py), so GUI and API pushes are the same push.
PUSH = {"force_n": 150.0, "direction_deg": 90.0, "duration_s": 0.2, "timing": "now"}
STARTUP_TIMEOUT_S = 180.0
SHUTDOWN_TIMEOUT_S = 30.0
PUSH_SEEN_TIMEOUT_S = 30.0
WATCH_PERIOD_S = 0.005  # the push watcher's pause between /api/state reads
# ... once the push is seen, waiting for the ghost's first frame (seconds away): back to back,
# the watcher's own ~200 reads/s took ~0.15 s/s of the server's API thread and its GIL from
# the loop for as long as a ghost took (measured with per-thread schedstat), so the bench
# loaded the lab it measured; the server's own first_frame_ms is reported beside it
GHOST_WATCH_PERIOD_S = 0.05

# Records the Push button's click events in the page (capture phase, before React's handler).
CLICK_LISTENER_JS = """() => {
  window.__pushlabClicks = [];
  window.addEventListener('click', (e) => {
    const b = e.target && e.target.closest ? e.target.closest('button') : null;
    if (b && b.textContent.trim() === 'Push') {
      const t0 = performance.timeOrigin;
      window.__pushlabClicks.push([t0 + e.timeStamp, t0 + performance.now()]);
    }
  }, true);
}"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class _Http:
    def __init__(self, base: str) -> None:
        self.base = base

    def call(self, method: str, path: str, body: Any = None, timeout_s: float = 10.0) -> Any:
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(
            self.base + path,
            data=data,
            method=method,
            headers={"Content-Type": "application/json"} if data is not None else {},
        )
        with urllib.request.urlopen(req, timeout=timeout_s) as resp:
            return json.loads(resp.read())

    def state(self) -> dict[str, Any]:
        out: dict[str, Any] = self.call("GET", "/api/state")
        return out


@dataclass
class _Probe:
    w_s: float  # midpoint of the request, perf_counter
    rtt_s: float
    sim_s: float
    episode: int


@dataclass
class _StateSample:
    w_s: float  # reply received, perf_counter
    episode: int
    time_s: float
    realtime_factor: float
    lag_ms_p50: float
    lag_ms_p99: float
    dropped_sim_s: float


@dataclass
class _Sampler:
    """~10 Hz: one sim-time probe, then one GET /api/state; runs in its own thread."""

    http: _Http
    speed: float
    seconds: float
    probes: list[_Probe] = field(default_factory=list)
    states: list[_StateSample] = field(default_factory=list)
    errors: int = 0
    late: int = 0
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None
    started_s: float = 0.0
    ended_s: float = 0.0

    def start(self) -> None:
        self.started_s = time.perf_counter()
        self._thread = threading.Thread(target=self._run, name="lab-bench-sampler", daemon=True)
        self._thread.start()

    def join(self) -> None:
        if self._thread is not None:
            self._thread.join(self.seconds + 30.0)
        self._stop.set()

    def _run(self) -> None:
        period = 1.0 / SAMPLE_HZ
        next_t = time.perf_counter()
        end = self.started_s + self.seconds
        episode = -1
        while not self._stop.is_set() and time.perf_counter() < end:
            try:
                t0 = time.perf_counter()
                reply = self.http.call("PUT", "/api/config", {"speed": self.speed})
                t1 = time.perf_counter()
                st = self.http.state()
                t2 = time.perf_counter()
                episode = int(st["episode"])
                r = reply.get("speed", {})
                if r.get("applied"):
                    self.probes.append(
                        _Probe(0.5 * (t0 + t1), t1 - t0, float(r["applied_time_s"]), episode)
                    )
                else:
                    self.errors += 1
                self.states.append(
                    _StateSample(
                        t2,
                        episode,
                        float(st["time_s"]),
                        float(st["realtime_factor"]),
                        float(st["lag_ms_p50"]),
                        float(st["lag_ms_p99"]),
                        float(st["dropped_sim_s"]),
                    )
                )
            except (OSError, ValueError, KeyError):
                self.errors += 1
            next_t += period
            pause = next_t - time.perf_counter()
            if pause < 0:
                self.late += 1
                next_t = time.perf_counter()
            else:
                self._stop.wait(pause)
        self.ended_s = time.perf_counter()


@dataclass
class _PushResult:
    source: str  # "gui" | "api"
    push_id: int | None = None
    seen_ms: float | None = None  # click / request -> /api/state shows it acting
    lab_ms: float | None = None  # the lab's latency_ms
    call_ms: float | None = None  # Playwright click() call / POST round trip
    res_ms: float | None = (
        None  # gap between the last /api/state read without it and the first with
    )
    page_ms: float | None = None  # GUI: click event created -> the page's click handler ran
    ghost_seen_ms: float | None = None  # click / request -> /api/state shows its first frame
    ghost_first_ms: float | None = None  # the server's first_frame_ms
    ghost: str = ""  # the ghost's label and outcome
    outcome: str = "?"
    note: str = ""


class _PushWatcher:
    """Polls GET /api/state back to back until the newest push (id > `after_id`, from `source`)
    is acting; started before the click/request so the first reply showing it is caught."""

    def __init__(self, http: _Http, after_id: int, source: str, ghost: bool = False) -> None:
        self.http = http
        self.after_id = after_id
        self.source = source
        self.ghost = ghost  # then also wait for the what-if's first ghost frame
        self.ghost_w_s: float | None = None
        self.ghost_info: dict[str, Any] | None = None
        self.seen_w_s: float | None = None
        self.before_w_s: float | None = None  # the last reply without the push
        self.push_id: int | None = None
        self._thread = threading.Thread(target=self._run, name="lab-bench-push", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        deadline = time.perf_counter() + PUSH_SEEN_TIMEOUT_S
        while time.perf_counter() < deadline:
            try:
                st = self.http.state()
            except (OSError, ValueError):
                time.sleep(WATCH_PERIOD_S)
                continue
            t = time.perf_counter()
            p = st.get("last_push")
            if self.seen_w_s is not None:
                cur = (st.get("whatif") or {}).get("current") or {}
                if cur.get("push_id") == self.push_id and cur.get("first_frame_ms") is not None:
                    self.ghost_w_s, self.ghost_info = t, cur
                    return
            elif (
                p is not None
                and int(p["id"]) > self.after_id
                and p["source"] == self.source
                and st["push_active"]
            ):
                self.seen_w_s = t
                self.push_id = int(p["id"])
                if not self.ghost:
                    return
            else:
                self.before_w_s = t
            time.sleep(WATCH_PERIOD_S if self.seen_w_s is None else GHOST_WATCH_PERIOD_S)

    def join(self) -> None:
        self._thread.join(PUSH_SEEN_TIMEOUT_S + 5.0)


def _last_push_id(http: _Http) -> int:
    p = http.state().get("last_push")
    return -1 if p is None else int(p["id"])


def _lab_latency_ms(http: _Http, push_id: int, timeout_s: float = 2.0) -> float | None:
    deadline = time.perf_counter() + timeout_s
    while time.perf_counter() < deadline:
        for p in http.state().get("pushes", []):
            if int(p["id"]) == push_id and p["latency_ms"] is not None:
                return float(p["latency_ms"])
        time.sleep(0.02)
    return None


def _ghost_result(res: _PushResult, watcher: _PushWatcher, t0: float) -> None:
    if watcher.ghost_w_s is not None and watcher.ghost_info is not None:
        res.ghost_seen_ms = 1e3 * (watcher.ghost_w_s - t0)
        res.ghost_first_ms = float(watcher.ghost_info["first_frame_ms"])
        res.ghost = str(watcher.ghost_info["label"])


def _push_api(http: _Http, whatif: str | None = None) -> _PushResult:
    res = _PushResult("api")
    watcher = _PushWatcher(http, _last_push_id(http), "api", ghost=whatif is not None)
    t0 = time.perf_counter()
    body = PUSH if whatif is None else {**PUSH, "compare_with": whatif}
    reply = http.call("POST", "/api/push", body)
    res.call_ms = 1e3 * (time.perf_counter() - t0)
    watcher.join()
    if watcher.seen_w_s is None:
        res.note = f"not seen acting in /api/state within {PUSH_SEEN_TIMEOUT_S:g} s"
    else:
        res.seen_ms = 1e3 * (watcher.seen_w_s - t0)
        res.res_ms = 1e3 * (watcher.seen_w_s - max(watcher.before_w_s or t0, t0))
    _ghost_result(res, watcher, t0)
    push = reply.get("push") or {}
    res.push_id = watcher.push_id if watcher.push_id is not None else push.get("id")
    if res.push_id is not None:
        res.lab_ms = _lab_latency_ms(http, res.push_id)
    return res


def _epoch_minus_perf_s() -> float:
    """time.time() - time.perf_counter() [s], from the tightest of a few back-to-back reads."""
    best: tuple[float, float] | None = None
    for _ in range(5):
        a = time.perf_counter()
        e = time.time()
        b = time.perf_counter()
        if best is None or b - a < best[1]:
            best = (e - 0.5 * (a + b), b - a)
    assert best is not None
    return best[0]


def _browser_clock_check_ms(page: Any, tries: int = 5) -> tuple[float, float]:
    """The page's clock (performance.timeOrigin + now) minus the system clock [ms], and the
    half round trip that bounds the check [ms] (the tightest of `tries`)."""
    best: tuple[float, float] | None = None
    for _ in range(tries):
        t0 = time.time()
        b = float(page.evaluate("() => performance.timeOrigin + performance.now()")) / 1e3
        t1 = time.time()
        cand = (1e3 * (b - 0.5 * (t0 + t1)), 1e3 * 0.5 * (t1 - t0))
        if best is None or cand[1] < best[1]:
            best = cand
    assert best is not None
    return best


def _push_gui(http: _Http, page: Any, whatif: str | None = None) -> _PushResult:
    """A mouse click on the Push button at its box, as a user's (page.mouse.click: no
    Playwright actionability waits, which take seconds on a software-rendered page)."""
    res = _PushResult("gui")
    box = page.get_by_role("button", name="Push", exact=True).bounding_box()
    if box is None:
        res.note = "the Push button is not on screen"
        return res
    x, y = box["x"] + 0.5 * box["width"], box["y"] + 0.5 * box["height"]
    n_clicks = int(page.evaluate("() => window.__pushlabClicks.length"))
    watcher = _PushWatcher(http, _last_push_id(http), "gui", ghost=whatif is not None)
    t0 = time.perf_counter()
    page.mouse.click(x, y)
    res.call_ms = 1e3 * (time.perf_counter() - t0)
    watcher.join()
    clicks = page.evaluate("() => window.__pushlabClicks")
    if len(clicks) <= n_clicks:
        res.note = "the click event was not seen in the page; timed from the mouse.click() call"
        click_w_s = t0
    else:
        created_epoch_ms, handled_epoch_ms = (float(v) for v in clicks[-1])
        # The page's clock is the system clock (checked once, reported): epoch -> perf_counter.
        click_w_s = created_epoch_ms / 1e3 - _epoch_minus_perf_s()
        res.page_ms = handled_epoch_ms - created_epoch_ms
    if watcher.seen_w_s is None:
        res.note = f"not seen acting in /api/state within {PUSH_SEEN_TIMEOUT_S:g} s"
    else:
        res.seen_ms = 1e3 * (watcher.seen_w_s - click_w_s)
        res.res_ms = 1e3 * (watcher.seen_w_s - max(watcher.before_w_s or t0, t0))
    _ghost_result(res, watcher, click_w_s)
    res.push_id = watcher.push_id
    if res.push_id is not None:
        res.lab_ms = _lab_latency_ms(http, res.push_id)
    return res


def _segments(probes: list[_Probe]) -> list[list[_Probe]]:
    """Split at episode changes (a reset restarts sim time at 0)."""
    out: list[list[_Probe]] = []
    for p in probes:
        if out and p.episode == out[-1][-1].episode and p.sim_s >= out[-1][-1].sim_s:
            out[-1].append(p)
        else:
            out.append([p])
    return out


def _pct(a: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(a), q)) if a else float("nan")


def _start_server(
    tmp: Path,
    api_port: int,
    viser_port: int,
    whatif_nice: int | None = None,
    wholebody_hz: float | None = None,
) -> subprocess.Popen[bytes]:
    home = tmp / "home"
    env = dict(os.environ)
    env["HOME"] = str(home)
    for var in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME", "XDG_STATE_HOME"):
        env[var] = str(home / var.lower())
        Path(env[var]).mkdir(parents=True, exist_ok=True)
    env["PYTHONUNBUFFERED"] = "1"
    script = Path(sys.executable).parent / "pushlab"
    cmd = [str(script)] if script.exists() else [sys.executable, "-m", "app.cli"]
    cmd += [
        "serve",
        "--port",
        str(api_port),
        "--viser-port",
        str(viser_port),
        "--recordings",
        str(tmp / "recordings"),
    ]
    if whatif_nice is not None:
        cmd += ["--whatif-nice", str(whatif_nice)]
    if wholebody_hz is not None:
        cmd += ["--wholebody-hz", f"{wholebody_hz:g}"]
    return start_server(cmd, tmp, env)


def _log_tail(tmp: Path, n: int = 20) -> str:
    return log_tail(tmp, n)


def _wait_ready(proc: subprocess.Popen[bytes], http: _Http, tmp: Path) -> dict[str, Any]:
    deadline = time.perf_counter() + STARTUP_TIMEOUT_S
    while time.perf_counter() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(
                f"pushlab serve exited with {proc.returncode} before answering:\n{_log_tail(tmp)}"
            )
        try:
            return http.state()
        except (OSError, ValueError):
            time.sleep(0.2)
    raise RuntimeError(f"/api/state did not answer in {STARTUP_TIMEOUT_S:g} s:\n{_log_tail(tmp)}")


def _wait_walking(http: _Http, timeout_s: float = 60.0) -> None:
    deadline = time.perf_counter() + timeout_s
    while time.perf_counter() < deadline:
        if http.state()["step_index"] >= 0:
            return
        time.sleep(0.2)


def _browser_problem() -> str | None:
    if not Path(CHROMIUM).exists():
        return f"{CHROMIUM} is missing (apt-get install -y chromium)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "Playwright is not installed (pip install -e '.[bench]')"
    return None


def _stop_server(proc: subprocess.Popen[bytes]) -> tuple[int | None, float]:
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGTERM)
    try:
        rc: int | None = proc.wait(SHUTDOWN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        rc = None
        proc.kill()
        proc.wait(10)
    return rc, time.perf_counter() - t0


def _set_compare_with(http: _Http, page: Any, whatif: str) -> None:
    """The GUI's "Compare with" (a user's clicks) or, without a browser, PUT /api/config;
    then a reset, so the worker's history of that controller starts with the episode."""
    from app.lab.ui_whatif import FLIPPED

    if page is not None:
        page.get_by_role("combobox", name="Compare with").click()
        option = FLIPPED if whatif == "dsp-flipped" else whatif
        page.get_by_role("option", name=option, exact=True).click()
    else:
        http.call("PUT", "/api/config", {"compare_with": whatif})
    deadline = time.perf_counter() + 30.0
    while (http.state()["whatif"] or {}).get("compare_with") is None:
        if time.perf_counter() > deadline:
            raise RuntimeError(f"'Compare with' did not become {whatif!r} within 30 s")
        time.sleep(0.1)
    http.call("POST", "/api/reset")
    _wait_walking(http)
    time.sleep(2.0)


def _browser_priority(root_boost: bool) -> str:
    if os.geteuid() != 0:
        return "run as this ordinary user (its threads at nice 0, as on a desktop)"
    if root_boost:
        return "run as root, its display threads raised to nice -8 (above the lab's loop)"
    return "run as root without CAP_SYS_NICE (its threads at nice 0, as an ordinary user's)"


def run_lab_bench(
    seconds: float = 60.0,
    whatif: str | None = None,
    whatif_nice: int | None = None,
    wholebody_hz: float | None = None,
    browser_root_boost: bool = False,
) -> str:
    """Run the live lab for `seconds` of wall time with one browser connected; the report.
    `whatif`: every push also a what-if on this controller ("krause", "dsp-flipped", ...).
    `browser_root_boost`: let a Chromium run as root raise its threads to nice −8 above the
    lab (app/bench/browser.py; by default it runs as an ordinary user's would)."""
    if not seconds > 0:
        raise ValueError(f"seconds={seconds} must be > 0")
    tmp = Path(tempfile.mkdtemp(prefix="pushlab-lab-bench-"))
    api_port, viser_port = _free_port(), _free_port()
    http = _Http(f"http://127.0.0.1:{api_port}")
    browser_problem = _browser_problem()
    load0 = os.getloadavg()[0]
    proc = _start_server(tmp, api_port, viser_port, whatif_nice, wholebody_hz)
    rc: int | None = None
    shutdown_s = float("nan")
    pushes: list[_PushResult] = []
    try:
        with contextlib.ExitStack() as stack:
            t_launch = time.perf_counter()
            state0 = _wait_ready(proc, http, tmp)
            startup_s = time.perf_counter() - t_launch
            viser_url = str(http.call("GET", "/api/links")["viser"])
            # Before the browser: the lab's own 2 s real-time factor, walking (a reference).
            _wait_walking(http)
            time.sleep(3.0)
            pre = http.state()
            page: Any = None
            browser_note = ""
            clock_check: tuple[float, float] | None = None
            if browser_problem is None:
                from playwright.sync_api import sync_playwright

                pw = stack.enter_context(sync_playwright())
                ctx = launch_chromium(
                    pw, tmp / "chromium-profile", root_nice_boost=browser_root_boost
                )
                stack.callback(ctx.close)
                page = ctx.new_page()
                page.set_default_timeout(60_000)
                t_page = time.perf_counter()
                page.goto(viser_url, wait_until="domcontentloaded")
                page.wait_for_selector("canvas")
                page.get_by_role("button", name="Push", exact=True).wait_for(state="visible")
                page.evaluate(CLICK_LISTENER_JS)
                browser_note = (
                    f"one headless Chromium on {viser_url} (GUI loaded in "
                    f"{time.perf_counter() - t_page:.1f} s), connected for the whole window"
                )
                time.sleep(2.0)  # let the page's first frames settle
                clock_check = _browser_clock_check_ms(page)
            if whatif is not None:
                _set_compare_with(http, page, whatif)

            speed = float(http.state()["speed"])
            sampler = _Sampler(http, speed, seconds)
            cpu0 = os.times()
            n_push = 8 if seconds >= 40 else max(2, int(seconds // 5))
            sources = ["gui" if page is not None and k % 2 == 0 else "api" for k in range(n_push)]
            t_start = time.perf_counter()
            sampler.start()
            for k, source in enumerate(sources):
                at = t_start + seconds * (k + 1) / (n_push + 1)
                if max(at, time.perf_counter()) > t_start + seconds - 2.0:
                    break  # too late in the window (the sampler stops at its end regardless)
                time.sleep(max(0.0, at - time.perf_counter()))
                pushes.append(
                    _push_gui(http, page, whatif) if source == "gui" else _push_api(http, whatif)
                )
            sampler.join()
            cpu1 = os.times()
            wall_window_s = sampler.ended_s - sampler.started_s
            own_cpu = (cpu1.user + cpu1.system - cpu0.user - cpu0.system) / wall_window_s
            final = http.state()
            outcomes = {int(p["id"]): str(p["outcome"]) for p in final.get("pushes", [])}
            ghosts = {int(g["push_id"]): g for g in (final.get("whatif") or {}).get("ghosts", [])}
            for r in pushes:
                if r.push_id is not None:
                    r.outcome = outcomes.get(r.push_id, "?")
                    g = ghosts.get(r.push_id)
                    if g is not None:
                        got = (g.get("outcome") or {}).get("outcome") or g["status"]
                        error = f" ({g['error']})" if g["error"] else ""
                        r.ghost = f"{g['label']}: {got}{error}"
            page_alive = page is not None and not page.is_closed()
            if page_alive:
                page_alive = int(page.locator("canvas").count()) > 0
            # SIGTERM with the browser still connected, as a user's Ctrl-C would find it.
            rc, shutdown_s = _stop_server(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    load1 = os.getloadavg()[0]
    recordings = sorted((tmp / "recordings").glob("*.rrd"))
    log_text = _log_tail(tmp, 10_000)
    n_errors = sum(("ERROR" in ln or "Traceback" in ln) for ln in log_text.splitlines())
    report = _report(
        seconds=seconds,
        wall_window_s=wall_window_s,
        sampler=sampler,
        pushes=pushes,
        state0=state0,
        final=final,
        startup_s=startup_s,
        browser_note=browser_note or f"no browser: {browser_problem}; measured without it",
        page_alive=page_alive,
        pre=pre,
        clock_check=clock_check,
        own_cpu=own_cpu,
        rc=rc,
        shutdown_s=shutdown_s,
        recordings=recordings,
        n_log_errors=n_errors,
        load=(load0, load1),
        whatif=whatif,
        whatif_nice=whatif_nice,
        wholebody_hz=wholebody_hz,
        browser_priority=_browser_priority(browser_root_boost),
    )
    shutil.rmtree(tmp, ignore_errors=True)
    return report


def _report(
    *,
    seconds: float,
    wall_window_s: float,
    sampler: _Sampler,
    pushes: list[_PushResult],
    state0: dict[str, Any],
    final: dict[str, Any],
    startup_s: float,
    browser_note: str,
    page_alive: bool,
    pre: dict[str, Any],
    clock_check: tuple[float, float] | None,
    own_cpu: float,
    rc: int | None,
    shutdown_s: float,
    recordings: list[Path],
    n_log_errors: int,
    load: tuple[float, float],
    whatif: str | None = None,
    whatif_nice: int | None = None,
    wholebody_hz: float | None = None,
    browser_priority: str = "",
) -> str:
    speed = sampler.speed
    segs = _segments(sampler.probes)
    sim_adv = sum(s[-1].sim_s - s[0].sim_s for s in segs)
    wall_adv = sum(s[-1].w_s - s[0].w_s for s in segs)
    rtf = sim_adv / wall_adv if wall_adv > 0 else float("nan")
    lag_ms = [1e3 * (speed * (p.w_s - s[0].w_s) - (p.sim_s - s[0].sim_s)) for s in segs for p in s]
    rtt_ms = [1e3 * p.rtt_s for p in sampler.probes]
    # For comparison: the same lag from /api/state's snapshot time (0-33 ms old when read).
    snap_lag_ms: list[float] = []
    by_ep: dict[int, _StateSample] = {}
    for st in sampler.states:
        ref = by_ep.setdefault(st.episode, st)
        snap_lag_ms.append(1e3 * (speed * (st.w_s - ref.w_s) - (st.time_s - ref.time_s)))
    states = sampler.states
    dropped_ms = 1e3 * (states[-1].dropped_sim_s - states[0].dropped_sim_s) if states else 0.0
    lab_rtf = [s.realtime_factor for s in states]
    lab_lag99 = [s.lag_ms_p99 for s in states]
    lab_lag50 = [s.lag_ms_p50 for s in states]

    def lat(source: str, attr: str) -> list[float]:
        out: list[float] = []
        for r in pushes:
            v = getattr(r, attr)
            if r.source == source and v is not None:
                out.append(float(v))
        return out

    rows: list[tuple[str, float, str, float | None]] = [
        ("real-time factor over the window (sim / wall)", rtf, f">= {TARGET_RTF:g}", TARGET_RTF),
        ("lag of sim behind wall, p50 [ms]", _pct(lag_ms, 50), "-", None),
        ("lag of sim behind wall, p99 [ms]", _pct(lag_ms, 99), f"<= {TARGET_LAG_P99_MS:g}", 20.0),
    ]
    for source, label in (("gui", "GUI click"), ("api", "POST /api/push")):
        seen = lat(source, "seen_ms")
        n = sum(r.source == source for r in pushes)
        if not n:
            rows.append((f"push latency {label} (none sent)", float("nan"), "-", None))
            continue
        tgt = f"<= {TARGET_PUSH_MS:g}"
        rows.append((f"push latency {label} -> state, p50 [ms]", _pct(seen, 50), tgt, 50.0))
        rows.append((f"push latency {label} -> state, max [ms]", _pct(seen, 100), tgt, 50.0))
        if whatif is not None:
            ghost = lat(source, "ghost_seen_ms")
            rows.append((f"{label} -> ghost's first frame, p50 [ms]", _pct(ghost, 50), "-", None))
            rows.append((f"{label} -> ghost's first frame, max [ms]", _pct(ghost, 100), "-", None))

    def fmt(v: float, width: int) -> str:
        return f"{'n/a':>{width}}" if not np.isfinite(v) else f"{v:>{width}.3g}"

    w0 = 48
    lines = [
        f"pushlab bench --lab: the live lab over {wall_window_s:.1f} s of wall time "
        f"(asked {seconds:g} s), speed x{speed:g}, {os.cpu_count()} CPUs, "
        f"load average {load[0]:.2f} -> {load[1]:.2f}",
        f"browser: {browser_note}" + (f"; {browser_priority}" if browser_priority else ""),
        "whole-body layer: "
        + ("serve's default rate" if wholebody_hz is None else f"{wholebody_hz:g} Hz"),
        "what-ifs: "
        + (
            f"every push also on {whatif!r} (the GUI's 'Compare with', set before the window), "
            f"worker nice {'default' if whatif_nice is None else whatif_nice}"
            if whatif is not None
            else "none"
        ),
        "",
        f"{'metric':<{w0}}{'measured':>10}{'target':>10}{'measured/target':>17}",
    ]
    for name, value, target, tval in rows:
        ratio = value / tval if tval is not None and np.isfinite(value) else float("nan")
        ratio_s = f"{'-':>17}" if tval is None else fmt(ratio, 17)
        lines.append(f"{name:<{w0}}{fmt(value, 10)}{target:>10}{ratio_s}")
    n_seg = len(segs)
    lines += [
        "",
        "reference (the lab's own metrics and the measurement's resolution):",
        f"  samples: {len(sampler.probes)} sim-time probes, {len(states)} /api/state reads "
        f"({sampler.errors} failed, {sampler.late} late); episodes in the window: {n_seg}"
        + (" (lag re-based after each reset)" if n_seg > 1 else ""),
        f"  probe round trip p50 / p99: {_pct(rtt_ms, 50):.2f} / {_pct(rtt_ms, 99):.2f} ms "
        f"(the lag's time resolution is half of it); lag max {_pct(lag_ms, 100):.2f} ms",
        f"  sim time dropped by the lab in the window: {dropped_ms:.1f} ms",
        f"  lab realtime_factor (2 s window) min / p50: {_pct(lab_rtf, 0):.3f} / "
        f"{_pct(lab_rtf, 50):.3f}",
        f"  lab lag_ms_p50 median {_pct(lab_lag50, 50):.2f} ms, lag_ms_p99 max "
        f"{_pct(lab_lag99, 100):.2f} ms (sim time owed per burst; capped at the "
        f"LabConfig.max_backlog_s backlog by design)",
        f"  lag from /api/state time_s instead of the probe: p50 {_pct(snap_lag_ms, 50):.1f} / "
        f"p99 {_pct(snap_lag_ms, 99):.1f} ms (includes the snapshot's 0-33 ms age)",
        f"  lab push latency_ms (submit in server -> first tick with force) p50 / max: "
        f"GUI {_pct(lat('gui', 'lab_ms'), 50):.1f} / {_pct(lat('gui', 'lab_ms'), 100):.1f}, "
        f"API {_pct(lat('api', 'lab_ms'), 50):.1f} / {_pct(lat('api', 'lab_ms'), 100):.1f} ms",
        f"  before the browser connected: lab realtime_factor {pre['realtime_factor']:.3f}, "
        f"tick p50 {pre['tick_us_p50']:.0f} us; at the end: tick p50 "
        f"{float(final.get('tick_us_p50', float('nan'))):.0f} us (2 kHz needs < 500 us)",
        f"  this benchmark process used {100 * own_cpu:.0f} % of one core in the window "
        f"(sampling, push watchers, Playwright client); server up {startup_s:.1f} s after launch",
        "  page clock - system clock: "
        + (
            "n/a (no browser)"
            if clock_check is None
            else f"{clock_check[0]:+.1f} ms (+- {clock_check[1]:.1f} ms, evaluate round trip / 2)"
        ),
        "",
        f"pushes ({PUSH['force_n']:g} N at {PUSH['direction_deg']:g} deg for "
        f"{PUSH['duration_s']:g} s, timing now; the GUI's defaults):",
        f"  {'#':>3} {'source':<7}{'seen':>8}{'res':>7}{'in page':>9}{'lab':>8}{'call':>8}"
        f"{'ghost':>8}{'(lab)':>8}  outcome",
    ]

    def ms(v: float | None, width: int) -> str:
        return f"{'-':>{width}}" if v is None else f"{v:>{width}.1f}"

    for r in pushes:
        lines.append(
            f"  {r.push_id if r.push_id is not None else '?':>3} {r.source:<7}"
            f"{ms(r.seen_ms, 8)}{ms(r.res_ms, 7)}{ms(r.page_ms, 9)}{ms(r.lab_ms, 8)}"
            f"{ms(r.call_ms, 8)}{ms(r.ghost_seen_ms, 8)}{ms(r.ghost_first_ms, 8)}  {r.outcome}"
            f"{'; ghost ' + r.ghost if r.ghost else ''}{'  (' + r.note + ')' if r.note else ''}"
        )
    lines += [
        "  [ms] seen: click event / POST sent -> first /api/state with it acting; res: gap to "
        "the read before (the resolution); in page: click event -> the page's click handler; "
        "lab: the lab's latency_ms; call: mouse.click() call / POST round trip; ghost: click / "
        "POST -> /api/state shows the what-if's first frame; (lab): the server's first_frame_ms",
        "",
        f"browser still connected at the end: {'yes' if page_alive else 'no'}; "
        f"episodes: {state0.get('episode')} at start -> {final.get('episode')} at the end",
        "shutdown: SIGTERM -> "
        + (
            f"exit code {rc} in {shutdown_s:.2f} s"
            if rc is not None
            else f"no exit within {SHUTDOWN_TIMEOUT_S:g} s (killed)"
        )
        + f"; {len(recordings)} recording(s) written "
        f"({sum(p.stat().st_size for p in recordings) / 1e6:.1f} MB); "
        f"{n_log_errors} ERROR/Traceback line(s) in the server log",
    ]
    return "\n".join(lines)
