"""Drag-push: press on a robot body in the 3D scene and drag; the push lands on that body.

What the user sees: while the left button is held on a robot body, a green arrow runs from
the grabbed point along the drag's horizontal direction, DRAG_N_PER_M newtons per metre of
drag (capped at DRAG_MAX_FORCE_N, the Push tab's force limit); the status line names the body,
the force and θ. What is sent (a `PushCommand` with source "drag", so the push log, Last push,
/api/state and the .rrd show it like a slider push): a constant push on the grabbed body, at
the grabbed point (its offset from the body's CoM in the body's frame, taken when the drag
started), in the drag's horizontal direction, lasting the Push tab's Duration —

- "on release" (default): one push when the button is released;
- "while held": back-to-back pushes of HOLD_SLICE_S of simulated time while the button is
  held, each with the drag's current force and direction (each one is a push in the log). The
  next slice is sent once the last one is in the lab and simulated time is within
  HOLD_LOOKAHEAD_S of its end, and the loop starts it exactly at that end (`chain`), so the
  slices neither overlap nor leave gaps — unless simulated time outruns the 20 Hz frames
  (a long single step), when the next one starts late.

A push starts at the next tick, so nothing acts while the lab is paused unless it is stepped
(paused, a held drag has sent one slice and waits for simulated time to reach its end).
Every browser shares the scene: one drag at a time wins (a second browser's drag is ignored
until the first ends, and the status says who is dragging); every browser sees the arrow.

viser 1.1.1 gives each batched mesh `on_drag`: "start" once the pointer has moved past a small
threshold, "update" at ~20 Hz, "end" at release (also on cancel); the instance index frozen at
the start (here: which geom, so which body), `start_position` the grabbed point in world
coordinates and `end_position` the pointer on the camera-aligned plane through it. Async
callbacks keep the phases in order (viser runs them on its event loop).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from app.core.pushes import PushError, direction_deg_of_xy, push_direction_xy
from app.lab.commands import PushCommand
from app.lab.scene import GeomBatches
from app.lab.snapshot import LabSnapshot

DRAG_N_PER_M = 500.0  # force per metre of horizontal drag [N/m]
DRAG_MAX_FORCE_N = 1000.0  # the Push tab's force slider's top
DRAG_MIN_M = 0.02  # a shorter drag sends nothing (a click that slipped)
HOLD_SLICE_S = 0.1  # simulated time of each push while held [s]
HOLD_LOOKAHEAD_S = 0.05  # send the next slice this long before the last one ends [s]
DRAG_MODES = ("on release", "while held")


@dataclass(frozen=True)
class DragForce:
    force_n: float
    direction_deg: float
    length_m: float  # the horizontal drag [m] (uncapped)


def drag_force(start_xyz: np.ndarray, end_xyz: np.ndarray) -> DragForce | None:
    """Force and θ of a drag from the grabbed point to the pointer (horizontal part only);
    None below DRAG_MIN_M."""
    dx, dy = float(end_xyz[0] - start_xyz[0]), float(end_xyz[1] - start_xyz[1])
    length = math.hypot(dx, dy)
    if not math.isfinite(length) or length < DRAG_MIN_M:
        return None
    force = min(DRAG_MAX_FORCE_N, DRAG_N_PER_M * length)
    return DragForce(force, direction_deg_of_xy(dx, dy), length)


def body_point(
    model: mujoco.MjModel,
    geom: int,
    geom_xpos: np.ndarray,
    geom_xmat: np.ndarray,
    world_xyz: np.ndarray,
) -> tuple[str, tuple[float, float, float]]:
    """The body of `geom` and `world_xyz` as an offset from that body's CoM in the body's
    frame axes (what `Push.point_m` takes), from the geom's world pose in a snapshot."""
    b = int(model.geom_bodyid[geom])
    r_local = np.zeros(9)
    mujoco.mju_quat2Mat(r_local, model.geom_quat[geom])
    r_geom = np.asarray(geom_xmat[geom]).reshape(3, 3)
    r_body = r_geom @ r_local.reshape(3, 3).T
    x_body = np.asarray(geom_xpos[geom]) - r_body @ model.geom_pos[geom]
    offset = r_body.T @ (np.asarray(world_xyz, dtype=float) - x_body) - model.body_ipos[b]
    return model.body(b).name, (float(offset[0]), float(offset[1]), float(offset[2]))


@dataclass
class _Drag:
    client_id: int
    body: str
    point_m: tuple[float, float, float]
    geom: int
    grab_xyz: np.ndarray  # world, live (follows the body while the robot moves)
    pointer_xyz: np.ndarray
    force: DragForce | None = None
    # while held: pushes_total of the lab when the last slice was sent (it is in the lab
    # once the snapshot's count has passed this); None before the first
    sent_at_total: int | None = None


