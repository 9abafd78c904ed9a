"""What-ifs and replays, lab side: the worker process, its pipes, and the ghost runs it streams.

`WhatIfPool` starts app/lab/whatif_worker.py in a second process and talks to it over
two pipes: the loop thread only ever *queues* messages (a sender thread writes them), and a
reader thread files what comes back into `GhostRun`s. So the live loop never waits for the
worker: a worker that is slow, busy or dead costs the loop nothing; a dead one is reported
on its ghosts (`error`), logged, and started again with the episode's inputs.

A `GhostRun` is one run of a push on another controller (a what-if, at the push) or again
(a replay of an earlier push): its frames (geom poses and markers at 40 Hz of sim time), its
trace (TRACE_COLUMNS at 100 Hz) and recorder samples (200 Hz), its outcome as the live
pushes have it (app/lab/push_log.py) and, at the end, its EpisodeResult. The ghost may run
ahead of the live robot; `frame_at` gives the frame to draw at a sim time, so the scene shows
both in sync.
"""

from __future__ import annotations

import bisect
import logging
import os
import queue
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

import app
from app.lab.whatif_worker import Job

log = logging.getLogger(__name__)

# A ghost stays on screen this long (sim time) after its last frame.
GHOST_LINGER_S = 3.0


@dataclass(frozen=True)
class GhostFrame:
    """What the scene draws of a ghost at one instant (arrays as the live snapshot's)."""

    ghost_id: int
    label: str
    t_s: float
    geom_xpos: np.ndarray  # (ngeom, 3)
    geom_xmat: np.ndarray  # (ngeom, 9)
    markers: dict[str, tuple[float, float, float] | None]


class GhostRun:
    """One ghost: filled by the pool's reader thread, read by the loop and the UI (the lock
    guards every field that changes)."""

    def __init__(self, job: Job, label: str, settings: dict[str, Any]) -> None:
        self.job = job
        self.id = job.job_id
        self.label = label
        self.settings = settings
        self.requested_wall_s = time.perf_counter()
        self.first_frame_wall_s: float | None = None
        self.done_wall_s: float | None = None
        self.status = "queued"  # queued | catching up | running | done | failed
        self.error: str | None = None
        self.same_as_live: bool | None = None
        self.state_sha: str | None = None
        self.outcome: dict[str, Any] | None = None
        self.result: dict[str, Any] | None = None
        self.steps: list[dict[str, Any]] = []
        self.final_qpos: bytes | None = None
        self.final_qvel: bytes | None = None
        self.computed_s = 0.0  # sim time reached
        self.history_s = 0.0  # while catching up: how far the pre-push history has got
        self.logged = False  # written to the episode's .rrd
        self.display_offset_s: float | None = None  # replay: live time - ghost time
        self._t: list[float] = []
        self._xpos: list[np.ndarray] = []
        self._xmat: list[np.ndarray] = []
        self._markers: list[dict[str, Any]] = []
        self.rows: list[tuple[float, ...]] = []
        self.samples: list[tuple[float, ...]] = []
        self._lock = threading.Lock()

    @property
    def finished(self) -> bool:
        return self.status in ("done", "failed")

    def add_frames(self, batch: dict[str, Any]) -> None:
        with self._lock:
            if self.first_frame_wall_s is None and len(batch["t"]):
                self.first_frame_wall_s = time.perf_counter()
            self._t.extend(float(t) for t in batch["t"])
            self._xpos.extend(batch["xpos"])
            self._xmat.extend(batch["xmat"])
            self._markers.extend(batch["markers"])
            self.rows.extend(batch["rows"])
            self.samples.extend(batch["samples"])
            self.outcome = batch["outcome"]
            self.computed_s = float(batch["time_s"])
            if self.status != "done":
                self.status = "running"

    def finish(self, payload: dict[str, Any]) -> None:
        with self._lock:
            self.result = payload["result"]
            self.outcome = payload["outcome"]
            self.steps = payload["steps"]
            self.final_qpos, self.final_qvel = payload["qpos"], payload["qvel"]
            self.status = "done"
            self.done_wall_s = time.perf_counter()

    def fail(self, error: str) -> None:
        with self._lock:
            if self.status != "done":
                self.status = "failed"
                self.error = error
                self.done_wall_s = time.perf_counter()

    def set_status(self, info: dict[str, Any]) -> None:
        with self._lock:
            if self.status in ("queued", "catching up"):
                self.status = str(info["state"])
            if "history_s" in info:
                self.history_s = float(info["history_s"])
            if "same_as_live" in info:
                self.same_as_live = info["same_as_live"]
                self.state_sha = info["state_sha"]

    def span_s(self) -> tuple[float, float] | None:
        with self._lock:
            return (self._t[0], self._t[-1]) if self._t else None

    def frame_at(self, t_s: float) -> GhostFrame | None:
        """The newest frame at or before sim time `t_s` (the first one before it starts)."""
        with self._lock:
            if not self._t:
                return None
            i = max(bisect.bisect_right(self._t, t_s) - 1, 0)
            return GhostFrame(
                self.id, self.label, self._t[i], self._xpos[i], self._xmat[i], self._markers[i]
            )

    def trace(self) -> list[tuple[float, ...]]:
        with self._lock:
            return list(self.rows)

    def to_dict(self) -> dict[str, Any]:
        """For /api/state: what it is, how far, its outcome and result (no frames)."""
        with self._lock:
            first = (
                None
                if self.first_frame_wall_s is None
                else 1e3 * (self.first_frame_wall_s - self.requested_wall_s)
            )
            res = self.result
            return {
                "id": self.id,
                "kind": self.job.kind,
                "push_id": self.job.push_id,
                "label": self.label,
                "settings": self.settings,
                "push": self.job.push.to_dict(),
                "status": self.status,
                "error": self.error,
                "outcome": self.outcome,
                "survived": None if res is None else res["survived"],
                "fell_at_s": None if res is None else res["fell_at_s"],
                "computed_until_s": self.computed_s,
                "history_s": self.history_s,
                "first_frame_ms": first,
                "same_as_live": self.same_as_live,
                "state_sha": self.state_sha,
            }


