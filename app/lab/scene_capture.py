"""Scene pieces for seeing why a push is survivable: the capture region, the stepping QP's
step box, and the floor's force on each sole (viser handles, drawn from a LabSnapshot).

- Capture region (controller/capture_region.py): the landings that would stop the robot in
  one step (light green outline), the part of it inside the step box (thick dark green: the
  stepping QP can reach a capturing landing; none: the push is beyond one step), and the
  step box itself (grey). The QP's chosen landing is the "adjusted" footstep marker.
- Sole forces: one arrow per loaded sole from its centre of pressure, CONTACT_M_PER_N per
  newton (MuJoCo's viewer draws contact forces the same way, per contact); a toggle.

Each handle keeps one shape (unused segments collapse onto a point), so a frame is a few
in-place array updates.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import viser

from app.lab.scene import closed_loop_segments
from app.lab.snapshot import LabSnapshot

REGION_SEGMENTS = 16  # a hull of 8 CPs plus 4 sole edges, clipped by 4 box sides
CONTACT_M_PER_N = 0.0005  # 800 N (the robot's weight on one sole) -> a 0.4 m arrow
CONTACT_MIN_N = 5.0  # below this a sole is taken as unloaded (no arrow)
REGION_RGB = (70, 200, 90)
REACHABLE_RGB = (20, 120, 40)
STEP_BOX_RGB = (120, 120, 120)
CONTACT_RGB = (240, 130, 20)
_Z_M = 0.008  # just above the floor and the support polygon


class CaptureScene:
    """The handles and their per-frame update."""

    def __init__(self, server: viser.ViserServer) -> None:
        self.server = server
        self.show_contacts = True
        self._frame = 0

    def build(self) -> None:
        scene = self.server.scene
        empty = closed_loop_segments(np.zeros((0, 2)), REGION_SEGMENTS, z=_Z_M)
        self.region = scene.add_line_segments(
            "/capture/region", empty, colors=REGION_RGB, thickness=0.008
        )
        self.reachable = scene.add_line_segments(
            "/capture/reachable", empty, colors=REACHABLE_RGB, thickness=0.018
        )
        self.box = scene.add_line_segments(
            "/capture/step_box",
            closed_loop_segments(np.zeros((0, 2)), 4, z=_Z_M),
            colors=STEP_BOX_RGB,
            thickness=0.005,
        )
        self.contacts = [
            scene.add_arrows(
                f"/contacts/{side}",
                np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, 0.01]]]),
                colors=CONTACT_RGB,
                shaft_radius=0.008,
                head_radius=0.022,
                head_length=0.05,
                visible=False,
            )
            for side in ("left", "right")
        ]

    def build_controls(self) -> Any:
        """The sole-force toggle (a checkbox in the current GUI container)."""
        box = self.server.gui.add_checkbox("Sole contact forces (arrows)", initial_value=True)

        def toggle(_: Any) -> None:
            self.show_contacts = bool(box.value)  # drawn (or hidden) by the next frame

        box.on_update(toggle)
        return box

    def draw(self, snap: LabSnapshot) -> None:
        """Update from `snap` (inside the caller's `server.atomic()`), every other frame: each
        handle update is a message to every browser and a re-upload there, and on the lab's
        own cores that time is the simulation's; 10 Hz is plenty for outlines on the floor."""
        self._frame += 1
        if self._frame % 2:
            return
        cap = snap.capture
        region = np.zeros((0, 2)) if cap is None else cap.region_xy
        reach = np.zeros((0, 2)) if cap is None else cap.reachable_xy
        box = np.zeros((0, 2)) if snap.step_box_xy is None else snap.step_box_xy
        for handle, poly, n, z in (
            (self.region, region, REGION_SEGMENTS, _Z_M),
            (self.reachable, reach, REGION_SEGMENTS, _Z_M + 0.002),
            (self.box, box, 4, _Z_M),
        ):
            segments = closed_loop_segments(poly, n, z=z).astype(np.float32)
            if not np.array_equal(segments, handle.points):  # unchanged: nothing sent
                handle.points = segments
        forces = snap.contacts
        for side, arrow in enumerate(self.contacts):
            show = self.show_contacts and forces is not None
            if show and forces is not None:
                cop, f = forces[side]
                show = float(np.linalg.norm(f)) >= CONTACT_MIN_N
                if show:
                    arrow.points = np.array([[cop, cop + f * CONTACT_M_PER_N]])
            if arrow.visible != show:
                arrow.visible = show