class DragPush:
    """The drag-push controls (in the Push tab), the scene callbacks and the drag arrow."""

    def __init__(
        self,
        server: Any,
        model: mujoco.MjModel,
        geoms: GeomBatches,
        submit: Callable[..., None],
        set_md: Callable[[Any, str], None],
        duration_s: Callable[[], float],
    ) -> None:
        self.server = server
        self.model = model
        self.geoms = geoms
        self._submit = submit
        self._set_md = set_md
        self._duration_s = duration_s
        self._lock = threading.Lock()
        self._drag: _Drag | None = None
        self._snap: LabSnapshot | None = None
        self.sent = 0  # pushes sent by drags (for tests and the status)
        self.last_client_id: int | None = None  # whose drag sent the last one

    # -- building ----------------------------------------------------------------------------
    def build_controls(self) -> None:
        gui = self.server.gui
        self.enabled = gui.add_checkbox("Drag to push", initial_value=True)
        self.mode = gui.add_dropdown("Drag applies", DRAG_MODES, initial_value=DRAG_MODES[0])
        gui.add_markdown(
            f"Press on a body of the robot and drag: **{DRAG_N_PER_M:g} N per metre** of "
            f"horizontal drag (at most {DRAG_MAX_FORCE_N:g} N), at the point you grabbed, in "
            "the drag's direction, for the Duration above (green arrow). One drag at a time."
        )
        self.status = gui.add_markdown("")

    def build_scene(self, robot: dict[str, Any]) -> None:
        self.arrow = self.server.scene.add_arrows(
            "/push/drag",
            np.array([[[0.0, 0.0, 1.0], [0.0, 0.0, 1.01]]]),
            colors=(30, 170, 60),
            shaft_radius=0.012,
            head_radius=0.035,
            head_length=0.07,
            visible=False,
        )
        for batch in self.geoms.batches:
            handle = robot[batch.kind]

            async def on_drag(event: Any, geom_ids: np.ndarray = batch.geom) -> None:
                self._on_drag(event, geom_ids)

            handle.on_drag("left")(on_drag)

    # -- callbacks (viser's event loop: only bookkeeping and submit) -------------------------
    def _on_drag(self, event: Any, geom_ids: np.ndarray) -> None:
        if event.phase == "start":
            self._start(event, geom_ids)
            return
        with self._lock:
            drag = self._drag
            if drag is None or drag.client_id != event.client_id:
                return  # another browser's drag, or one that never started here
            drag.grab_xyz = np.asarray(event.start_position, dtype=float)
            drag.pointer_xyz = np.asarray(event.end_position, dtype=float)
            drag.force = drag_force(drag.grab_xyz, drag.pointer_xyz)
            if event.phase != "end":
                return
            self._drag = None
        if self.mode.value == DRAG_MODES[0] and drag.force is not None:
            self._send(drag, self._duration_s())
        self._set_md(self.status, self._last_text(drag))

    def _start(self, event: Any, geom_ids: np.ndarray) -> None:
        snap = self._snap
        if not self.enabled.value or snap is None or event.instance_index is None:
            return
        with self._lock:
            if self._drag is not None:
                # One drag at a time: the first one wins, this browser is told.
                other = self._drag.client_id
                if other != event.client_id:
                    self._set_md(self.status, f"Browser {other} is dragging the robot: wait for it")
                return
            geom = int(geom_ids[int(event.instance_index)])
            grab = np.asarray(event.start_position, dtype=float)
            body, point = body_point(self.model, geom, snap.geom_xpos, snap.geom_xmat, grab)
            self._drag = _Drag(event.client_id, body, point, geom, grab, grab.copy())
        self._set_md(self.status, f"Browser {event.client_id} is dragging the {body}")

    def _send(self, drag: _Drag, duration_s: float, chain: bool = False) -> None:
        f = drag.force
        if f is None:
            return
        try:
            cmd = PushCommand(
                force_n=f.force_n,
                direction_deg=f.direction_deg,
                duration_s=duration_s,
                body=drag.body,
                point_m=drag.point_m,
                chain=chain,
            )
            self._submit(cmd, source="drag")
            self.sent += 1
            self.last_client_id = drag.client_id
        except PushError as exc:  # a point off the body's range: said, never raised
            self._set_md(self.status, f"**Drag refused:** {exc}")

    def _last_text(self, drag: _Drag) -> str:
        f = drag.force
        if f is None:
            return f"Drag on the {drag.body} too short (< {100 * DRAG_MIN_M:g} cm): no push"
        return (
            f"Drag push: {f.force_n:.0f} N toward θ = {f.direction_deg:.0f}° on the {drag.body} "
            f"at ({', '.join(f'{v:+.2f}' for v in drag.point_m)}) m from its CoM"
        )

    # -- drawing thread (LabUi._draw) --------------------------------------------------------
    def draw(self, snap: LabSnapshot) -> None:
        """The arrow of the drag in progress; while held, the next slice once simulated time
        has reached the end of the last one (so a paused lab gets none)."""
        self._snap = snap
        with self._lock:
            drag = self._drag
            if drag is None or drag.force is None:
                if self.arrow.visible:
                    self.arrow.visible = False
                return
            f = drag.force
            tail = drag.grab_xyz
            # Along the force, as long as the drag (shorter once the force is capped).
            d = np.array([*push_direction_xy(f.direction_deg), 0.0])
            head = tail + d * (f.force_n / DRAG_N_PER_M)
            held = self.mode.value == DRAG_MODES[1]
            send = held and self._next_slice_due(drag, snap.info)
            if send:
                drag.sent_at_total = int(snap.info["pushes_total"])
        self.arrow.points = np.array([[tail, head]])
        self.arrow.visible = True
        self._set_md(
            self.status,
            f"Browser {drag.client_id} is dragging the {drag.body}: {f.force_n:.0f} N toward "
            f"θ = {f.direction_deg:.0f}°" + (" (pushing while held)" if held else ""),
        )
        if send:
            self._send(drag, HOLD_SLICE_S, chain=True)

    @staticmethod
    def _next_slice_due(drag: _Drag, info: dict[str, Any]) -> bool:
        if drag.sent_at_total is None:
            return True
        last = info.get("last_push")
        if int(info["pushes_total"]) <= drag.sent_at_total or last is None:
            return False  # the last slice is not in the lab yet
        end_s = float(last["start_s"]) + float(last["duration_s"])
        return float(info["time_s"]) >= end_s - HOLD_LOOKAHEAD_S
