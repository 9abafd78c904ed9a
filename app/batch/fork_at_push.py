"""Trials forked from a saved pre-push state: each shared walking history is simulated once.

Every trial of one (controller variant, timing case) walks the same ~5.9 s before its push;
only the push (force, direction) differs. A worker process simulates that history once,
without the push, up to the last tick before the push starts, and keeps it (`HISTORIES`,
keyed by the push-free session config, the push start and the model files' stamps). Every
trial then runs in an `os.fork()` child of the worker, which adds the push to its copy and
ticks on to the end; the worker's copy is never advanced, so the next trial forks from the
same bytes. A forked trial is ~3.2 s of simulation instead of ~9 s.

Why fork and not a deep copy of the session:

- the controller holds native piqp DenseSolver workspaces (balance MPC and stepping QP) that
  cannot be pickled or deep-copied. Re-creating one with `setup()` from the same matrices is
  not the same solver: measured on 60 walking-like CP-MPC instances, a fresh `setup()` and
  the `update()` of the running workspace gave different bits in 59 (up to 4e-11 m in the
  ZMP plan). That breaks bit identity with a full run, and a trial at its threshold can flip.
- fork copies the whole process image copy-on-write (a few ms), so the child continues from
  exactly the bytes a full run has at that tick, solver internals included, without knowing
  the controller's internals (which others are rewriting for speed).

What fork costs: POSIX only (`os.fork`); and the child is a fork of a process that may have
threads (a Dask worker runs tasks beside its event loop). The child therefore only runs
numpy / MuJoCo / pinocchio / piqp code, reports through a pipe and leaves with `os._exit`,
never touching the parent's locks, sockets, queues or atexit hooks. (Python >= 3.12 warns
about forking a threaded process; the project pins 3.11.)

A forked trial must be the full run, bit for bit: tests/test_fork_at_push.py checks survived,
fell_at_s, the whole report but timing, and the final qpos/qvel bytes against full runs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import pickle
import signal
import traceback
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

from app.core.episode import EpisodeConfig, EpisodeResult, EpisodeRun
from app.core.session import ScenarioError, Session, SessionConfig

# Histories one worker keeps [-]. One is a Session (~10 MB: MuJoCo model and data, pinocchio,
# controller); a paper sweep needs methods x timing cases = 12 of them per worker.
MAX_HISTORIES = 32


class ForkError(RuntimeError):
    """A forked trial's child died without reporting (killed, crashed)."""


@dataclass(frozen=True)
class EpisodeOutput:
    """An episode's report plus its final simulation state, to compare runs bit for bit.

    qpos, qvel: MjData.qpos / qvel at the end as raw float64 bytes.
    history_built: this call simulated the pre-push history (the first trial of it in this
    process); False for a full run and for a trial forked from a kept history.
    """

    result: EpisodeResult
    qpos: bytes
    qvel: bytes
    forked: bool
    history_built: bool

    def state_sha256(self) -> str:
        return hashlib.sha256(self.qpos + self.qvel).hexdigest()


def run_full(config: EpisodeConfig) -> EpisodeOutput:
    """The episode from scratch (the reference every forked trial must reproduce)."""
    if config.rrd_path is not None:
        raise ScenarioError("run_full does not record; use app.core.episode.run_episode")
    run = EpisodeRun(config, Session(config.session))
    run.advance()
    return _output(run, forked=False, history_built=False)


def run_forked(config: EpisodeConfig) -> EpisodeOutput:
    """The episode forked from this process's kept history up to its first push."""
    run, built = HISTORIES.get(config)
    return _in_child(run, config, built)


def _output(run: EpisodeRun, *, forked: bool, history_built: bool) -> EpisodeOutput:
    qpos, qvel = run.final_qpos_qvel()
    return EpisodeOutput(run.result(), qpos, qvel, forked, history_built)


# --- the kept histories ----------------------------------------------------------------------


def model_stamp(scene_path: str) -> tuple[tuple[str, int, int], ...]:
    """(name, mtime [ns], size [B]) of the model files beside the scene: a history simulated
    before the model was regenerated must not be forked into a trial after it."""
    folder = Path(scene_path).parent
    return tuple(
        (p.name, p.stat().st_mtime_ns, p.stat().st_size) for p in sorted(folder.glob("*.xml"))
    )


