"""Pushes on the robot: the paper's disturbance (a constant force at the pelvis CoM) and the
field's other forms (another body, a point off its CoM, a half-sine, an impulse given as Δv),
validated before they can reach the simulation."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.core.robot_bodies import canonical_body, robot_mass_kg

# A push beyond these is not a disturbance experiment any more (the paper's largest impulses
# are ~100 N s); refusing it keeps a typo from launching the robot across the room.
MAX_FORCE_N = 2000.0
MAX_DURATION_S = 2.0
MAX_START_S = 1.0e6
# The paper's pushes last 0.2 s (its Fig. 3/4 and disturbance polygons): the default push.
PAPER_PUSH_DURATION_S = 0.2
# The paper's push lands on the pelvis, at its centre of mass.
DEFAULT_PUSH_BODY = "pelvis"
# How the force runs in time. constant: F for the whole duration (the paper's). half-sine:
# F sin(π (t − start) / T), F the peak, an impactor's pulse; impulse (2/π) F T. impulse: a
# velocity change Δv of the whole robot, given in m/s, delivered as the constant force
# mass · Δv / IMPULSE_DURATION_S for IMPULSE_DURATION_S (IHMC's walking push tests give
# pushes this way: magnitude = Δv / 0.05 s · total mass, AvatarQuickPushRecoveryWalkingTest).
PUSH_PROFILES = ("constant", "half-sine", "impulse")
IMPULSE_DURATION_S = 0.05
# A point further than this from the body's CoM is not on the body (TOCABI's largest link is
# ~0.4 m across).
MAX_POINT_OFFSET_M = 0.5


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


def direction_deg_of_xy(x: float, y: float) -> float:
    """The paper's θ [deg, in [0, 360)] of a horizontal world direction (x, y): the inverse
    of `push_direction_xy` (a drag in the lab gives a direction, the push log wants θ)."""
    if not (math.isfinite(x) and math.isfinite(y)) or (x == 0.0 and y == 0.0):
        raise PushError(f"direction ({x}, {y}) has no angle; allowed: a non-zero finite vector")
    return math.degrees(math.atan2(x, -y)) % 360.0


def max_delta_v_mps() -> float:
    """The largest Δv an impulse push may give: MAX_FORCE_N over IMPULSE_DURATION_S [m/s]."""
    return MAX_FORCE_N * IMPULSE_DURATION_S / robot_mass_kg()


def _point(value: object) -> tuple[float, float, float]:
    try:
        xyz = tuple(float(v) for v in value)  # type: ignore[attr-defined]
    except (TypeError, ValueError) as exc:
        raise PushError(f"point_m={value!r} is not three numbers (x, y, z) [m]") from exc
    if len(xyz) != 3:
        raise PushError(f"point_m={value!r} has {len(xyz)} values; allowed: three (x, y, z) [m]")
    for axis, v in zip("xyz", xyz, strict=True):
        if not math.isfinite(v) or abs(v) > MAX_POINT_OFFSET_M:
            raise PushError(
                f"point_m {axis}={v} is outside the allowed range "
                f"[{-MAX_POINT_OFFSET_M:g}, {MAX_POINT_OFFSET_M:g}] m (offset from the body's CoM)"
            )
    return (xyz[0], xyz[1], xyz[2])


@dataclass(frozen=True)
class Push:
    """A force on one body of the robot, in the world frame.

    Direction follows the paper (`push_direction_xy`): force = F (sin θ, −cos θ, 0). It acts
    on `body` (the pelvis by default; "chest" is the torso) at `point_m`: an offset from the
    body's centre of mass in the body's frame axes [m], so (0, 0, 0), the default, is its CoM
    (the paper's push) and any other point adds the torque (point − CoM) × force. `profile`
    is how it runs in time (PUSH_PROFILES); an impulse push is built from its Δv by
    `Push.from_delta_v`.
    """

    force_n: float
    direction_deg: float
    start_s: float
    duration_s: float = PAPER_PUSH_DURATION_S
    body: str = DEFAULT_PUSH_BODY
    point_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    profile: str = "constant"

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
        try:
            object.__setattr__(self, "body", canonical_body(self.body))
        except ValueError as exc:
            raise PushError(str(exc)) from None
        object.__setattr__(self, "point_m", _point(self.point_m))
        if self.profile not in PUSH_PROFILES:
            raise PushError(
                f"profile={self.profile!r} is unknown; allowed: {', '.join(PUSH_PROFILES)}"
            )
        if self.profile == "impulse" and self.duration_s != IMPULSE_DURATION_S:
            raise PushError(
                f"duration_s={self.duration_s} with profile='impulse'; an impulse push lasts "
                f"{IMPULSE_DURATION_S:g} s (give it as Δv: Push.from_delta_v)"
            )

    @staticmethod
    def from_delta_v(
        delta_v_mps: float,
        direction_deg: float,
        start_s: float,
        body: str = DEFAULT_PUSH_BODY,
        point_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> Push:
        """An impulse push that changes the whole robot's velocity by `delta_v_mps` [m/s]:
        mass · Δv of momentum, as the force mass · Δv / IMPULSE_DURATION_S."""
        dv = _check("delta_v_mps", delta_v_mps, 0.0, max_delta_v_mps())
        force = robot_mass_kg() * dv / IMPULSE_DURATION_S
        return Push(
            min(force, MAX_FORCE_N),
            direction_deg,
            start_s,
            IMPULSE_DURATION_S,
            body,
            point_m,
            "impulse",
        )

    @property
    def impulse_ns(self) -> float:
        """∫ F dt [N s] (the half-sine's is 2/π of its peak's box)."""
        if self.profile == "half-sine":
            return 2.0 / math.pi * self.force_n * self.duration_s
        return self.force_n * self.duration_s

    @property
    def delta_v_mps(self) -> float:
        """The velocity change of the whole robot's CoM the push alone gives [m/s]."""
        return self.impulse_ns / robot_mass_kg()

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    @property
    def at_com(self) -> bool:
        return self.point_m == (0.0, 0.0, 0.0)

    @property
    def varies(self) -> bool:
        """True when the force on the body changes while the push acts (a half-sine, or a
        point off the CoM whose lever arm turns with the body): rewritten every tick."""
        return self.profile == "half-sine" or not self.at_com

    def force_vector(self) -> np.ndarray:
        """World-frame force [N] (3,) of the constant profiles; the half-sine's peak."""
        x, y = push_direction_xy(self.direction_deg)
        return self.force_n * np.array([x, y, 0.0])

    def force_at(self, t_s: float) -> np.ndarray:
        """World-frame force [N] (3,) at `t_s` (zero outside the push)."""
        if not self.active(t_s):
            return np.zeros(3)
        if self.profile == "half-sine":
            return math.sin(math.pi * (t_s - self.start_s) / self.duration_s) * self.force_vector()
        return self.force_vector()

    def active(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.end_s

    def describe(self) -> str:
        """One line for event logs: force, direction, duration, impulse, Δv, where, profile."""
        where = self.body + (
            "" if self.at_com else " at (" + ", ".join(f"{v:+.3f}" for v in self.point_m) + ") m"
        )
        return (
            f"{self.force_n:g} N {self.profile} at {self.direction_deg:g} deg for "
            f"{self.duration_s:g} s on {where} ({self.impulse_ns:.4g} N s, "
            f"Δv {self.delta_v_mps:.3f} m/s)"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "force_n": self.force_n,
            "direction_deg": self.direction_deg,
            "start_s": self.start_s,
            "duration_s": self.duration_s,
            "impulse_ns": self.impulse_ns,
            "delta_v_mps": self.delta_v_mps,
            "body": self.body,
            "point_m": list(self.point_m),
            "profile": self.profile,
        }


@dataclass(frozen=True)
class PushForm:
    """Where a push lands and how it runs in time, apart from its size, direction and timing:
    what a batch of pushes (a sweep, a compare) shares. The default is the paper's push."""

    body: str = DEFAULT_PUSH_BODY
    point_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    profile: str = "constant"

    def __post_init__(self) -> None:
        p = Push(0.0, 0.0, 0.0, self.duration_s(PAPER_PUSH_DURATION_S), *self.fields())
        object.__setattr__(self, "body", p.body)
        object.__setattr__(self, "point_m", p.point_m)

    def fields(self) -> tuple[str, tuple[float, float, float], str]:
        return self.body, self.point_m, self.profile

    @property
    def is_paper(self) -> bool:
        return self == PushForm()

    def duration_s(self, default_s: float) -> float:
        """The push's duration: an impulse push always lasts IMPULSE_DURATION_S."""
        return IMPULSE_DURATION_S if self.profile == "impulse" else default_s

    @property
    def impulse_per_ns(self) -> float:
        """Impulse [N s] per N of force per s of duration: 2/π for a half-sine, else 1."""
        return 2.0 / math.pi if self.profile == "half-sine" else 1.0

    def push(self, force_n: float, direction_deg: float, start_s: float, duration_s: float) -> Push:
        return Push(force_n, direction_deg, start_s, self.duration_s(duration_s), *self.fields())

    def label(self) -> str:
        where = self.body
        if self.point_m != (0.0, 0.0, 0.0):
            where += " at (" + ", ".join(f"{v:g}" for v in self.point_m) + ") m from its CoM"
        return f"{self.profile} push on the {where}"

    def to_dict(self) -> dict[str, Any]:
        return {"body": self.body, "point_m": list(self.point_m), "profile": self.profile}
