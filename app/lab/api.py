"""REST API of the live lab (FastAPI): state out, commands in, recordings, and static/.

Handlers, like viser callbacks, only validate and *submit* commands to the `Lab`; the loop
thread applies them between ticks. Inputs are pydantic models with ranges, so a bad value is a
422 naming the field before it gets anywhere near the simulation. Recordings are served by
name from the lab's own folder only: anything that is not one of our .rrd files is a 404.
Commands beyond the lab's rates (LabConfig: 20 pushes/s, 2 resets or controller switches/s,
50 other commands/s, each with a one-second burst) are a 429 with Retry-After; refused pushes
and resets are answered after 0.1 s, so a client that keeps hammering slows itself down
instead of the simulation. OpenAPI docs at /docs.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO, Literal

from fastapi import FastAPI, HTTPException, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, StreamingResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field, StrictBool, field_validator

from app.core.overrides import SECTIONS, settable_fields
from app.core.pushes import (
    DEFAULT_PUSH_BODY,
    IMPULSE_DURATION_S,
    MAX_DURATION_S,
    MAX_FORCE_N,
    MAX_POINT_OFFSET_M,
    PUSH_PROFILES,
    PushError,
    max_delta_v_mps,
)
from app.core.robot_bodies import BODY_ALIASES, robot_body_names, robot_mass_kg
from app.core.session import T_DSP_RANGE_S
from app.lab.assets import STATIC_DIR
from app.lab.commands import (
    SPEED_MAX,
    SPEED_MIN,
    CompareCommand,
    CompareWith,
    ConfigCommand,
    LabError,
    NotFound,
    PaperCommand,
    PlayCommand,
    PushCommand,
    RateLimited,
    ReplayCommand,
    ResetCommand,
    SpeedCommand,
    Ticket,
    WalkCommand,
    rate_message,
)
from app.lab.loop import Lab
from controller.footsteps import StepLimits
from controller.methods import method_names

log = logging.getLogger(__name__)

_LIM = StepLimits()
# A command refused for its rate is answered after this long (an asyncio sleep: no CPU).
# Why: a client that ignores Retry-After and sends again at once would otherwise get as many
# refusals as this process can produce, and producing them takes the simulation's GIL time:
# 4 connections flooding pushes got 2000 refusals/s and the lab's real-time factor fell to
# 0.57-0.67; with 0.1 s, 40 connections get ~480 answers/s and it stays 0.99-1.00.
REFUSAL_DELAY_S = 0.1
# Routes refused early (before FastAPI) while their rate bucket is empty.
EARLY_REFUSAL_ROUTES = {("POST", "/api/push"): "push", ("POST", "/api/reset"): "reset"}


class CompareWithRequest(BaseModel):
    """The other controller of a what-if or replay, relative to the live one (fields left
    out: as live)."""

    model_config = ConfigDict(extra="forbid")

    method: str | None = Field(None, description="one of GET /api/config 'methods'")
    dsp_scaler: StrictBool | None = None
    flip_dsp_scaler: StrictBool = Field(False, description="the live DSP scaler setting, inverted")
    overrides: list[str] | None = Field(
        None, description='`--set` texts, e.g. ["cp_mpc.w_f=0.001"]; [] none; left out: as live'
    )

    def command(self) -> CompareWith:
        overrides = None if self.overrides is None else tuple(self.overrides)
        return CompareWith(self.method, self.dsp_scaler, self.flip_dsp_scaler, overrides)


CompareField = Field(
    None,
    description="a what-if: the same push on another controller too, in a second process — "
    "a method name, 'dsp-flipped', either with '+section.field=value' overrides, or an object; "
    "'none': no what-if",
)


def _compare(value: str | CompareWithRequest | None) -> CompareWith | None:
    if value is None or value == "none":
        return None
    cw = CompareWith.text(value) if isinstance(value, str) else value.command()
    try:
        cw.validate()
    except LabError as exc:
        raise HTTPException(status_code=422, detail=str(exc)) from exc
    return cw


class PushRequest(BaseModel):
    """A push, on the pelvis at its CoM unless `body`/`point_m` say otherwise; direction θ as
    in the paper: force = F (sin θ, −cos θ, 0). profile 'impulse' takes `delta_v_mps`
    (mass × Δv over 0.05 s) instead of `force_n` and `duration_s`."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    force_n: float | None = Field(
        None, ge=0.0, le=MAX_FORCE_N, description="force [N] (a half-sine's peak)"
    )
    delta_v_mps: float | None = Field(
        None, description="profile 'impulse': velocity change Δv = impulse / mass [m/s]"
    )
    body: str = Field(
        DEFAULT_PUSH_BODY, description="any body of the robot's model; 'chest' is the torso"
    )
    point_m: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="offset from the body's CoM in the body's frame [m]"
    )
    profile: str = Field("constant", description="constant | half-sine | impulse")
    direction_deg: float = Field(
        90.0, ge=-360.0, le=720.0, description="θ [deg]; 90 pushes toward +x, 270 toward −x"
    )
    duration_s: float = Field(0.2, gt=0.0, le=MAX_DURATION_S, description="duration [s]")
    timing: Literal["now", "ssp"] = Field(
        "now", description="'now', or 'ssp': when remaining_fraction of the next SSP is left"
    )
    remaining_fraction: float = Field(0.7, gt=0.0, le=1.0, description="for timing='ssp'")
    compare_with: str | CompareWithRequest | None = CompareField


