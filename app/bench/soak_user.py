"""The scripted user of `pushlab bench --soak`: a course's worth of clicking, over the REST API.

What it does, at random (one seeded `random.Random`, so a run can be repeated): a push every
`push_every_s` (x0.6-1.4) of random force, direction, duration and timing ('now', or at a
random fraction of the next single support); every `action_every_s` on average one of:
method switch (now or at the next reset), DSP scaler toggle, nominal DSP time, reset, walking
command (in place, a random velocity, stop and walk again later), pause and play again,
slower speed and back to x1, list and download a finished recording (its size checked against
the listing), GET /api/config, the landing page, a compare-with choice, a replay of an
earlier push on another controller, or a bad request (a value out of range, bad JSON, an
unknown field, a path trick) whose 4xx answer is checked. A fifth of the pushes are
what-ifs (`compare_with` a random other controller). Every `flood_every_s` a
request flood: `flood_threads` threads send small pushes as fast as they can for `flood_s`,
and the lab's sim time over that second says whether the loop kept real time (40 threads:
the server answers each refusal after 0.1 s, so this is what hundreds per second takes).

Every answer is counted by (method, route, status); a refused connection or a timeout counts
as status "error". Nothing here decides pass or fail: the report does.
"""

from __future__ import annotations

import collections
import http.client
import json
import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from controller.footsteps import StepLimits

METHODS = ("proposed", "proposed-code", "krause", "instant-cp", "zmp-mpc", "fixed")
# What-ifs: this share of the pushes also runs on another controller (`compare_with`), and
# the user now and then replays an earlier push or picks a compare-with ahead of the pushes.
WHATIF_PUSH_FRACTION = 0.2
COMPARE_WITH = METHODS + ("dsp-flipped",)
# Bad requests and the answers they must get (422: validation; 404: not ours; 405: no such
# method on the route).
BAD_REQUESTS: tuple[tuple[str, str, Any, tuple[int, ...]], ...] = (
    ("POST", "/api/push", {"force_n": 5000.0}, (422,)),
    ("POST", "/api/push", {"force_n": "a lot"}, (422,)),
    ("POST", "/api/push", b"{not json", (422,)),
    ("POST", "/api/push", {"force_n": 100.0, "color": "red"}, (422,)),
    ("POST", "/api/push", {"force_n": 100.0, "duration_s": 0.0}, (422,)),
    ("POST", "/api/push", {"force_n": 100.0, "timing": "ssp", "remaining_fraction": 0}, (422,)),
    ("POST", "/api/push", {"force_n": float("nan")}, (422,)),
    ("PUT", "/api/config", {"method": "nope"}, (422,)),
    ("PUT", "/api/config", {"speed": 9.0}, (422,)),
    ("PUT", "/api/config", {"t_dsp_s": 5.0}, (422,)),
    ("PUT", "/api/config", {"walking": {"mode": "velocity", "vx_mps": 10.0}}, (422,)),
    ("GET", "/api/recordings/..%2F..%2Fetc%2Fpasswd", None, (404,)),
    ("GET", "/api/recordings/nope.rrd", None, (404,)),
    ("GET", "/api/nothing-here", None, (404,)),
    ("DELETE", "/api/state", None, (405,)),
)


def route_of(path: str) -> str:
    """The route a path belongs to (for counting): recordings by name become one route."""
    path = path.split("?", 1)[0]
    if path.startswith("/api/recordings/"):
        return "/api/recordings/{name}"
    if path.startswith("/api/pushes/") and path.endswith("/replay"):
        return "/api/pushes/{id}/replay"
    return path


