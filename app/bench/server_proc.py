"""The `pushlab serve` subprocess both lab benchmarks drive (`--lab`, `--soak`): started in
its own temporary folder with its output in serve.out / serve.err there, and the tail of that
output for an error message."""

from __future__ import annotations

import subprocess
from pathlib import Path


def start_server(cmd: list[str], tmp: Path, env: dict[str, str]) -> subprocess.Popen[bytes]:
    """Run `cmd` (a `pushlab serve` command line) in `tmp`, output to files there."""
    return subprocess.Popen(
        cmd,
        cwd=tmp,
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=(tmp / "serve.out").open("wb"),
        stderr=(tmp / "serve.err").open("wb"),
    )


def log_tail(tmp: Path, n: int) -> str:
    """The last n lines of the server's stdout then stderr."""
    lines: list[str] = []
    for name in ("serve.out", "serve.err"):
        path = tmp / name
        if path.exists():
            lines += path.read_text(errors="replace").splitlines()
    return "\n".join(lines[-n:])
