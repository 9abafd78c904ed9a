"""The what-if worker: a second process that runs the lab's pushes on other controllers.

Started once per lab (app/lab/whatif.py: a fresh interpreter, never a fork of the threaded
server) and kept warm: the model compiled, a replay (`History`, app/core/inputs.py)
of the live episode for each controller being compared, kept level with the live loop from
the inputs the loop sends it. On a what-if the history of the other controller is advanced
to the push's tick (usually it is there already), the push is applied to it and the process
forks (as app/batch/fork_at_push.py does): the child runs the push to its outcome and
streams frames back, the history goes on following the live episode. A replay of an earlier
push builds a history of its own from t = 0 up to that push.

Why a history of the *other* controller and not the live robot's state: the controllers
carry state that is theirs (the MPC's last plan, the step schedule as their stepping QP left
it, filters, native solver workspaces that cannot be copied; fork_at_push.py measured it), so
the only exact pre-push state of controller B is B's own run of the same episode — the same
start and the same inputs at the same ticks. Its ghost therefore equals a headless run of B
with the same pushes bit for bit (tests/test_whatif.py), and a what-if with the live
settings reproduces the live robot exactly (`same_as_live` in its report).

Messages in (tuples on `jobs`): ("episode", ep, SessionConfig), ("inputs", ep, first_index,
[Input]), ("tick", ep, live_tick), ("follow", ep, [SessionConfig]), ("job", Job), ("stop",).
Out (on `results`): ("ready", pid), ("frames", job_id, dict), ("done", job_id, dict),
("error", job_id, text), ("status", job_id, dict).

Fault injection for the fault tests: $PUSHLAB_WHATIF_FAULT = "child-raise" (the forked run
raises after its first frames), "worker-exit" (the worker dies on its first job).
"""

from __future__ import annotations

import hashlib
import logging
import os
import pickle
import select
import signal
import struct
import time
import traceback
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

FAULT_ENV = "PUSHLAB_WHATIF_FAULT"
FRAME_EVERY_TICKS = 50  # 40 Hz of sim time: the UI draws at 20 Hz
ROW_EVERY_TICKS = 20  # 100 Hz: the lab's plot ring and push outcome rate
SAMPLE_EVERY_TICKS = 10  # 200 Hz: the recorder's rate
SEND_EVERY_TICKS = 100  # the child sends a batch every 50 ms of sim time
FOLLOW_CHUNK_TICKS = 100  # the worker checks its pipes at least every 100 ticks
MAX_HISTORIES = 4  # ~10 MB each
CHILD_EXTRA_NICE = 5  # a ghost run is this much nicer than the worker that follows the lab

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Job:
    """One ghost run: `variant` replaying episode `episode`'s inputs up to `fork_tick`, then
    `push` (already among the inputs for a what-if; added here for a replay with another
    push) until sim time `end_s` or a fall. `live_sha`: sha256 of the live qpos + qvel at
    that tick, to say whether the ghost started from the same bytes."""

    job_id: int
    episode: int
    variant: Any  # SessionConfig
    fork_tick: int
    push: Any  # Push
    push_id: int
    end_s: float
    kind: str  # "what-if" | "replay"
    # A replay with a push of its own (force, direction, duration changed): it replaces the
    # input of push `push_id`.
    extra_push: bool = False
    live_sha: str | None = None


def state_sha(data: Any) -> str:
    return hashlib.sha256(data.qpos.tobytes() + data.qvel.tobytes()).hexdigest()


# --- the forked run ------------------------------------------------------------------------


