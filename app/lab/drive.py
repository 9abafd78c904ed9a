"""Driving a paused lab from a script or a test: advance it by sim time and wait until it has.

The lab's own way to tick on command is `StepCommand` (it pauses the lab first); this helper
cuts a stretch of sim time into such commands and waits for the loop to have run them, so a
test or a measurement script (docs/soak/episode_memory.py) is deterministic in sim time
whatever the machine's speed.
"""

from __future__ import annotations

import time

from app.lab.commands import StepCommand
from app.lab.loop import Lab
from controller.assets import CONTROL_DT_S

MAX_TICKS_PER_COMMAND = 20000  # StepCommand's upper bound


def run_paused(lab: Lab, seconds: float, *, timeout_s: float = 120.0, source: str = "api") -> None:
    """Advance the lab's current episode by `seconds` of sim time and wait until it has, or
    until a reset replaced the episode; TimeoutError when the loop does not get there within
    `timeout_s` (per command, and again for the ticks)."""
    n = round(seconds / CONTROL_DT_S)
    session = lab.session
    target = session.ticks + n
    while n > 0:
        chunk = min(n, MAX_TICKS_PER_COMMAND)
        if not lab.submit(StepCommand(chunk), source).wait(timeout_s):
            raise TimeoutError(f"StepCommand({chunk}) not applied within {timeout_s} s")
        n -= chunk
    deadline = time.perf_counter() + timeout_s
    while session.ticks < target and lab.session is session:
        if time.perf_counter() > deadline:
            raise TimeoutError(f"the lab did not tick to {target} within {timeout_s} s")
        time.sleep(0.001)
