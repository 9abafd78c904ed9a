"""The robot in a .rrd: its geoms once (static), its body poses, sole contact forces and the
capture region over the episode, sent in columns (app/core/recorder.py owns the stream).

Why this shape:
- Geometry is the model's own geoms (boxes and cylinders), each logged once as static under
  its body's entity, in the body frame; only the 36 body poses change. A body pose is 7
  numbers, a geom's world pose would be 12 (62 geoms): per-body transforms are the smaller
  file and what rerun's transform hierarchy is for.
- Poses are sampled at ROBOT_HZ (50 Hz: a 0.6 s step is 30 frames) by copying `xpos`/`xquat`
  (~2 µs), buffered, and sent with one `send_columns` per body when the recorder flushes, as
  the plots are: logging 36 transforms per sample one by one would cost ~1.3 ms.
- Contact forces are MuJoCo's (`mj_contactForce`) summed per sole, drawn from the sole's
  centre of pressure (the force-weighted mean of its contact points).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
import rerun as rr

from app.core.contact_forces import sole_contact_forces
from controller.capture_region import CaptureRegion, region_of_telemetry, step_box_corners_xy
from controller.telemetry import Telemetry

ROBOT_HZ = 50.0  # body pose samples per sim second
CONTACT_ARROW_M_PER_N = 0.0005  # 800 N of body weight -> a 0.4 m arrow
ROBOT_PATH = "world/robot/body"
CONTACT_PATH = "world/robot/contact"
REGION_PATH = "world/capture"
_REGION_Z_M = 0.004
_LEFT, _RIGHT = (31, 119, 180), (214, 39, 40)
_REGION, _REACH, _BOX = (44, 160, 44), (20, 110, 20), (150, 150, 150)


@dataclass(frozen=True)
class BodyGeoms:
    """One body's primitives in its own frame: boxes (half sizes) and cylinders (radius,
    half length), centres (N, 3), quaternions (N, 4) x y z w, colours (N, 4) uint8."""

    name: str
    body_id: int
    boxes: dict[str, np.ndarray]
    cylinders: dict[str, np.ndarray]


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    return np.asarray(wxyz, dtype=float)[..., [1, 2, 3, 0]]


def robot_geometry(model: mujoco.MjModel) -> list[BodyGeoms]:
    """Every robot body with the boxes and cylinders it carries (capsules as cylinders;
    other geom types are not in the model)."""
    g = mujoco.mjtGeom
    out = []
    for b in range(1, model.nbody):
        geoms = np.flatnonzero(model.geom_bodyid == b)
        kinds: dict[str, list[int]] = {"box": [], "cyl": []}
        for i in geoms:
            t = int(model.geom_type[i])  # (a numpy int is not `in` a tuple of mjtGeom)
            if t == g.mjGEOM_BOX:
                kinds["box"].append(int(i))
            elif t in (g.mjGEOM_CYLINDER, g.mjGEOM_CAPSULE):
                kinds["cyl"].append(int(i))

        def fields(ids: list[int]) -> dict[str, np.ndarray]:
            idx = np.array(ids, dtype=int)
            rgba = np.clip(model.geom_rgba[idx] * 255.0, 0, 255).astype(np.uint8)
            return {
                "size": model.geom_size[idx].copy(),
                "center": model.geom_pos[idx].copy(),
                "quat": _xyzw(model.geom_quat[idx]),
                "color": rgba,
            }

        out.append(
            BodyGeoms(
                model.body(b).name,
                b,
                fields(kinds["box"]) if kinds["box"] else {},
                fields(kinds["cyl"]) if kinds["cyl"] else {},
            )
        )
    return out


def log_robot_geometry(rec: rr.RecordingStream, bodies: list[BodyGeoms]) -> None:
    """Each body's primitives, static, under world/robot/body/<name>/geoms."""
    for body in bodies:
        base = f"{ROBOT_PATH}/{body.name}"
        if body.boxes:
            b = body.boxes
            rec.log(
                f"{base}/boxes",
                rr.Boxes3D(
                    half_sizes=b["size"],
                    centers=b["center"],
                    quaternions=b["quat"],
                    colors=b["color"],
                    fill_mode=rr.components.FillMode.Solid,
                ),
                static=True,
            )
        if body.cylinders:
            c = body.cylinders
            rec.log(
                f"{base}/cylinders",
                rr.Cylinders3D(
                    lengths=2.0 * c["size"][:, 1],
                    radii=c["size"][:, 0],
                    centers=c["center"],
                    quaternions=c["quat"],
                    colors=c["color"],
                    fill_mode=rr.components.FillMode.Solid,
                ),
                static=True,
            )
    rec.log(
        CONTACT_PATH,
        rr.Arrows3D.from_fields(colors=[(230, 120, 20)], radii=[0.008]),
        static=True,
    )
    rec.log(
        f"{REGION_PATH}/region",
        rr.LineStrips3D.from_fields(colors=[_REGION], radii=[0.006]),
        static=True,
    )  # noqa: E501
    rec.log(
        f"{REGION_PATH}/reachable",
        rr.LineStrips3D.from_fields(colors=[_REACH], radii=[0.004]),
        static=True,
    )  # noqa: E501
    rec.log(
        f"{REGION_PATH}/step_box",
        rr.LineStrips3D.from_fields(colors=[_BOX], radii=[0.003]),
        static=True,
    )  # noqa: E501