def _write(fd: int, msg: Any) -> None:
    payload = pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL)
    data = struct.pack("<I", len(payload)) + payload
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def run_ghost(history: Any, job: Job, fd: int, fault: str | None) -> None:
    """In the forked child: run the push on `history` (this process's copy) and stream it."""
    from app.core.sample_row import telemetry_row
    from app.lab.plots import ghost_row
    from app.lab.push_log import PushRecord
    from app.lab.snapshot import markers

    run = history.run
    session = run.session
    sim = session.sim
    dt = sim.dt_s
    run.n_ticks = int(round(job.end_s / dt))
    rec = PushRecord(job.push_id, job.push, job.kind, "now", 0.0)
    sched = getattr(session, "schedule", None)
    last_step = -1
    planned: tuple[int, tuple[float, float]] | None = None
    frames: dict[str, list[Any]] = {"t": [], "tick": [], "xpos": [], "xmat": [], "markers": []}
    rows: list[tuple[float, ...]] = []
    samples: list[tuple[float, ...]] = []
    sent_frames = 0
    t_start = time.perf_counter()

    def flush(final: bool = False) -> None:
        nonlocal frames, rows, samples, sent_frames
        if frames["t"] or rows or final:
            batch = {
                "t": np.array(frames["t"]),
                "tick": np.array(frames["tick"], dtype=np.int64),
                "xpos": np.array(frames["xpos"], dtype=np.float32).reshape(-1, sim.model.ngeom, 3),
                "xmat": np.array(frames["xmat"], dtype=np.float32).reshape(-1, sim.model.ngeom, 9),
                "markers": frames["markers"],
                "rows": rows,
                "samples": samples,
                "outcome": rec.to_dict(),
                "time_s": sim.time_s,
                "wall_s": time.perf_counter() - t_start,
            }
            _write(fd, ("frames", job.job_id, batch))
            sent_frames += len(frames["t"])
            frames = {k: [] for k in frames}
            rows, samples = [], []

    def frame() -> None:
        frames["t"].append(sim.time_s)
        frames["tick"].append(session.ticks)
        frames["xpos"].append(sim.data.geom_xpos.astype(np.float32))
        frames["xmat"].append(sim.data.geom_xmat.astype(np.float32))
        frames["markers"].append(markers(session.telemetry, planned))

    frame()  # the pre-push pose: the first frame goes out at once
    flush()
    while not run.finished:
        # To the next tick anything is taken at (every SAMPLE_EVERY_TICKS; FRAME_, ROW_ and
        # SEND_EVERY_TICKS are its multiples) or the fall: advance() once per tick cost ~3 %
        # of the worker's CPU in its own set-up (py-spy). The same ticks: the same run.
        nxt = (session.ticks // SAMPLE_EVERY_TICKS + 1) * SAMPLE_EVERY_TICKS
        run.advance(until_tick=run.ticks_run + nxt - session.ticks)
        ticks = session.ticks
        tel = session.telemetry
        if ticks % SAMPLE_EVERY_TICKS == 0 and tel is not None:
            samples.append(telemetry_row(tel))
        if ticks % ROW_EVERY_TICKS == 0 and tel is not None:
            rows.append(ghost_row(ticks, tel))
            k = tel.step_index
            if k != last_step:
                last_step = k
                if sched is not None and 0 <= k < sched.n_steps:
                    planned = (k, sched.landing_xy(k))
            rec.follow(tel, fallen=sim.fallen, schedule=sched, planned_landing=planned)
        if ticks % FRAME_EVERY_TICKS == 0 or sim.fallen:
            frame()
        if ticks % SEND_EVERY_TICKS == 0:
            flush()
            if fault == "child-raise" and sent_frames > 2:
                raise RuntimeError("injected what-if fault (PUSHLAB_WHATIF_FAULT=child-raise)")
    if sim.fallen:
        rec.fell_at_s = sim.fell_at_s
        rec.outcome = "fell"
    elif rec.outcome not in ("recovered", "fell"):
        rec.outcome = "recovered" if sim.time_s >= job.push.end_s else rec.outcome
    frame()
    flush(final=True)
    result = run.result()
    qpos, qvel = run.final_qpos_qvel()
    _write(
        fd,
        (
            "done",
            job.job_id,
            {
                "result": result.to_dict(),
                "qpos": qpos,
                "qvel": qvel,
                "outcome": rec.to_dict(),
                "steps": session.steps_report(),
                "wall_s": time.perf_counter() - t_start,
            },
        ),
    )


# --- the worker ----------------------------------------------------------------------------


class _Child:
    def __init__(self, pid: int, fd: int, job: Job) -> None:
        self.pid, self.fd, self.job = pid, fd, job
        self.buf = b""
        self.done = False


class Worker:
    """The worker's state: episodes' inputs, histories, pending jobs, running children."""

    def __init__(self, jobs: Any, results: Any, fault: str | None) -> None:
        self.jobs, self.results, self.fault = jobs, results, fault
        self.episode = -1
        self.base: Any = None
        self.inputs: list[Any] = []
        self.live_tick = 0
        self.follow: list[Any] = []
        self.histories: OrderedDict[tuple[int, Any], Any] = OrderedDict()
        self.pending: list[tuple[Job, Any]] = []
        self.children: dict[int, _Child] = {}
        self.running = True
        self._progress_wall_s = 0.0

    def send(self, *msg: Any) -> None:
        self.results.send(msg)

    # -- messages --------------------------------------------------------------------------
    def handle(self, msg: tuple[Any, ...]) -> None:
        kind = msg[0]
        if kind == "stop":
            self.running = False
        elif kind == "episode":
            _, ep, base = msg
            self.episode, self.base, self.inputs, self.live_tick = ep, base, [], 0
            self.follow = []
            for key in [k for k in self.histories if k[0] != ep]:
                del self.histories[key]
            self.pending = [(j, h) for j, h in self.pending if j.episode == ep]
        elif kind == "inputs":
            _, ep, first, inputs = msg
            inputs = inputs[len(self.inputs) - first :] if first < len(self.inputs) else inputs
            if ep == self.episode and inputs:
                self.inputs.extend(inputs)
                for (hep, _), h in self.histories.items():
                    if hep == ep:
                        h.extend(inputs)
        elif kind == "tick":
            _, ep, tick = msg
            if ep == self.episode:
                self.live_tick = tick
        elif kind == "follow":
            _, ep, variants = msg
            if ep == self.episode:
                self.follow = list(variants)
        elif kind == "job":
            self.start_job(msg[1])

    def history(self, variant: Any, *, at_most_tick: int) -> Any:
        """The kept history of `variant` in this episode if it has not passed `at_most_tick`
        (a what-if: it follows the live loop), else a new one from t = 0 (a replay of an
        earlier push), kept only when there was none."""
        from app.core.inputs import History

        key = (self.episode, variant)
        kept = self.histories.get(key)
        if kept is not None and kept.ticks <= at_most_tick:
            self.histories.move_to_end(key)
            return kept
        h = History(variant, self.inputs)
        if kept is None:
            self.histories[key] = h
            while len(self.histories) > MAX_HISTORIES:
                self.histories.popitem(last=False)
        return h

    def start_job(self, job: Job) -> None:
        if self.fault == "worker-exit":
            os._exit(3)
        if job.episode != self.episode:
            self.send("error", job.job_id, f"episode {job.episode} is over; nothing to replay")
            return
        try:
            h = self.history(job.variant, at_most_tick=job.fork_tick)
        except Exception as exc:  # noqa: BLE001 - a bad variant fails this job only
            self.send("error", job.job_id, f"{type(exc).__name__}: {exc}")
            return
        info = {"state": "catching up", "history_s": h.run.session.sim.time_s}
        self.send("status", job.job_id, info)
        self.pending.append((job, h))

    # -- work ------------------------------------------------------------------------------
    def step(self) -> bool:
        """One piece of work (≤ FOLLOW_CHUNK_TICKS ticks); True if there is more to do."""
        for i, (job, h) in enumerate(self.pending):
            if h.ticks < job.fork_tick and not h.fallen:
                h.advance_to(job.fork_tick, FOLLOW_CHUNK_TICKS)
                now = time.perf_counter()
                if now - self._progress_wall_s >= 0.5:  # the panel says how far it got
                    self._progress_wall_s = now
                    info = {"state": "catching up", "history_s": h.run.session.sim.time_s}
                    self.send("status", job.job_id, info)
                return True
            del self.pending[i]
            self.fork(job, h)
            return True
        for variant in self.follow:
            key = (self.episode, variant)
            h = self.histories.get(key)
            if h is None:
                try:
                    h = self.history(variant, at_most_tick=self.live_tick)
                except Exception:  # noqa: BLE001 - its jobs will say why
                    log.exception("cannot follow %r", variant)
                    self.follow.remove(variant)
                    return True
            if h.ticks < self.live_tick and not h.fallen:
                h.advance_to(self.live_tick, FOLLOW_CHUNK_TICKS)
                return True
        return False

    def fork(self, job: Job, h: Any) -> None:
        if h.fallen:
            t = h.run.session.sim.fell_at_s
            self.send(
                "error",
                job.job_id,
                f"{_label(job.variant)} had already fallen at t = {t:.2f} s in this episode "
                "(after an earlier push): nothing to compare from here",
            )
            return
        try:
            # The inputs of the push's tick, the push among them; a replay with a push of its
            # own leaves the original out and adds its own.
            h.apply_due(skip_push_id=job.push_id if job.extra_push else None)
            if job.extra_push:
                h.run.add_push(job.push)
        except Exception as exc:  # noqa: BLE001
            self.send("error", job.job_id, f"{type(exc).__name__}: {exc}")
            return
        sha = state_sha(h.run.session.sim.data)
        same = None if job.live_sha is None else sha == job.live_sha
        status = {"state": "running", "state_sha": sha, "same_as_live": same}
        self.send("status", job.job_id, status)
        read_fd, write_fd = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: never returns into the worker
            code = 1
            try:
                os.close(read_fd)
                signal.signal(signal.SIGINT, signal.SIG_DFL)
                # The ghost may run ahead of the live robot; the history that keeps the next
                # what-if warm, and the live loop, come first.
                os.nice(CHILD_EXTRA_NICE)
                run_ghost(h, job, write_fd, self.fault)
                code = 0
            except BaseException as exc:  # noqa: BLE001 - report everything
                try:
                    _write(write_fd, ("error", job.job_id, f"{type(exc).__name__}: {exc}"))
                    _write(write_fd, ("trace", job.job_id, traceback.format_exc()))
                except Exception:  # noqa: BLE001
                    pass
            finally:
                os._exit(code)
        os.close(write_fd)
        os.set_blocking(read_fd, False)
        self.children[read_fd] = _Child(pid, read_fd, job)
        key = (self.episode, job.variant)
        if job.extra_push and self.histories.get(key) is h:  # not the episode's history now
            del self.histories[key]

    def relay(self, fd: int) -> None:
        child = self.children[fd]
        try:
            chunk = os.read(fd, 1 << 20)
        except BlockingIOError:
            return
        if chunk:
            child.buf += chunk
            while len(child.buf) >= 4:
                (n,) = struct.unpack("<I", child.buf[:4])
                if len(child.buf) < 4 + n:
                    break
                msg = pickle.loads(child.buf[4 : 4 + n])
                child.buf = child.buf[4 + n :]
                if msg[0] == "trace":
                    log.error("what-if %d failed:\n%s", msg[1], msg[2])
                    continue
                if msg[0] in ("done", "error"):
                    child.done = True
                self.send(*msg)
            return
        os.close(fd)
        del self.children[fd]
        _, status = os.waitpid(child.pid, 0)
        if not child.done:
            how = (
                f"killed by signal {os.WTERMSIG(status)}"
                if os.WIFSIGNALED(status)
                else f"exit code {os.waitstatus_to_exitcode(status)}"
            )
            self.send("error", child.job.job_id, f"the ghost run died without a result ({how})")

    def loop(self) -> None:
        while self.running:
            busy = bool(self.pending) or any(
                (h := self.histories.get((self.episode, v))) is None
                or (h.ticks < self.live_tick and not h.fallen)
                for v in self.follow
            )
            fds: list[Any] = [self.jobs, *self.children]  # a Connection and child fds
            ready, _, _ = select.select(fds, [], [], 0.0 if busy else 0.05)
            for r in ready:
                if r is self.jobs:
                    while self.jobs.poll():
                        self.handle(self.jobs.recv())
                else:
                    self.relay(r)
            if busy:
                self.step()
        for child in self.children.values():
            try:
                os.kill(child.pid, signal.SIGKILL)
                os.waitpid(child.pid, 0)
            except OSError:
                pass


def _label(variant: Any) -> str:
    text = str(variant.method) + (" + DSP scaler" if variant.dsp_scaler else "")
    if variant.overrides:
        text += " " + " ".join(f"{k}={v}" for k, v in variant.overrides)
    return text


def set_session_nice(nice: int) -> None:
    """This session's autogroup nice (Linux with autogroup scheduling; an ordinary user may
    raise it): the worker runs in a session of its own (whatif.py), and across sessions only
    the autogroup's nice counts. Nothing to do where there is no autogroup."""
    try:
        with open("/proc/self/autogroup", "w") as f:
            f.write(str(nice))
    except OSError:
        pass


def worker_main(jobs: Any, results: Any, nice: int) -> None:
    """The worker process's entry point: `python -m app.lab.whatif_worker JOBS_FD
    RESULTS_FD NICE` (app/lab/whatif.py starts it)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the lab stops us; Ctrl-C goes to it
    if nice:
        os.nice(nice)
        set_session_nice(nice)
    from app.core.session import Session, SessionConfig

    Session(SessionConfig(scenario="walk"))  # warm: imports, model compiled, solvers set up
    # What a ghost child imports, imported once here: a fork inherits it. The child used to
    # import app.core.recorder (and so rerun) for one function: 0.6-1.1 s of CPU before each
    # ghost's first frame.
    import app.core.sample_row
    import app.lab.plots
    import app.lab.push_log
    import app.lab.snapshot  # noqa: F401

    worker = Worker(jobs, results, os.environ.get(FAULT_ENV) or None)
    worker.send("ready", os.getpid())
    try:
        worker.loop()
    except (EOFError, OSError):
        pass  # the lab went away


if __name__ == "__main__":
    import sys
    from multiprocessing.connection import Connection

    jobs_fd, results_fd, nice_level = (int(a) for a in sys.argv[1:4])
    worker_main(
        Connection(jobs_fd, writable=False), Connection(results_fd, readable=False), nice_level
    )
