"""Geometry for drawing the robot from MuJoCo's own geoms, with no viser in here.

Why: the viewer must show the model the physics runs, not a separate mesh set, and updating
one batched mesh per primitive type (a few handles, stack notes) is far cheaper than a
handle per geom. Each geom becomes instances of a unit primitive with a per-axis scale:
box (half sizes), cylinder (radius, radius, half length), sphere/ellipsoid (radii), and a
capsule as a cylinder plus two end spheres. `GeomBatches.poses(geom_xpos, geom_xmat)` turns
a snapshot into the positions and quaternions of every instance.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import mujoco
import numpy as np
import trimesh

from controller.capture_region import convex_hull_xy

log = logging.getLogger(__name__)

PRIMITIVES = ("box", "cylinder", "sphere")


def unit_mesh(kind: str) -> trimesh.Trimesh:
    """Unit primitive: box [-1, 1]^3, cylinder radius 1 from z = -1 to 1, sphere radius 1."""
    if kind == "box":
        return trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    if kind == "cylinder":
        return trimesh.creation.cylinder(radius=1.0, height=2.0, sections=20)
    if kind == "sphere":
        return trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    raise ValueError(f"kind={kind!r} is unknown; allowed: {', '.join(PRIMITIVES)}")


def mats_to_wxyz(mats: np.ndarray) -> np.ndarray:
    """(N, 9) or (N, 3, 3) rotation matrices -> (N, 4) unit quaternions (w, x, y, z)."""
    r = np.asarray(mats, dtype=float).reshape(-1, 3, 3)
    out = np.empty((len(r), 4))
    for i, m in enumerate(r):
        mujoco.mju_mat2Quat(out[i], m.ravel())
    return out


@dataclass(frozen=True)
class Batch:
    """Instances of one unit primitive: which geom each follows and how it is offset.

    geom (N,) geom ids; scale (N, 3); offset_z (N,) shift along the geom's own z [m] (capsule
    end caps); rgb (N, 3) uint8."""

    kind: str
    geom: np.ndarray
    scale: np.ndarray
    offset_z: np.ndarray
    rgb: np.ndarray


@dataclass(frozen=True)
class GeomBatches:
    batches: tuple[Batch, ...]
    skipped: tuple[str, ...]

    def poses(
        self, geom_xpos: np.ndarray, geom_xmat: np.ndarray
    ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """kind -> (positions (N, 3), wxyzs (N, 4)) of the instances."""
        quats = mats_to_wxyz(geom_xmat)
        mats = geom_xmat.reshape(-1, 3, 3)
        out = {}
        for b in self.batches:
            pos = geom_xpos[b.geom] + mats[b.geom, :, 2] * b.offset_z[:, None]
            out[b.kind] = (pos, quats[b.geom])
        return out


def robot_geom_batches(model: mujoco.MjModel) -> GeomBatches:
    """Every geom not on the world body, grouped by unit primitive."""
    rows: dict[str, list[tuple[int, tuple[float, float, float], float]]] = {
        k: [] for k in PRIMITIVES
    }
    skipped = []
    g = mujoco.mjtGeom
    for i in range(model.ngeom):
        if model.geom_bodyid[i] == 0:
            continue  # the floor and anything else fixed to the world is drawn separately
        s = model.geom_size[i]
        t = model.geom_type[i]
        if t == g.mjGEOM_BOX:
            rows["box"].append((i, (s[0], s[1], s[2]), 0.0))
        elif t == g.mjGEOM_CYLINDER:
            rows["cylinder"].append((i, (s[0], s[0], s[1]), 0.0))
        elif t == g.mjGEOM_SPHERE:
            rows["sphere"].append((i, (s[0], s[0], s[0]), 0.0))
        elif t == g.mjGEOM_ELLIPSOID:
            rows["sphere"].append((i, (s[0], s[1], s[2]), 0.0))
        elif t == g.mjGEOM_CAPSULE:
            rows["cylinder"].append((i, (s[0], s[0], s[1]), 0.0))
            rows["sphere"].append((i, (s[0], s[0], s[0]), float(s[1])))
            rows["sphere"].append((i, (s[0], s[0], s[0]), -float(s[1])))
        else:
            skipped.append(model.geom(i).name or f"geom{i}")
    if skipped:
        log.warning("not drawn (no primitive for their type): %s", ", ".join(skipped))
    batches = []
    for kind, items in rows.items():
        if not items:
            continue
        geom = np.array([it[0] for it in items], dtype=int)
        rgb = np.clip(model.geom_rgba[geom, :3] * 255.0, 0, 255).astype(np.uint8)
        batches.append(
            Batch(
                kind,
                geom,
                np.array([it[1] for it in items], dtype=float),
                np.array([it[2] for it in items], dtype=float),
                rgb,
            )
        )
    return GeomBatches(tuple(batches), tuple(skipped))


def sole_corners_xy(model: mujoco.MjModel, data: mujoco.MjData, geom_name: str) -> np.ndarray:
    """The four bottom corners (4, 2) of a sole box in world xy."""
    gid = model.geom(geom_name).id
    hx, hy, _ = model.geom_size[gid]
    rot = data.geom_xmat[gid].reshape(3, 3)
    local = np.array([[hx, hy, 0.0], [hx, -hy, 0.0], [-hx, -hy, 0.0], [-hx, hy, 0.0]])
    return (data.geom_xpos[gid] + local @ rot.T)[:, :2]


def support_polygon_xy(
    model: mujoco.MjModel, data: mujoco.MjData, contacts: tuple[bool, bool]
) -> np.ndarray:
    """Convex hull (K, 2) of the soles touching the floor (empty (0, 2) in the air)."""
    corners = [
        sole_corners_xy(model, data, name)
        for name, touching in zip(("l_sole", "r_sole"), contacts, strict=True)
        if touching
    ]
    if not corners:
        return np.zeros((0, 2))
    return convex_hull_xy(np.vstack(corners))


def closed_loop_segments(poly_xy: np.ndarray, n_max: int, z: float = 0.002) -> np.ndarray:
    """(n_max, 2, 3) line segments around a polygon; unused ones collapse onto a point so the
    handle keeps one shape (cheap in-place updates)."""
    out = np.zeros((n_max, 2, 3))
    out[:, :, 2] = z
    k = len(poly_xy)
    if k == 0:
        return out
    for i in range(n_max):
        a = poly_xy[min(i, k - 1)]
        b = poly_xy[(i + 1) % k] if i < k else a
        out[i, 0, :2] = a
        out[i, 1, :2] = b
    return out