RING_POINTS = 17  # every strip padded to this many points: one numpy array per column


def _ring(poly_xy: np.ndarray) -> np.ndarray:
    """A closed line strip (RING_POINTS, 3) just above the floor, padded with its last point
    (so a batch of them is one array, rerun's fast path); all NaN (nothing drawn) when
    empty. Convex regions here have at most 16 vertices (a hull of 8 + 4 sole edges, clipped
    by 4 box sides)."""
    out = np.full((RING_POINTS, 3), np.nan)
    k = min(len(poly_xy), RING_POINTS - 1)
    if k == 0:
        return out
    out[:k, :2] = poly_xy[:k]
    out[k:, :2] = poly_xy[0]
    out[:, 2] = _REGION_Z_M
    return out


@dataclass
class RobotSamples:
    """Buffered robot samples of one recorder: times, body poses, contact forces, regions."""

    model: mujoco.MjModel
    data: mujoco.MjData
    omega_per_s: float | None
    foot_body_ids: tuple[int, int]
    times_s: list[float] = field(default_factory=list)
    xpos: list[np.ndarray] = field(default_factory=list)
    xquat: list[np.ndarray] = field(default_factory=list)
    contacts: list[np.ndarray] = field(default_factory=list)
    regions: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)

    def add(self, time_s: float, tel: Telemetry | None) -> None:
        self.times_s.append(time_s)
        self.xpos.append(self.data.xpos[1:].copy())
        self.xquat.append(self.data.xquat[1:].copy())
        self.contacts.append(sole_contact_forces(self.model, self.data, self.foot_body_ids))
        region: CaptureRegion | None = None
        if tel is not None and self.omega_per_s is not None:
            region = region_of_telemetry(tel, self.omega_per_s)
        if region is None or tel is None:
            empty = np.zeros((0, 2))
            self.regions.append((empty, empty, empty))
        else:
            box = (
                step_box_corners_xy(*tel.step_box_local, tel.step_box_yaw_rad)
                if tel.step_box_local is not None
                else np.zeros((0, 2))
            )
            self.regions.append((region.region_xy, region.reachable_xy, box))

    def send(self, rec: rr.RecordingStream, timeline: str, bodies: list[BodyGeoms]) -> None:
        if not self.times_s:
            return
        times = [rr.TimeColumn(timeline, duration=np.asarray(self.times_s))]
        pos = np.stack(self.xpos)  # (n, nbody - 1, 3)
        quat = _xyzw(np.stack(self.xquat))
        for body in bodies:
            j = body.body_id - 1
            rec.send_columns(
                f"{ROBOT_PATH}/{body.name}",
                indexes=times,
                columns=rr.Transform3D.columns(translation=pos[:, j], quaternion=quat[:, j]),
            )
        forces = np.stack(self.contacts)  # (n, 2, 2, 3)
        for side, name in enumerate(("left", "right")):
            rec.send_columns(
                f"{CONTACT_PATH}/{name}",
                indexes=times,
                columns=rr.Arrows3D.columns(
                    origins=forces[:, side, 0],
                    vectors=forces[:, side, 1] * CONTACT_ARROW_M_PER_N,
                ),
            )
        for k, name in enumerate(("region", "reachable", "step_box")):
            strips = np.stack([_ring(r[k]) for r in self.regions])
            rec.send_columns(
                f"{REGION_PATH}/{name}",
                indexes=times,
                columns=rr.LineStrips3D.columns(strips=strips).partition(
                    np.ones(len(strips), dtype=int)
                ),
            )
        self.clear()

    def clear(self) -> None:
        for buf in (self.times_s, self.xpos, self.xquat, self.contacts, self.regions):
            buf.clear()


def robot_samples(sim: Any, omega_per_s: float | None) -> RobotSamples:
    """A buffer reading `sim` (app/core/sim.py Sim: its model, data and foot bodies)."""
    return RobotSamples(sim.model, sim.data, omega_per_s, (sim.foot_body["l"], sim.foot_body["r"]))


def samples_every(decimation: int, control_dt_s: float) -> int:
    """Every how many recorder samples a robot sample is taken (ROBOT_HZ, at least 1)."""
    return max(1, int(round(1.0 / (ROBOT_HZ * control_dt_s * decimation))))
