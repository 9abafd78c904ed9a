"""Pushes on the pelvis: the paper's disturbance, validated before it can reach the simulation."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# A push beyond these is not a disturbance experiment any more (the paper's largest impulses
# are ~100 N s); refusing it keeps a typo from launching the robot across the room.
MAX_FORCE_N = 2000.0
MAX_DURATION_S = 2.0
MAX_START_S = 1.0e6
# The paper's pushes last 0.2 s (its Fig. 3/4 and disturbance polygons): the default push.
PAPER_PUSH_DURATION_S = 0.2


class PushError(ValueError):
    """A push outside the allowed ranges; the message names the value and the range."""


def _check(name: str, value: float, lo: float, hi: float, lo_open: bool = False) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError) as exc:
        raise PushError(f"{name}={value!r} is not a number") from exc
    if not math.isfinite(value):
        raise PushError(f"{name}={value} is not finite; allowed range {_range(lo, hi, lo_open)}")
    if value < lo or value > hi or (lo_open and value == lo):
        raise PushError(f"{name}={value} is outside the allowed range {_range(lo, hi, lo_open)}")
    return value


def _range(lo: float, hi: float, lo_open: bool) -> str:
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"


def push_direction_xy(direction_deg: float) -> np.ndarray:
    """The paper's convention: a push toward θ acts along (sin θ, −cos θ) in world xy, so
    θ = 90° pushes toward +x (from behind), θ = 270° toward −x, θ = 0° toward −y (from the
    robot's left). Every push, polygon vertex and drawn arrow takes its direction here."""
    theta = math.radians(direction_deg)
    return np.array([math.sin(theta), -math.cos(theta)])


@dataclass(frozen=True)
class Push:
    """A constant force on the pelvis, at its CoM, in the world frame.

    Direction follows the paper (`push_direction_xy`): force = F (sin θ, −cos θ, 0).
    """

    force_n: float
    direction_deg: float
    start_s: float
    duration_s: float = PAPER_PUSH_DURATION_S

    def __post_init__(self) -> None:
        object.__setattr__(self, "force_n", _check("force_n", self.force_n, 0.0, MAX_FORCE_N))
        object.__setattr__(
            self, "direction_deg", _check("direction_deg", self.direction_deg, -360.0, 720.0)
        )
        object.__setattr__(self, "start_s", _check("start_s", self.start_s, 0.0, MAX_START_S))
        object.__setattr__(
            self,
            "duration_s",
            _check("duration_s", self.duration_s, 0.0, MAX_DURATION_S, lo_open=True),
        )

    @property
    def impulse_ns(self) -> float:
        return self.force_n * self.duration_s

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    def force_vector(self) -> np.ndarray:
        """World-frame force [N] (3,)."""
        x, y = push_direction_xy(self.direction_deg)
        return self.force_n * np.array([x, y, 0.0])

    def active(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.end_s

    def to_dict(self) -> dict[str, float]:
        return {
            "force_n": self.force_n,
            "direction_deg": self.direction_deg,
            "start_s": self.start_s,
            "duration_s": self.duration_s,
            "impulse_ns": self.impulse_ns,
        }
