"""glibc's allocator, tuned for a server that runs for days: fewer arenas, free pages returned.

Why: the lab process has a dozen threads that come and go (the simulation loop, viser,
uvicorn's worker threads — up to 40 in a request flood —, two rerun threads per open
recording), and glibc gives threads their own arenas (up to 8 per core). Each episode frees
a MuJoCo model, a pinocchio model and a rerun stream's buffers into whichever arena they
came from, fragmented, so freed memory was kept and the RSS crept up with every episode
while nothing was live. Measured with `pushlab bench --soak`'s scripted user against the lab
in one process, 32 episodes after the warm-up: +0.7 MB per episode with glibc's defaults,
+0.2 MB with at most 2 arenas (and a 26 MB lower start). Both are no-ops off glibc.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging

log = logging.getLogger(__name__)

M_ARENA_MAX = -8  # mallopt parameter (malloc.h)


def _libc() -> ctypes.CDLL | None:
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    except OSError:
        return None


def limit_arenas(n: int = 2) -> bool:
    """At most `n` malloc arenas from now on (call before starting threads); True if set."""
    libc = _libc()
    try:
        return libc is not None and bool(libc.mallopt(M_ARENA_MAX, n))
    except AttributeError:  # not glibc
        return False


def trim() -> None:
    """Return glibc's free heap pages to the OS (malloc_trim(0)), in every arena.

    At each reset: without it the RSS crept up ~0.17 MB per episode (80 episodes: 290 ->
    303 MB) with nothing live; with it, 280-283 MB."""
    libc = _libc()
    try:
        if libc is not None:
            libc.malloc_trim(0)
    except AttributeError:  # not glibc: nothing to trim
        pass