@dataclass(frozen=True)
class HistoryKey:
    session: SessionConfig  # without pushes
    push_start_s: float
    model: tuple[tuple[str, int, int], ...]


def history_key(config: EpisodeConfig) -> HistoryKey:
    """What the pre-push history of `config` depends on; refuses configs it cannot fork."""
    pushes = config.session.pushes
    if not pushes:
        raise ScenarioError("a forked trial needs a push; this config has none")
    if config.rrd_path is not None:
        raise ScenarioError(f"rrd_path={config.rrd_path!r}: a forked trial cannot be recorded")
    start = pushes[0].start_s
    early = [p.start_s for p in pushes if p.start_s < start]
    if early:
        raise ScenarioError(
            f"pushes at {early} s start before the first push at {start} s; a forked trial "
            "needs the first push to be the earliest"
        )
    base = dataclasses.replace(config.session, pushes=())
    return HistoryKey(base, start, model_stamp(config.session.sim.scene_path))


class HistoryCache:
    """Pre-push histories of this process, least recently used dropped beyond `max_entries`."""

    def __init__(self, max_entries: int = MAX_HISTORIES) -> None:
        if max_entries < 1:
            raise ValueError(f"max_entries={max_entries} is outside the allowed range [1, inf)")
        self.max_entries = max_entries
        self._runs: OrderedDict[HistoryKey, EpisodeRun] = OrderedDict()
        self.built = 0  # histories simulated by this process

    def __len__(self) -> int:
        return len(self._runs)

    def get(self, config: EpisodeConfig) -> tuple[EpisodeRun, bool]:
        """The history for `config` and whether this call had to simulate it."""
        key = history_key(config)
        run = self._runs.get(key)
        if run is not None:
            self._runs.move_to_end(key)
            return run, False
        run = _simulate_history(key)
        self._runs[key] = run
        self.built += 1
        while len(self._runs) > self.max_entries:
            self._runs.popitem(last=False)
        return run, True

    def clear(self) -> None:
        self._runs.clear()


def _simulate_history(key: HistoryKey) -> EpisodeRun:
    # The history's own length only has to reach the push; the trial sets the real one.
    config = EpisodeConfig(session=key.session, duration_s=key.push_start_s + 1.0)
    run = EpisodeRun(config, Session(key.session), push_start_s=key.push_start_s)
    run.advance(until_s=key.push_start_s)
    return run


HISTORIES = HistoryCache()


# --- the fork --------------------------------------------------------------------------------


def _in_child(run: EpisodeRun, config: EpisodeConfig, built: bool) -> EpisodeOutput:
    """Continue a copy of `run` as `config` in a child process; `run` itself is untouched."""
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: whatever happens, it must never return into the caller
        code = 1
        try:
            os.close(read_fd)
            try:
                run.continue_as(config)
                run.advance()
                payload = pickle.dumps((True, _output(run, forked=True, history_built=built)))
                code = 0
            except BaseException as exc:  # report everything, even Ctrl-C
                tb = traceback.format_exc()
                try:
                    payload = pickle.dumps((False, (exc, tb)))
                except Exception:
                    payload = pickle.dumps((False, (ForkError(tb), tb)))
            with os.fdopen(write_fd, "wb") as pipe:
                pipe.write(payload)
        finally:
            os._exit(code)
    os.close(write_fd)
    try:
        with os.fdopen(read_fd, "rb") as pipe:
            data = pipe.read()
        _, status = os.waitpid(pid, 0)
    except BaseException:
        # Interrupted while waiting: don't leave our child running on its own.
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        raise
    if not data:
        raise ForkError(
            f"forked trial (pid {pid}) died without a result: {_describe(status)}; "
            f"config {config!r}"
        )
    ok, value = pickle.loads(data)
    if ok:
        assert isinstance(value, EpisodeOutput)
        return value
    error, tb = value
    error.add_note(f"raised in the forked trial (pid {pid}):\n{tb}")
    raise error


def _describe(status: int) -> str:
    if os.WIFSIGNALED(status):
        return f"killed by signal {os.WTERMSIG(status)}"
    return f"exit code {os.waitstatus_to_exitcode(status)}"
