"""Helpers for tests that drive a real `Lab` command by command."""

from __future__ import annotations

import dataclasses
from typing import Any

from app.lab import LabConfig

# Command rate limits a lab may have (LabConfig.max_*_per_s): tests that step a paused lab
# tick by tick send hundreds of commands a second, which is a test harness, not a user.
_RATE_FIELDS = ("max_commands_per_s", "max_pushes_per_s", "max_resets_per_s")


def unlimited(**config: Any) -> LabConfig:
    """A LabConfig with `config`, and no command rate limit if this lab has any."""
    fields = {f.name for f in dataclasses.fields(LabConfig)}
    for name in _RATE_FIELDS:
        if name in fields:
            config.setdefault(name, 1e6)
    return LabConfig(**config)
