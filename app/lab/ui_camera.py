"""The lab's camera: a default view that frames the robot, presets, reset, following the robot.

Conventions of MuJoCo's viewer (a 45° vertical field of view, the free camera orbiting a
look-at point) and mjviser: the default view is about 3 m from the pelvis, slightly from the
robot's side and a little above it, so TOCABI (1.8 m) fills most of the view's height instead
of a tenth of it (viser's own default: 75° from 3.5 m). Presets look along the robot's axes
(it faces +x at the start): side (from -y), front (from +x), top (down z). The camera follows
the pelvis once it moved more than FOLLOW_DEADBAND_M (in-place walking sways ±6 cm, and
re-aiming every camera every frame cost ~3 % of a core). Cameras are per client (viser);
the presets move every connected client's, as the GUI is shared.

Every camera change is computed from the pose the browser last *reported* (viser's camera
callback), and a client is left alone from a change until it reports that pose back
(ACK_TIMEOUT_S at most). viser overwrites its server-side camera with each report, and the
reports lag what was sent: a follow shift computed from a stale report sent an absolute pose
from before the default view, so a browser kept viser's own first pose (from -x at floor
height, 0.45 of the view) — measured, test_browser_view's flaky framing check.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import viser

FOV_RAD = math.radians(45.0)  # MuJoCo's default fovy
LOOK_HEIGHT_M = 0.75  # look at the robot's middle, not its feet
FOLLOW_DEADBAND_M = 0.08
NEW_CLIENT_SETTLE_S = 1.0  # a new browser's view is set this long after its first report
ACK_TIMEOUT_S = 3.0  # a browser that never reports a sent pose back (its user orbits) is
# followed again from its own reports after this long
ACK_TOLERANCE_M = 1e-3  # the browser reports float32 poses
# Camera offsets from the look-at point [m]: about 3 m away.
PRESETS: dict[str, tuple[float, float, float]] = {
    "default": (2.0, -1.9, 0.9),  # in front, slightly from the robot's right, above
    "side": (0.0, -3.0, 0.5),
    "front": (3.0, 0.0, 0.5),
    "top": (-0.02, 0.0, 3.6),  # (a hair off vertical: the orbit needs a horizontal direction)
}


def camera_pose(preset: str, pelvis_xyz: Any) -> tuple[np.ndarray, np.ndarray]:
    """(position, look_at) of `preset` for a robot whose pelvis is at `pelvis_xyz`."""
    if preset not in PRESETS:
        raise ValueError(f"preset={preset!r} is unknown; allowed: {', '.join(PRESETS)}")
    look = np.array([float(pelvis_xyz[0]), float(pelvis_xyz[1]), LOOK_HEIGHT_M])
    return look + np.array(PRESETS[preset]), look


class CameraUi:
    """The initial camera (for new clients and viser's own "reset view"), the preset buttons
    and the following of the robot."""

    def __init__(self, server: viser.ViserServer) -> None:
        self.server = server
        position, look = camera_pose("default", (0.0, 0.0, 0.0))
        cam = server.initial_camera
        cam.fov = FOV_RAD
        cam.position = tuple(position)
        cam.look_at = tuple(look)
        self._pelvis = np.zeros(3)
        self._seen: dict[int, float] = {}  # client id -> when its camera first reported
        # client id -> (position, look_at) of its last report (viser's camera thread)
        self._reported: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        # client id -> (position, look_at, when) sent and not yet reported back
        self._pending: dict[int, tuple[np.ndarray, np.ndarray, float]] = {}
        server.on_client_connect(self._watch)

    async def _watch(self, client: Any) -> None:
        # async: run in order on viser's event loop (its thread pool could swap two reports)
        cid = client.client_id

        async def reported(cam: Any) -> None:
            self._reported[cid] = (np.array(cam.position), np.array(cam.look_at))

        client.camera.on_update(reported)
        await reported(client.camera)  # connect comes with the first report

    def build_controls(self, follow_initially: bool = True) -> Any:
        """The view buttons (Reset view, Side, Front, Top) and the follow checkbox; returns
        the checkbox."""
        gui = self.server.gui
        views = gui.add_button_group("View", ("Reset view", "Side", "Front", "Top"))
        views.on_click(lambda e: self.show(str(e.target.value)))
        self.follow = gui.add_checkbox("Camera follows robot", initial_value=follow_initially)
        return self.follow

    def show(self, label: str) -> None:
        """Move every client's camera to a preset (viser's thread pool: camera only)."""
        preset = "default" if label.lower().startswith("reset") else label.lower()
        for client in self.server.get_clients().values():
            self._set(client, preset)

    def _new_clients(self) -> None:
        """Give each new browser the default view once it has settled: viser 1.1.1 does not
        hand the initial fov to a client (measured: it kept 75°), and a camera set from the
        connect callback was sometimes overwritten by the client's own first report (about
        one browser in three), so the view is set NEW_CLIENT_SETTLE_S after the client's
        camera first reported, from the UI thread."""
        now = time.monotonic()
        clients = self.server.get_clients()
        for known in (self._seen, self._reported, self._pending):
            for cid in [c for c in known if c not in clients]:
                known.pop(cid, None)
        for cid, client in clients.items():
            first = self._seen.get(cid)
            if first is None:
                if cid in self._reported:
                    self._seen[cid] = now
            elif first != -1.0 and now - first >= NEW_CLIENT_SETTLE_S:
                self._seen[cid] = -1.0  # done
                self._set(client, "default")

    def _set(self, client: Any, preset: str) -> None:
        position, look = camera_pose(preset, self._pelvis)
        with client.atomic():
            client.camera.fov = FOV_RAD
            client.camera.up_direction = (0.0, 0.0, 1.0)
            self._send(client, position, look)

    def _send(self, client: Any, position: np.ndarray, look: np.ndarray) -> None:
        """Move the client's camera to (position, look_at) and wait for its report of it."""
        with client.atomic():
            # viser translates look_at with the position: position first, then look_at
            client.camera.position = position
            client.camera.look_at = look
        self._pending[client.client_id] = (position, look, time.monotonic())

    def _settled(self, cid: int, now: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The client's reported (position, look_at) when it may be moved: its default view
        set and every pose sent reported back (or ACK_TIMEOUT_S passed); else None."""
        pose = self._reported.get(cid)
        if pose is None or self._seen.get(cid) != -1.0:
            return None
        pending = self._pending.get(cid)
        if pending is not None:
            acked = np.allclose(pose[0], pending[0], atol=ACK_TOLERANCE_M) and np.allclose(
                pose[1], pending[1], atol=ACK_TOLERANCE_M
            )
            if not acked and now - pending[2] < ACK_TIMEOUT_S:
                return None
            self._pending.pop(cid, None)
        return pose

    def follow_robot(self, pelvis_xyz: Any) -> None:
        """Shift every client's camera with the pelvis beyond the deadband (keeping each
        user's own angle and distance)."""
        self._pelvis = np.asarray(pelvis_xyz, dtype=float).copy()
        self._new_clients()
        target = np.array([self._pelvis[0], self._pelvis[1], LOOK_HEIGHT_M])
        now = time.monotonic()
        for cid, client in self.server.get_clients().items():
            pose = self._settled(cid, now)
            if pose is None:
                continue
            position, look = pose
            shift = target - look
            if float(np.linalg.norm(shift[:2])) < FOLLOW_DEADBAND_M:
                continue
            shift[2] = 0.0
            # Both from the report: viser's own mirror may hold a pose not yet shown.
            self._send(client, position + shift, look + shift)

    def track(self, pelvis_xyz: Any) -> None:
        """Remember where the robot is (for the presets) without following it."""
        self._pelvis = np.asarray(pelvis_xyz, dtype=float).copy()
        self._new_clients()
