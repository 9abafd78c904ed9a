"""What a process holds right now, read from Linux's /proc: resident memory, threads, files.

For the soak benchmark (the server subprocess) and the memory-growth test (this process).
Resident set size is what the issue measured (278 -> 474 MB over 60 resets); threads and
open file descriptors are the first things a leaked stream, socket or file shows up in.
"""

from __future__ import annotations

import os
from typing import NamedTuple


class ProcessSample(NamedTuple):
    """rss_mb: resident set size [MB of 2^20 bytes, as ps and top count]; threads; fds: open
    file descriptors."""

    rss_mb: float
    threads: int
    fds: int


def process_sample(pid: int | None = None) -> ProcessSample:
    """The sample of `pid` (default: this process). Raises OSError if it is gone."""
    base = f"/proc/{pid if pid is not None else 'self'}"
    rss_kb, threads = 0, 0
    with open(f"{base}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                rss_kb = int(line.split()[1])
            elif line.startswith("Threads:"):
                threads = int(line.split()[1])
    fds = len(os.listdir(f"{base}/fd"))
    return ProcessSample(rss_kb / 1024.0, threads, fds)


# What kind of memory a mapping holds, guessed from /proc/PID/smaps (no allocator hooks):
GLIBC_MAIN = "glibc main heap ([heap])"
GLIBC_ARENAS = "glibc thread arenas (64 MiB-aligned heaps)"
MIMALLOC = "mimalloc arenas (rerun's Rust side, pyarrow; 1 GiB reservations)"
PYMALLOC = "1 MiB anonymous (pymalloc arenas: Python objects)"
OTHER_ANON = "other anonymous (large mallocs, thread stacks, MuJoCo, ...)"
FILES = "file-backed (libraries, mapped files)"
MEMORY_KINDS = (GLIBC_MAIN, GLIBC_ARENAS, MIMALLOC, PYMALLOC, OTHER_ANON, FILES)
_ARENA_ALIGN = 64 * 2**20  # glibc's HEAP_MAX_SIZE on 64-bit: thread arenas are aligned to it


def _kind(start: int, size: int, name: str) -> str:
    if name == "[heap]":
        return GLIBC_MAIN
    if name.startswith("/"):
        return FILES
    if name:  # [stack], [vdso], [anon:...]
        return OTHER_ANON
    if size >= 256 * 2**20:
        return MIMALLOC
    if start % _ARENA_ALIGN == 0:
        return GLIBC_ARENAS
    if size == 2**20:
        return PYMALLOC
    return OTHER_ANON


def resident_by_kind(pid: int | None = None) -> dict[str, float]:
    """Resident memory [MB] of `pid` (default: this process) by kind of mapping (the
    MEMORY_KINDS; a guess from each mapping's name, size and alignment, good enough to tell
    which allocator holds a growth). Raises OSError if the process is gone."""
    out = dict.fromkeys(MEMORY_KINDS, 0.0)
    kind = OTHER_ANON
    with open(f"/proc/{pid if pid is not None else 'self'}/smaps") as f:
        for line in f:
            head = line.split(maxsplit=5)
            if not head:
                continue
            if head[0] == "Rss:":
                out[kind] += int(head[1]) / 1024.0
            elif "-" in head[0] and not head[0].endswith(":") and len(head) >= 5:
                lo, hi = (int(v, 16) for v in head[0].split("-"))
                name = head[5].strip() if len(head) > 5 else ""
                kind = _kind(lo, hi - lo, name)
    return out
