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
