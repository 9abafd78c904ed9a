"""A token bucket: how many commands of one kind the lab accepts per second.

Why: every command is applied by the one simulation thread between ticks, and some are not
cheap — a reset builds a new MuJoCo model and controller (~0.1 s of that thread), a push adds
to the forces summed every tick. A script firing hundreds of requests per second would
otherwise take the loop away from real time. A bucket lets a burst through (a user clicking
fast, a script sending a short batch) and then holds the sustained rate; beyond it the
caller gets a clear refusal with how long to wait (HTTP 429 + Retry-After in app/lab/api.py).
"""

from __future__ import annotations

import threading
import time


class TokenBucket:
    """`rate_per_s` tokens per second, at most `burst` saved up. Thread-safe.

    `take()` spends one token and returns 0.0, or spends nothing and returns the seconds
    until a token is available. Wall time is CLOCK_MONOTONIC (time.monotonic)."""

    def __init__(self, rate_per_s: float, burst: float) -> None:
        if not (rate_per_s > 0.0 and burst >= 1.0):
            raise ValueError(
                f"rate_per_s={rate_per_s} must be > 0 and burst={burst} must be >= 1 "
                "(at least one command at a time)"
            )
        self.rate_per_s = float(rate_per_s)
        self.burst = float(burst)
        self._tokens = float(burst)
        self._last_s = time.monotonic()
        self._lock = threading.Lock()

    def wait_s(self) -> float:
        """Seconds until a token is available (0.0: one is), spending nothing."""
        with self._lock:
            tokens = min(
                self.burst, self._tokens + (time.monotonic() - self._last_s) * self.rate_per_s
            )
            return 0.0 if tokens >= 1.0 else (1.0 - tokens) / self.rate_per_s

    def take(self) -> float:
        with self._lock:
            now = time.monotonic()
            self._tokens = min(self.burst, self._tokens + (now - self._last_s) * self.rate_per_s)
            self._last_s = now
            if self._tokens >= 1.0:
                self._tokens -= 1.0
                return 0.0
            return (1.0 - self._tokens) / self.rate_per_s