class ApiClient:
    """One keep-alive HTTP connection to the lab; counts every answer by route and status."""

    def __init__(self, host: str, port: int, timeout_s: float = 30.0) -> None:
        self.host, self.port, self.timeout_s = host, port, timeout_s
        self._conn: http.client.HTTPConnection | None = None
        self.answers: collections.Counter[tuple[str, str, str]] = collections.Counter()

    def request(
        self, method: str, path: str, body: Any = None
    ) -> tuple[int, bytes, dict[str, str]]:
        """(status, body, headers); status 0 when no answer came (counted as 'error')."""
        if isinstance(body, bytes):
            data: bytes | None = body
        elif body is None:
            data = None
        else:
            # NaN is sent as the bare token NaN (not JSON): the server must refuse it.
            data = json.dumps(body).encode()
        headers = {"Content-Type": "application/json"} if data is not None else {}
        for attempt in (0, 1):
            reused = self._conn is not None
            try:
                if self._conn is None:
                    self._conn = http.client.HTTPConnection(self.host, self.port, self.timeout_s)
                self._conn.request(method, path, body=data, headers=headers)
                resp = self._conn.getresponse()
                payload = resp.read()
                break
            except (ConnectionResetError, BrokenPipeError, http.client.RemoteDisconnected):
                # uvicorn closes keep-alive connections idle for 5 s: the request never
                # reached it, so send it again once on a fresh connection.
                self.close()
                if reused and attempt == 0:
                    continue
                self.answers[(method, route_of(path), "error")] += 1
                return 0, b"", {}
            except (OSError, http.client.HTTPException):
                self.close()
                self.answers[(method, route_of(path), "error")] += 1
                return 0, b"", {}
        self.answers[(method, route_of(path), str(resp.status))] += 1
        return resp.status, payload, {k.lower(): v for k, v in resp.getheaders()}

    def json(self, method: str, path: str, body: Any = None) -> tuple[int, Any]:
        status, payload, _ = self.request(method, path, body)
        try:
            return status, json.loads(payload) if payload else None
        except ValueError:
            return status, None

    def close(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None


@dataclass
class FloodResult:
    """One flood: requests sent and answered by status, over `seconds` of wall time, and
    the lab's sim time over it (rtf: sim seconds per wall second, at x1 and playing)."""

    seconds: float
    requests: int
    answers: dict[str, int]
    rtf: float | None
    accepted_bound: float  # what the bucket can let through: burst + rate x seconds


@dataclass
class UserLog:
    actions: collections.Counter[str] = field(default_factory=collections.Counter)
    pushes_sent: int = 0
    pushes_accepted: int = 0
    bad_requests: int = 0
    bad_request_surprises: list[str] = field(default_factory=list)
    downloads: int = 0
    download_bytes: int = 0
    download_mismatches: list[str] = field(default_factory=list)
    floods: list[FloodResult] = field(default_factory=list)
    state_bytes_max: int = 0


@dataclass
class SoakUser:
    """Drives the lab at host:port until `run(until_s)` returns (perf_counter deadline)."""

    host: str
    port: int
    rng: random.Random
    push_every_s: float = 5.0
    action_every_s: float = 3.0
    flood_every_s: float = 150.0
    flood_s: float = 1.0
    # 40 connections: the server answers each refusal after 0.1 s, so it takes this many
    # to send hundreds of pushes per second (~480/s measured).
    flood_threads: int = 40
    max_pushes_per_s: float = 20.0  # the server's documented rate, for the flood's bound
    log: UserLog = field(default_factory=UserLog)
    answers: collections.Counter[tuple[str, str, str]] = field(default_factory=collections.Counter)

    def run(self, until_s: float) -> None:
        client = ApiClient(self.host, self.port)
        rng = self.rng
        undo: list[tuple[float, str, Callable[[], None]]] = []  # (when, name, what)
        now = time.perf_counter()
        next_push = now + rng.uniform(0.5, 1.5) * self.push_every_s
        next_action = now + rng.expovariate(1.0 / self.action_every_s)
        next_flood = now + self.flood_every_s
        next_state = now
        try:
            while (now := time.perf_counter()) < until_s:
                for item in [u for u in undo if u[0] <= now]:
                    undo.remove(item)
                    item[2]()
                    self.log.actions[item[1]] += 1
                if now >= next_state:
                    next_state = now + 1.0
                    status, payload, _ = client.request("GET", "/api/state")
                    self.log.state_bytes_max = max(self.log.state_bytes_max, len(payload))
                if now >= next_flood and now + self.flood_s + 5.0 < until_s:
                    for _, _, what in undo:  # back to x1 and playing: the flood's RTF is x1
                        what()
                    undo.clear()
                    self._flood(client)
                    next_flood = time.perf_counter() + self.flood_every_s
                    continue
                if now >= next_push:
                    self._push(client)
                    next_push = now + rng.uniform(0.6, 1.4) * self.push_every_s
                if now >= next_action:
                    self._action(client, undo, now)
                    next_action = now + rng.expovariate(1.0 / self.action_every_s)
                time.sleep(0.05)
        finally:
            for _, _, what in undo:
                what()
            self.answers.update(client.answers)
            client.close()

    # -- what a user does ----------------------------------------------------------------------
    def _push(self, client: ApiClient) -> None:
        rng = self.rng
        body: dict[str, Any] = {
            "force_n": round(rng.uniform(30.0, 350.0), 1),
            "direction_deg": round(rng.uniform(0.0, 360.0), 1),
            "duration_s": round(rng.uniform(0.1, 0.3), 2),
        }
        if rng.random() < 0.4:
            body.update(timing="ssp", remaining_fraction=round(rng.uniform(0.1, 0.95), 2))
        if rng.random() < WHATIF_PUSH_FRACTION:
            # A what-if: the push on another controller too, in the lab's worker process.
            body["compare_with"] = rng.choice(COMPARE_WITH)
            self.log.actions["whatif_push"] += 1
        self.log.pushes_sent += 1
        status, _ = client.json("POST", "/api/push", body)
        if status == 202:
            self.log.pushes_accepted += 1

    def _action(
        self, client: ApiClient, undo: list[tuple[float, str, Callable[[], None]]], now: float
    ) -> None:
        rng = self.rng
        choices: list[tuple[str, float]] = [
            ("method", 2.0),
            ("dsp_scaler", 1.0),
            ("t_dsp", 1.0),
            ("reset", 2.0),
            ("walk_in_place", 1.5),
            ("walk_velocity", 2.0),
            ("walk_stop", 0.7),
            ("pause", 1.0),
            ("speed", 1.0),
            ("download", 2.0),
            ("config", 0.5),
            ("landing", 0.3),
            ("bad_request", 2.0),
            ("compare_with", 0.5),
            ("replay", 0.7),
        ]
        name = rng.choices([c[0] for c in choices], weights=[c[1] for c in choices])[0]
        self.log.actions[name] += 1

        def config(body: dict[str, Any]) -> Callable[[], None]:
            def put() -> None:
                client.request("PUT", "/api/config", body)

            return put

        if name == "method":
            apply = "now" if rng.random() < 0.7 else "reset"
            config({"method": rng.choice(METHODS), "apply": apply})()
        elif name == "dsp_scaler":
            config({"dsp_scaler": rng.random() < 0.5})()
        elif name == "t_dsp":
            config({"t_dsp_s": rng.choice((0.1, 0.2, 0.3))})()
        elif name == "reset":
            client.request("POST", "/api/reset")
        elif name == "walk_in_place":
            config({"walking": {"mode": "in_place"}})()
        elif name == "walk_velocity":
            # Within the advertised walking limits (StepLimits; bad values are the bad-request
            # list's job). The soaks in docs/soak drew from the older, wider ranges: ~64 % of
            # their velocity commands were refused with a 422.
            lim = StepLimits()
            vel = {
                "mode": "velocity",
                "vx_mps": round(rng.uniform(lim.min_vx_mps, lim.max_vx_mps), 2),
                "vy_mps": round(rng.uniform(-lim.max_vy_mps, lim.max_vy_mps), 2),
                "yaw_rate_radps": round(rng.uniform(-0.2, 0.2), 2),
            }
            config({"walking": vel})()
        elif name == "walk_stop":
            config({"walking": {"mode": "stop"}})()
            again = config({"walking": {"mode": "in_place"}})
            undo.append((now + rng.uniform(2.0, 6.0), "walk_again", again))
        elif name == "pause":
            config({"playing": False})()
            undo.append((now + rng.uniform(0.5, 2.0), "play", config({"playing": True})))
        elif name == "speed":
            config({"speed": rng.choice((0.25, 0.5, 0.75))})()
            undo.append((now + rng.uniform(2.0, 5.0), "speed_back", config({"speed": 1.0})))
        elif name == "download":
            self._download(client)
        elif name == "config":
            client.request("GET", "/api/config")
        elif name == "landing":
            client.request("GET", "/")
        elif name == "compare_with":
            # Chosen ahead of the pushes: the worker keeps that controller's history level.
            config({"compare_with": rng.choice(COMPARE_WITH + ("none", "none"))})()
        elif name == "replay":
            self._replay(client)
        else:
            method, path, body, expected = rng.choice(BAD_REQUESTS)
            status, _, _ = client.request(method, path, body)
            self.log.bad_requests += 1
            if status not in expected:
                self.log.bad_request_surprises.append(f"{method} {path} {body!r} -> {status}")

    def _replay(self, client: ApiClient) -> None:
        """Re-run one of this episode's pushes on another controller (the live robot walks on)."""
        status, state = client.json("GET", "/api/state")
        ok = status == 200 and isinstance(state, dict)
        # The state lists earlier episodes' pushes too; a replay takes this episode's only.
        pushes = [p for p in state["pushes"] if p.get("episode") == state["episode"]] if ok else []
        if not pushes:
            return
        push_id = self.rng.choice(pushes)["id"]
        body = {"compare_with": self.rng.choice(COMPARE_WITH)}
        client.request("POST", f"/api/pushes/{push_id}/replay", body)

    def _download(self, client: ApiClient) -> None:
        status, listing = client.json("GET", "/api/recordings")
        done = [r for r in (listing or []) if not r.get("current")] if status == 200 else []
        if not done:
            return
        rec = self.rng.choice(done)
        status, payload, _ = client.request("GET", f"/api/recordings/{rec['name']}")
        if status == 404:  # retention deleted it since the listing: allowed
            return
        self.log.downloads += 1
        self.log.download_bytes += len(payload)
        if status != 200 or len(payload) != rec["bytes"]:
            self.log.download_mismatches.append(
                f"{rec['name']}: status {status}, {len(payload)} bytes, listed {rec['bytes']}"
            )

    def _flood(self, client: ApiClient) -> None:
        """`flood_threads` threads pushing (10 N, harmless) as fast as they can."""
        status, s0 = client.json("GET", "/api/state")
        w0 = time.perf_counter()
        stop_at = w0 + self.flood_s
        clients = [ApiClient(self.host, self.port) for _ in range(self.flood_threads)]

        def hammer(c: ApiClient) -> None:
            while time.perf_counter() < stop_at:
                c.request("POST", "/api/push", {"force_n": 10.0, "duration_s": 0.05})

        threads = [threading.Thread(target=hammer, args=(c,), daemon=True) for c in clients]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        w1 = time.perf_counter()
        _, s1 = client.json("GET", "/api/state")
        answers: collections.Counter[str] = collections.Counter()
        for c in clients:
            for (_, _, code), n in c.answers.items():
                answers[code] += n
            self.answers.update(c.answers)
            c.close()
        rtf = None  # sim_total_s counts every tick since start, across resets
        if s0 and s1 and "sim_total_s" in s0:
            rtf = (s1["sim_total_s"] - s0["sim_total_s"]) / (w1 - w0)
        self.log.floods.append(
            FloodResult(
                seconds=w1 - w0,
                requests=sum(answers.values()),
                answers=dict(answers),
                rtf=rtf,
                accepted_bound=self.max_pushes_per_s * (1.0 + (w1 - w0)),
            )
        )
        self.log.actions["flood"] += 1
