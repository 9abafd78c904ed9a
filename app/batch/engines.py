"""Where independent episodes run: a local process pool, or a Dask cluster at an address.

Both engines expose the same `map(fn, items, on_result)`: results come back in input order,
and `on_result(index, result)` fires as each one finishes, so the caller can cache and report
progress while slow trials are still running. The sweep never knows which engine it has.

Why Dask (distributed) and not Ray: it is a pure-Python wheel that pip installs here with
small dependencies, a real multi-process cluster starts in-process with `LocalCluster`, and a
remote one is reached with just `tcp://host:port`. Ray brings a large native runtime (raylet,
object store, dashboard) for no benefit to a bag of independent 15 s tasks.

Workers must run one task at a time (one thread each): piqp and pinocchio hold the GIL, so
threads in one worker process would only queue behind each other.

Workers live for the whole sweep on purpose: each keeps the pre-push histories it forks the
sweep's trials from (app/batch/fork_at_push.py), so it must be a POSIX process that may fork.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from typing import Any, Protocol, TypeVar

log = logging.getLogger(__name__)

T = TypeVar("T")
R = TypeVar("R")
ENGINES = ("local", "dask")
MAX_WORKERS = 1024


class EngineError(ValueError):
    """An unknown engine or a bad worker count; the message lists what is allowed."""


class Engine(Protocol):
    name: str
    workers: int

    def map(
        self,
        fn: Callable[[T], R],
        items: Sequence[T],
        on_result: Callable[[int, R], None] | None = None,
    ) -> list[R]: ...

    def close(self) -> None: ...


def _check_workers(workers: int) -> int:
    if not (1 <= workers <= MAX_WORKERS):
        raise EngineError(f"workers={workers} is outside the allowed range [1, {MAX_WORKERS}]")
    return workers


class LocalPoolEngine:
    """A process pool, one worker per core by default; forkserver so no parent state leaks in.

    Each worker process imports pushlab fresh and compiles its own MuJoCo model per history
    or episode.
    """

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = _check_workers(workers if workers is not None else os.cpu_count() or 1)
        method = (
            "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
        )
        self._pool = ProcessPoolExecutor(
            max_workers=self.workers, mp_context=multiprocessing.get_context(method)
        )

    def map(
        self,
        fn: Callable[[T], R],
        items: Sequence[T],
        on_result: Callable[[int, R], None] | None = None,
    ) -> list[R]:
        futures: dict[Future[R], int] = {self._pool.submit(fn, it): i for i, it in enumerate(items)}
        out: list[Any] = [None] * len(items)
        for fut in as_completed(futures):
            i = futures[fut]
            out[i] = fut.result()
            if on_result is not None:
                on_result(i, out[i])
        return out

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskEngine:
    """A Dask cluster: the one at `address`, or a fresh LocalCluster of `workers` processes.

    Workers of a remote cluster need pushlab installed (same version, same model path), run
    on Linux or another POSIX system (trials are forked children of the worker) and should be
    started with `--nthreads 1`.
    """

    name = "dask"

    def __init__(self, address: str | None = None, workers: int | None = None) -> None:
        from distributed import Client, LocalCluster

        self._cluster = None
        if address is None:
            n = _check_workers(workers if workers is not None else os.cpu_count() or 1)
            self._cluster = LocalCluster(
                n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None
            )
            address = self._cluster.scheduler_address
        self._client = Client(address)
        self.address = address
        self.workers = max(1, sum(self._client.nthreads().values()))
        log.info("dask: %s with %d worker threads", address, self.workers)

    def map(
        self,
        fn: Callable[[T], R],
        items: Sequence[T],
        on_result: Callable[[int, R], None] | None = None,
    ) -> list[R]:
        from distributed import as_completed as dask_as_completed

        # pure=False: the sweep already removed duplicates; don't let Dask merge or reuse keys.
        futures = self._client.map(fn, list(items), pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        out: list[Any] = [None] * len(items)
        for fut, result in dask_as_completed(futures, with_results=True):
            i = index[fut.key]
            out[i] = result
            if on_result is not None:
                on_result(i, result)
        return out

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_engine(name: str, *, address: str | None = None, workers: int | None = None) -> Engine:
    """The engine by name; `--address` implies Dask (a local pool has no address)."""
    if name not in ENGINES:
        raise EngineError(f"engine={name!r} is unknown; valid engines: {', '.join(ENGINES)}")
    if name == "local":
        if address is not None:
            raise EngineError(f"address={address!r} needs engine 'dask'; 'local' has no address")
        return LocalPoolEngine(workers)
    return DaskEngine(address, workers)