class ReplayRequest(BaseModel):
    """Push {id} again from its pre-push state: another controller, and optionally another
    force, direction or duration (the same start)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    compare_with: str | CompareWithRequest | None = CompareField
    force_n: float | None = Field(None, ge=0.0, le=MAX_FORCE_N)
    direction_deg: float | None = Field(None, ge=-360.0, le=720.0)
    duration_s: float | None = Field(None, gt=0.0, le=MAX_DURATION_S)


class PaperRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    figure: Literal["3a", "4a"] = "3a"
    compare_with: str | CompareWithRequest | None = CompareField


class WalkingRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    mode: Literal["in_place", "velocity", "stop"] = "in_place"
    vx_mps: float = Field(0.0, ge=_LIM.min_vx_mps, le=_LIM.max_vx_mps)
    vy_mps: float = Field(0.0, ge=-_LIM.max_vy_mps, le=_LIM.max_vy_mps)
    yaw_rate_radps: float = Field(0.0, ge=-_LIM.max_yaw_rate_radps, le=_LIM.max_yaw_rate_radps)


class ConfigRequest(BaseModel):
    """Fields left out are unchanged. method / dsp_scaler / t_dsp_s define an episode:
    apply='now' restarts with a fresh robot, apply='reset' waits for the next reset."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    method: str | None = Field(None, description="one of GET /api/config 'methods'")
    dsp_scaler: StrictBool | None = None
    t_dsp_s: float | None = Field(None, ge=T_DSP_RANGE_S[0], le=T_DSP_RANGE_S[1])
    apply: Literal["now", "reset"] = "now"
    overrides: list[str] | None = Field(
        None,
        description='controller settings as `--set` takes them, e.g. ["cp_mpc.w_f=0.001"]; '
        "they replace the current ones as a whole ([] clears them); see GET /api/config",
    )
    walking: WalkingRequest | None = None
    compare_with: str | CompareWithRequest | None = Field(
        None,
        description="the UI's 'compare with': its history is kept warm for what-ifs; 'none' "
        "clears it",
    )
    speed: float | None = Field(None, ge=SPEED_MIN, le=SPEED_MAX)
    playing: StrictBool | None = None

    @field_validator("method")
    @classmethod
    def _known_method(cls, v: str | None) -> str | None:
        if v is not None and v not in method_names():
            raise ValueError(f"method={v!r} is unknown; valid methods: {', '.join(method_names())}")
        return v


def _wait(ticket: Ticket, timeout_s: float = 3.0) -> dict[str, Any]:
    """Wait for the loop to apply a command; a refusal there is a 409 with its message."""
    if not ticket.wait(timeout_s):
        return {"queued": True, "applied": False}
    if ticket.error is not None:
        status = 404 if ticket.error_kind is NotFound else 409
        raise HTTPException(status_code=status, detail=ticket.error)
    return {"queued": True, "applied": True, **ticket.result}


def _submit(lab: Lab, command: Any) -> Ticket:
    try:
        return lab.submit(command, source="api")
    except RateLimited as exc:
        # Politely: the documented rate in the message, when to come back in the header.
        retry = str(max(1, math.ceil(exc.retry_after_s)))
        raise HTTPException(
            status_code=429, detail=str(exc), headers={"Retry-After": retry}
        ) from exc
    except (PushError, LabError, ValueError) as exc:
        raise HTTPException(status_code=422, detail=str(exc)) from exc


def _read_chunks(f: BinaryIO, size_b: int, chunk_b: int = 1 << 16) -> Iterator[bytes]:
    """The first `size_b` bytes of an open file, in chunks; closes it."""
    with f:
        left = size_b
        while left > 0:
            chunk = f.read(min(chunk_b, left))
            if not chunk:
                break
            left -= len(chunk)
            yield chunk