class WhatIfPool:
    """The worker process and the ghosts of this lab. `start()` starts the worker (the lab
    does on its first what-if, or at start with LabConfig.whatif_warm); every other method
    only queues and returns at once."""

    def __init__(self, nice: int = 5, keep: int = 8) -> None:
        self.nice = nice
        self._ghosts: deque[GhostRun] = deque(maxlen=keep)
        self._by_id: dict[int, GhostRun] = {}
        self._lock = threading.Lock()
        self._out: queue.SimpleQueue[tuple[Any, ...] | None] = queue.SimpleQueue()
        self._proc: Any = None
        self._jobs_conn: Any = None
        self._results_conn: Any = None
        self._threads: list[threading.Thread] = []
        self._stopping = False
        self.ready = threading.Event()
        self.restarts = 0
        self.last_error: str | None = None
        self.worker_pid: int | None = None
        # What a restarted worker must be told again (the loop's copy, sent in order).
        self._episode: tuple[int, Any] | None = None
        self._inputs: list[Any] = []
        self._follow: tuple[int, list[Any]] | None = None
        self._next_id = 0

    # -- lifecycle --------------------------------------------------------------------------
    @property
    def started(self) -> bool:
        return self._proc is not None

    def start(self) -> None:
        if self._proc is not None or self._stopping:
            return
        self._spawn()
        sender = threading.Thread(target=self._send_loop, name="pushlab-whatif-send", daemon=True)
        sender.start()
        self._threads.append(sender)

    def _spawn(self) -> None:
        # A fresh interpreter (`python -m app.lab.whatif_worker`), not multiprocessing's spawn:
        # that re-imports the parent's __main__, which a script without a __main__ guard
        # (a notebook, a benchmark) does not survive. The pipes are passed as fds.
        # In a session of its own: with the kernel's autogroup scheduling (on by default in
        # most distributions' kernels) the CPU is shared between sessions first, and a nice
        # value only orders processes within one. In the lab's session the busy worker drew
        # the session's share away from the loop against the browser's session, nice 10 or
        # not; on its own it is niced as a session (whatif_worker.py). `pushlab bench --lab
        # --whatif krause`, 4 + 4 runs alternated: real-time factor 0.936-0.999 (mean 0.965)
        # in the lab's session, 0.988-1.000 (mean 0.993) in its own.
        jobs_r, jobs_w = os.pipe()
        res_r, res_w = os.pipe()
        root = str(Path(app.__file__).resolve().parents[1])  # this very code tree
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([root, *filter(None, [env.get("PYTHONPATH")])])
        proc = subprocess.Popen(
            [
                sys.executable,
                # -P: no working directory on sys.path (as `-m` puts it first), so a
                # folder with a package of its own named `app` (a web project's) cannot stand
                # in for ours: the worker died on import and restarted for ever (measured).
                "-P",
                "-m",
                "app.lab.whatif_worker",
                str(jobs_r),
                str(res_w),
                str(self.nice),
            ],
            pass_fds=(jobs_r, res_w),
            env=env,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
        os.close(jobs_r)
        os.close(res_w)
        jobs, results = Connection(jobs_w, readable=False), Connection(res_r, writable=False)
        self._proc, self._jobs_conn, self._results_conn = proc, jobs, results
        self.worker_pid = proc.pid
        self.ready.clear()
        reader = threading.Thread(
            target=self._read_loop, args=(results, proc), name="pushlab-whatif-read", daemon=True
        )
        reader.start()
        self._threads.append(reader)
        # A new worker knows nothing: the current episode, its inputs, what to follow.
        if self._episode is not None:
            self._out.put(("episode", *self._episode))
            if self._inputs:
                self._out.put(("inputs", self._episode[0], 0, list(self._inputs)))
        if self._follow is not None:
            self._out.put(("follow", *self._follow))

    def stop(self, timeout_s: float = 3.0) -> None:
        self._stopping = True
        proc = self._proc
        if proc is None:
            return
        self._out.put(("stop",))
        self._out.put(None)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(2.0)
        for conn in (self._jobs_conn, self._results_conn):
            try:
                conn.close()
            except OSError:
                pass
        for t in self._threads:
            t.join(1.0)
        self._threads.clear()

    def _send_loop(self) -> None:
        while True:
            msg = self._out.get()
            if msg is None:
                return
            try:
                self._jobs_conn.send(msg)
            except (OSError, ValueError) as exc:  # the worker died: the reader restarts it
                if not self._stopping:
                    log.warning("what-if worker unreachable (%s); message dropped", exc)

    def _read_loop(self, conn: Any, proc: Any) -> None:
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                break
            try:
                self._dispatch(msg)
            except Exception:  # noqa: BLE001 - a bad message must not end the reader
                log.exception("what-if message %r failed", msg[:2])
        if self._stopping:
            return
        try:
            code: int | None = proc.wait(2.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            code = proc.wait(2.0)
        self.last_error = f"the what-if worker (pid {proc.pid}) died (exit code {code})"
        log.error("%s; starting a new one", self.last_error)
        for g in self.ghosts():
            if not g.finished:
                g.fail(f"{self.last_error}; this run is lost, push again")
        self.restarts += 1
        if self.restarts <= 5:
            self._spawn()
        else:
            log.error("the what-if worker died %d times: not started again", self.restarts)

    def _dispatch(self, msg: tuple[Any, ...]) -> None:
        kind = msg[0]
        if kind == "ready":
            self.worker_pid = int(msg[1])
            self.ready.set()
            return
        with self._lock:
            ghost = self._by_id.get(msg[1])
        if ghost is None:
            return
        if kind == "frames":
            ghost.add_frames(msg[2])
        elif kind == "done":
            ghost.finish(msg[2])
        elif kind == "error":
            log.warning("what-if %d (%s) failed: %s", ghost.id, ghost.label, msg[2])
            ghost.fail(str(msg[2]))
        elif kind == "status":
            ghost.set_status(msg[2])

    # -- the loop thread's side (all non-blocking) ------------------------------------------
    def new_episode(self, episode: int, base: Any) -> None:
        self._episode = (episode, base)
        self._inputs = []
        self._follow = None
        if self.started:
            self._out.put(("episode", episode, base))

    def add_inputs(self, episode: int, inputs: list[Any]) -> None:
        first = len(self._inputs)  # their index in the episode: a restarted worker skips
        self._inputs.extend(inputs)  # the ones it was sent again
        if self.started:
            self._out.put(("inputs", episode, first, list(inputs)))

    def live_tick(self, episode: int, tick: int) -> None:
        if self.started:
            self._out.put(("tick", episode, tick))

    def follow(self, episode: int, variants: list[Any]) -> None:
        self._follow = (episode, list(variants))
        self.start()
        self._out.put(("follow", episode, list(variants)))

    def submit(self, label: str, settings: dict[str, Any], **job: Any) -> GhostRun:
        self.start()
        self._next_id += 1
        ghost = GhostRun(Job(job_id=self._next_id, **job), label, settings)
        with self._lock:
            if len(self._ghosts) == self._ghosts.maxlen:
                self._by_id.pop(self._ghosts[0].id, None)
            self._ghosts.append(ghost)
            self._by_id[ghost.id] = ghost
        self._out.put(("job", ghost.job))
        return ghost

    # -- readers ----------------------------------------------------------------------------
    def ghosts(self) -> list[GhostRun]:
        with self._lock:
            return list(self._ghosts)

    def get(self, ghost_id: int) -> GhostRun | None:
        with self._lock:
            return self._by_id.get(ghost_id)

    def status(self) -> dict[str, Any]:
        return {
            "started": self.started,
            "ready": self.ready.is_set(),
            "pid": self.worker_pid,
            "restarts": self.restarts,
            "last_error": self.last_error,
        }
