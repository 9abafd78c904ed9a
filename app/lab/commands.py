"""The live lab's commands: small frozen requests built in any thread, applied by the loop.

viser callbacks and HTTP handlers only *build and submit* these (`Lab.submit`); each one
validates itself where it is built, naming the bad value and its range, and the loop thread
applies it between ticks (app/lab/loop.py). A `Ticket` carries a command's fate back to the
thread that submitted it. The ranges and rate kinds the API and the UI show live here too,
beside the commands they bound.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from dataclasses import dataclass
from typing import Any, Literal

from app.core.overrides import parse_overrides
from app.core.pushes import DEFAULT_PUSH_BODY, PAPER_PUSH_DURATION_S, Push, PushError
from app.core.session import T_DSP_RANGE_S, SessionConfig
from app.lab.config import LabConfig
from controller.footsteps import StepLimits
from controller.methods import method_names

SPEED_MIN, SPEED_MAX = 0.125, 1.0


class LabError(ValueError):
    """A refused lab command; the message names the value and what is allowed."""


class NotFound(LabError):
    """A command about something that does not exist (a push id not in this episode): 404."""


class RateLimited(LabError):
    """A command beyond the lab's documented rate (LabConfig.max_*_per_s) or with the queue
    full: try again after `retry_after_s` (HTTP 429 with Retry-After)."""

    def __init__(self, message: str, retry_after_s: float) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s


# --- commands (frozen: built in any thread, applied in the loop thread) -----------------------
@dataclass(frozen=True)
class CompareWith:
    """The other controller of a what-if or a replay, relative to the live one: `method`
    (None: the live method), `dsp_scaler` (None: as live; `flip_dsp_scaler` inverts it),
    `overrides` ("section.field=value" texts as `--set` takes them; None: the live ones, []:
    none). `text` parses the short forms the UI and `POST /api/push` take: a method name,
    "dsp-flipped", or either with "+" and overrides ("krause+stepping.w_step=300")."""

    method: str | None = None
    dsp_scaler: bool | None = None
    flip_dsp_scaler: bool = False
    overrides: tuple[str, ...] | None = None

    @staticmethod
    def text(value: str) -> CompareWith:
        head, *sets = [part.strip() for part in str(value).split("+")]
        overrides = tuple(sets) if sets else None
        if head in ("dsp-flipped", "flip-dsp"):
            return CompareWith(flip_dsp_scaler=True, overrides=overrides)
        if head in ("", "same"):
            return CompareWith(overrides=overrides)
        return CompareWith(method=head, overrides=overrides)

    def validate(self) -> None:
        if self.method is not None and self.method not in method_names():
            raise LabError(
                f"compare_with method={self.method!r} is unknown; valid methods: "
                f"{', '.join(method_names())} (or 'dsp-flipped')"
            )
        if self.flip_dsp_scaler and self.dsp_scaler is not None:
            raise LabError("compare_with: give dsp_scaler or flip_dsp_scaler, not both")
        if self.overrides is not None:
            try:
                SessionConfig(overrides=parse_overrides(self.overrides))
            except ValueError as e:
                raise LabError(f"compare_with overrides: {e}") from None

    def variant(self, base: SessionConfig) -> SessionConfig:
        """`base` (the live episode's config) with this controller; validated."""
        dsp = base.dsp_scaler if self.dsp_scaler is None else self.dsp_scaler
        if self.flip_dsp_scaler:
            dsp = not base.dsp_scaler
        overrides = base.overrides if self.overrides is None else parse_overrides(self.overrides)
        return dataclasses.replace(
            base,
            method=self.method or base.method,
            dsp_scaler=dsp,
            overrides=overrides,
        )


def variant_label(config: SessionConfig, live: SessionConfig | None = None) -> str:
    """How the UI names a controller setting: 'krause', 'proposed + DSP scaler', '... w_f=…';
    'proposed, DSP scaler off' where the live one has it on."""
    text = config.method + (" + DSP scaler" if config.dsp_scaler else "")
    if live is not None and live.dsp_scaler and not config.dsp_scaler:
        text += ", DSP scaler off"
    if config.overrides:
        text += " " + " ".join(f"{k}={v}" for k, v in config.overrides)
    return text


@dataclass(frozen=True)
class ReplayCommand:
    """Run push `push_id` of this episode again from its pre-push state with `compare_with`'s
    controller, and optionally another force, direction or duration (same start): a ghost
    beside the live robot, which it never touches."""

    push_id: int
    compare_with: CompareWith = CompareWith()
    force_n: float | None = None
    direction_deg: float | None = None
    duration_s: float | None = None

    def validate(self) -> None:
        if not isinstance(self.push_id, int) or isinstance(self.push_id, bool):
            raise LabError(f"push_id={self.push_id!r} is not a push id (an integer)")
        self.compare_with.validate()
        Push(
            self.force_n if self.force_n is not None else 0.0,
            self.direction_deg if self.direction_deg is not None else 0.0,
            0.0,
            self.duration_s if self.duration_s is not None else PAPER_PUSH_DURATION_S,
        )


@dataclass(frozen=True)
class CompareCommand:
    """The UI's "compare with" choice (None: no what-if): the lab keeps that controller's
    history of the episode warm in the worker, so a push's ghost starts at once."""

    compare_with: CompareWith | None = None

    def validate(self) -> None:
        if self.compare_with is not None:
            self.compare_with.validate()


@dataclass(frozen=True)
class PaperCommand:
    """Paper mode: a new episode that runs the paper's Fig. 3(a) or 4(a) as `pushlab run
    --scenario paper-fig3a|paper-fig4a` does (the proposed method; 4(a) with the DSP scaler),
    with a ghost of `compare_with` (default: 3(a) none, 4(a) the DSP scaler off)."""

    figure: Literal["3a", "4a"] = "3a"
    compare_with: CompareWith | None = None

    def validate(self) -> None:
        if self.figure not in PAPER_FIGURES:
            raise LabError(f"figure={self.figure!r} is unknown; allowed: 3a, 4a")
        if self.compare_with is not None:
            self.compare_with.validate()


PAPER_FIGURES = {"3a": "paper-fig3a", "4a": "paper-fig4a"}


@dataclass(frozen=True)
class PushCommand:
    """A push (on the pelvis at its CoM by default: the paper's). timing 'now' starts it at
    the next tick; 'ssp' starts it when `remaining_fraction` of the next single support (the
    current one if still ahead) is left. `body`, `point_m`, `profile` as `Push` takes them;
    profile 'impulse' takes `delta_v_mps` instead of a force and duration."""

    force_n: float
    direction_deg: float
    duration_s: float = PAPER_PUSH_DURATION_S
    timing: Literal["now", "ssp"] = "now"
    remaining_fraction: float = 0.7
    compare_with: CompareWith | None = None  # a what-if: the same push on this controller too
    body: str = DEFAULT_PUSH_BODY
    point_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    profile: str = "constant"
    delta_v_mps: float | None = None
    # Back to back: start when the episode's newest push ends if that is still ahead, else
    # now (a held drag's slices, app/lab/drag_push.py); timing 'now' only.
    chain: bool = False

    def push(self, start_s: float) -> Push:
        """The push this command asks for, starting at `start_s` (raises PushError)."""
        if self.profile == "impulse":
            if self.delta_v_mps is None:
                raise PushError("profile='impulse' needs delta_v_mps [m/s] (not force_n)")
            return Push.from_delta_v(
                self.delta_v_mps, self.direction_deg, start_s, self.body, self.point_m
            )
        if self.delta_v_mps is not None:
            raise PushError(
                f"delta_v_mps={self.delta_v_mps} needs profile='impulse', not {self.profile!r}"
            )
        return Push(
            self.force_n,
            self.direction_deg,
            start_s,
            self.duration_s,
            self.body,
            self.point_m,
            self.profile,
        )

    def validate(self) -> None:
        self.push(0.0)  # raises PushError
        if self.chain and self.timing != "now":
            raise LabError(f"chain=True with timing={self.timing!r}; allowed: timing 'now'")
        if self.compare_with is not None:
            self.compare_with.validate()
        if self.timing not in ("now", "ssp"):
            raise LabError(f"timing={self.timing!r} is unknown; allowed: 'now', 'ssp'")
        f = float(self.remaining_fraction)
        if not (math.isfinite(f) and 0.0 < f <= 1.0):
            raise LabError(f"remaining_fraction={f} is outside the allowed range (0, 1]")


@dataclass(frozen=True)
class ConfigCommand:
    """Change method / DSP scaler / nominal DSP time / controller overrides. They define an
    episode, so they take effect with a new Session: `apply='now'` restarts with a fresh robot
    standing (then it walks again), `apply='reset'` waits for the next reset (button, API or
    after a fall). `overrides`: "section.field=value" texts, as `--set` takes them
    (app/core/overrides.py); they replace the lab's overrides as a whole ([] clears them)."""

    method: str | None = None
    dsp_scaler: bool | None = None
    t_dsp_s: float | None = None
    apply: Literal["now", "reset"] = "now"
    overrides: tuple[str, ...] | None = None

    def parsed_overrides(self) -> tuple[tuple[str, Any], ...]:
        """The overrides as typed (key, value) pairs; LabError naming a bad one."""
        try:
            parsed = parse_overrides(self.overrides or ())
            SessionConfig(overrides=parsed)  # an override that cannot apply is refused here
        except ValueError as e:
            raise LabError(str(e)) from None
        return parsed

    def validate(self) -> None:
        if self.method is not None and self.method not in method_names():
            raise LabError(
                f"method={self.method!r} is unknown; valid methods: {', '.join(method_names())}"
            )
        if self.t_dsp_s is not None:
            lo, hi = T_DSP_RANGE_S
            t = float(self.t_dsp_s)
            if not (math.isfinite(t) and lo <= t <= hi):
                raise LabError(f"t_dsp_s={t} is outside the allowed range [{lo}, {hi}] s")
        if self.apply not in ("now", "reset"):
            raise LabError(f"apply={self.apply!r} is unknown; allowed: 'now', 'reset'")
        self.parsed_overrides()


@dataclass(frozen=True)
class WalkCommand:
    """mode 'in_place' (zero velocity), 'velocity' (vx [m/s], vy [m/s], yaw rate [rad/s]) or
    'stop' (feet together, stand). Applied live through the velocity planner; walking again
    after a stop needs a new episode, which the lab starts by itself."""

    mode: Literal["in_place", "velocity", "stop"] = "in_place"
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    yaw_rate_radps: float = 0.0

    def validate(self) -> None:
        if self.mode not in ("in_place", "velocity", "stop"):
            raise LabError(f"mode={self.mode!r} is unknown; allowed: in_place, velocity, stop")
        try:
            StepLimits().check(self.vx_mps, self.vy_mps, self.yaw_rate_radps)
        except ValueError as exc:
            raise LabError(str(exc)) from None


@dataclass(frozen=True)
class ResetCommand:
    reason: str = "reset requested"


@dataclass(frozen=True)
class PlayCommand:
    playing: bool


@dataclass(frozen=True)
class StepCommand:
    """Advance this many control ticks (pauses first)."""

    ticks: int = 20

    def validate(self) -> None:
        if not (isinstance(self.ticks, int) and 1 <= self.ticks <= 20000):
            raise LabError(f"ticks={self.ticks!r} is outside the allowed range [1, 20000]")


@dataclass(frozen=True)
class SpeedCommand:
    speed: float

    def validate(self) -> None:
        s = float(self.speed)
        if not (math.isfinite(s) and SPEED_MIN <= s <= SPEED_MAX):
            raise LabError(f"speed={s} is outside the allowed range [{SPEED_MIN}, {SPEED_MAX}]")


Command = (
    PushCommand
    | ConfigCommand
    | WalkCommand
    | ResetCommand
    | PlayCommand
    | StepCommand
    | SpeedCommand
    | ReplayCommand
    | CompareCommand
    | PaperCommand
)


class Ticket:
    """The fate of one submitted command: `wait()` until the loop applied or refused it."""

    def __init__(self, command: Command) -> None:
        self.command = command
        self.submitted_wall_s = time.perf_counter()
        self.error: str | None = None
        self.error_kind: type[Exception] | None = None  # the refusal's class (NotFound: 404)
        self.result: dict[str, Any] = {}
        self._done = threading.Event()

    def finish(self, error: str | None = None, **result: Any) -> None:
        self.error = error
        self.result = result
        self._done.set()

    def wait(self, timeout_s: float = 2.0) -> bool:
        return self._done.wait(timeout_s)


# Rate-limit kinds: what they cover (for messages) and the LabConfig field of their rate.
RATE_KINDS = {
    "push": ("pushes", "max_pushes_per_s"),
    "reset": ("resets and controller switches", "max_resets_per_s"),
    "command": ("other commands", "max_commands_per_s"),
}


def rate_kind(command: Command) -> str:
    """Which rate limit a command counts against (a key of RATE_KINDS)."""
    if isinstance(command, PushCommand | ReplayCommand):
        return "push"
    if isinstance(command, ResetCommand | PaperCommand) or (
        isinstance(command, ConfigCommand) and command.apply == "now"
    ):
        return "reset"
    return "command"


def rate_message(kind: str, cfg: LabConfig, wait_s: float) -> str:
    """The refusal of a command over its rate: the rate, where it is set, when to retry."""
    what, field_name = RATE_KINDS[kind]
    rate = getattr(cfg, field_name)
    return (
        f"too many {what}: at most {rate:g} per second (LabConfig.{field_name}); "
        f"try again in {wait_s:.2f} s"
    )