class RefuseOverRate:
    """Answers POST /api/push and POST /api/reset with 429 (and Retry-After) while the lab's
    bucket for them is empty, before FastAPI parses anything (pure ASGI middleware), after
    REFUSAL_DELAY_S.

    Why here and not only in `Lab.submit` (which stays the authority): in a flood every
    request costs Python time in this process, and the simulation thread shares the GIL with
    it — mj_step releases the GIL every tick, and whoever is busy then keeps it for up to the
    switch interval. A refusal here is a few dict lookups and one asyncio sleep; through
    FastAPI (routing, body parsing, validation, threadpool, exception handler) it costs
    several times that (`pushlab bench --soak` prints the lab's real-time factor during its
    floods)."""

    def __init__(self, app: Any, lab: Lab) -> None:
        self.app = app
        self.lab = lab

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        kind = (
            EARLY_REFUSAL_ROUTES.get((scope["method"], scope["path"]))
            if scope["type"] == "http"
            else None
        )
        if kind is not None and (wait_s := self.lab.rate_wait_s(kind)) > 0.0:
            body = json.dumps({"detail": rate_message(kind, self.lab.config, wait_s)}).encode()
            headers = [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                (b"retry-after", str(max(1, math.ceil(wait_s))).encode()),
            ]
            await asyncio.sleep(REFUSAL_DELAY_S)
            await send({"type": "http.response.start", "status": 429, "headers": headers})
            await send({"type": "http.response.body", "body": body})
            return
        await self.app(scope, receive, send)


def _json_safe(value: Any) -> Any:
    """`value` with every non-finite float replaced by its text ('nan', 'inf'), which JSON
    cannot carry."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


async def _validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
    """FastAPI's 422, but one that can always be sent: its default echoes the rejected input,
    and a body of `{"force_n": NaN}` (Python's JSON reads NaN) made that echo unencodable — a
    500 found by `pushlab bench --soak`'s bad requests."""
    return JSONResponse(
        status_code=422, content={"detail": _json_safe(jsonable_encoder(exc.errors()))}
    )


def create_app(lab: Lab, viser_url: str | None = None, static_dir: Path = STATIC_DIR) -> FastAPI:
    """The FastAPI app for one running `lab`; `viser_url` is linked from the landing page."""
    app = FastAPI(
        title="pushlab live lab",
        description="TOCABI push recovery (Kim et al.): state, pushes, controller switches.",
        version="0.1.0",
    )
    app.add_exception_handler(RequestValidationError, _validation_error)  # type: ignore[arg-type]

    @app.get("/api/state")
    def get_state() -> dict[str, Any]:
        """The lab's last published state (~30 Hz): time, RTF, phase, CP/ZMP, pushes, falls."""
        return lab.state()

    @app.post("/api/push", status_code=202)
    def post_push(req: PushRequest) -> dict[str, Any]:
        """Queue a push; answers once the loop has scheduled it (with its start time)."""
        if req.force_n is None and req.profile != "impulse":
            raise HTTPException(
                status_code=422,
                detail=f"force_n is required with profile={req.profile!r} (delta_v_mps with "
                "profile 'impulse')",
            )
        cmd = PushCommand(
            0.0 if req.force_n is None else req.force_n,
            req.direction_deg,
            req.duration_s,
            req.timing,
            req.remaining_fraction,
            _compare(req.compare_with),
            body=req.body,
            point_m=req.point_m,
            profile=req.profile,
            delta_v_mps=req.delta_v_mps,
        )
        if req.profile == "impulse" and "duration_s" in req.model_fields_set:
            raise HTTPException(
                status_code=422,
                detail=f"duration_s with profile 'impulse': an impulse push lasts "
                f"{IMPULSE_DURATION_S:g} s; give delta_v_mps",
            )
        return _wait(_submit(lab, cmd))

    @app.post("/api/pushes/{push_id}/replay", status_code=202)
    def post_replay(push_id: int, req: ReplayRequest | None = None) -> dict[str, Any]:
        """Run push {push_id} of this episode again from its pre-push state with other
        settings, as a ghost beside the live robot (which it never touches); 404 for a push
        that is not in this episode. The ghost: `whatif` in GET /api/state,
        GET /api/whatif/{id}."""
        req = req or ReplayRequest.model_validate({})
        cw = _compare(req.compare_with) or CompareWith()
        cmd = ReplayCommand(push_id, cw, req.force_n, req.direction_deg, req.duration_s)
        return _wait(_submit(lab, cmd))

    @app.get("/api/whatif/{ghost_id}")
    def get_whatif(ghost_id: int) -> dict[str, Any]:
        """One what-if or replay: its state, outcome and result (the EpisodeResult of the
        ghost run, as `pushlab run` reports it) and both traces from the push on."""
        ghost = lab.whatif.get(ghost_id)
        if ghost is None:
            raise HTTPException(status_code=404, detail=f"no what-if with id={ghost_id}")
        out = ghost.to_dict()
        out["result"] = ghost.result
        out["trace"] = ghost.trace()
        out["live_trace"] = lab.push_trace(ghost.job.push_id)
        return _json_safe(out)

    @app.post("/api/paper", status_code=202)
    def post_paper(req: PaperRequest) -> dict[str, Any]:
        """Paper mode: a new episode that runs Fig. 3(a) or 4(a) as `pushlab run --scenario
        paper-fig3a|paper-fig4a` does, with a ghost (4(a): the DSP scaler off by default)."""
        return _wait(_submit(lab, PaperCommand(req.figure, _compare(req.compare_with))))

    @app.get("/api/config")
    def get_config() -> dict[str, Any]:
        info = lab.state()
        return {
            **info["settings"],
            "walking": info["walking"],
            "pending": info["pending"],
            "speed": info["speed"],
            "playing": info["playing"],
            "methods": method_names(),
            # what PUT /api/config's overrides may set: section -> fields
            "override_fields": {sec: settable_fields(sec) for sec in SECTIONS},
            # what POST /api/push's body / profile / delta_v_mps take
            "push": {
                "bodies": list(robot_body_names()),
                "body_aliases": dict(BODY_ALIASES),
                "profiles": list(PUSH_PROFILES),
                "impulse_duration_s": IMPULSE_DURATION_S,
                "max_delta_v_mps": max_delta_v_mps(),
                "max_point_offset_m": MAX_POINT_OFFSET_M,
                "robot_mass_kg": robot_mass_kg(),
            },
            "limits": {
                "max_pushes_per_s": lab.config.max_pushes_per_s,
                "max_resets_per_s": lab.config.max_resets_per_s,
                "max_commands_per_s": lab.config.max_commands_per_s,
                "max_queued_commands": lab.config.max_queued_commands,
                "max_recordings": lab.config.max_recordings,
                "max_recordings_mb": lab.config.max_recordings_mb,
                "min_free_disk_mb": lab.config.min_free_disk_mb,
            },
        }

    @app.put("/api/config")
    def put_config(req: ConfigRequest) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if req.walking is not None:
            w = req.walking
            out["walking"] = _wait(
                _submit(lab, WalkCommand(w.mode, w.vx_mps, w.vy_mps, w.yaw_rate_radps))
            )
        if req.speed is not None:
            out["speed"] = _wait(_submit(lab, SpeedCommand(req.speed)))
        if req.playing is not None:
            out["playing"] = _wait(_submit(lab, PlayCommand(req.playing)))
        if req.compare_with is not None:
            none = req.compare_with == "none"
            cmd_cw = CompareCommand(None if none else _compare(req.compare_with))
            out["compare_with"] = _wait(_submit(lab, cmd_cw))
        if (
            req.method is not None
            or req.dsp_scaler is not None
            or req.t_dsp_s is not None
            or req.overrides is not None
        ):
            overrides = None if req.overrides is None else tuple(req.overrides)
            cmd = ConfigCommand(req.method, req.dsp_scaler, req.t_dsp_s, req.apply, overrides)
            out["controller"] = _wait(_submit(lab, cmd))
        return out

    @app.post("/api/reset")
    def post_reset() -> dict[str, Any]:
        """End this episode (its recording is closed) and start a fresh one."""
        return _wait(_submit(lab, ResetCommand("reset from the API")))

    @app.get("/api/recordings")
    def get_recordings() -> list[dict[str, Any]]:
        """Our .rrd files, newest first; the current episode's is still being written."""
        return lab.recordings()

    @app.get("/api/recordings/{name}")
    def get_recording(name: str) -> StreamingResponse:
        """One recording's bytes. The file is opened here and sent from that open file, with
        the size it had then: retention may delete it, or the loop append to it (the current
        episode's), while it is being sent, and neither may break the answer."""
        path = lab.recording_file(name)
        try:
            if path is None:
                raise FileNotFoundError(name)
            f = path.open("rb")
        except OSError as exc:
            raise HTTPException(status_code=404, detail=f"no recording named {name!r}") from exc
        size = os.fstat(f.fileno()).st_size
        return StreamingResponse(
            _read_chunks(f, size),
            media_type="application/octet-stream",
            headers={
                "Content-Length": str(size),
                "Content-Disposition": f'attachment; filename="{path.name}"',
            },
        )

    @app.get("/api/links")
    def get_links() -> dict[str, Any]:
        """Where the viser UI, the docs and the recordings are (for the landing page)."""
        return {"viser": viser_url, "docs": "/docs", "recordings": "/api/recordings"}

    if static_dir.is_dir():
        app.mount("/", StaticFiles(directory=static_dir, html=True), name="static")
    else:
        log.warning("static folder %s is missing: no landing page", static_dir)
    app.add_middleware(RefuseOverRate, lab=lab)
    return app
