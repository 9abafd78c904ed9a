"""Headings and the support-foot frame, in plain floats.

The paper writes its boxes in x/y: the ZMP box around the reference (eq. 6), the ΔF bounds,
the stepping QP's boxes on U and b (eq. 7), the leg reach. Those are sagittal/lateral axes *of
the support foot*; walking in place they coincide with world x/y, once the robot turns they do
not (a ±0.10 m sagittal ZMP box becomes a ±0.10 m lateral one after a quarter turn). The
walking controller therefore builds those problems in a frame rotated by the support foot's
yaw and rotates the answers back; everything logged or drawn stays in world frame.

Only a rotation (about the world origin) is used: every box is around a reference point, so a
translation changes nothing. The dynamics (LIPM, eq. 1-4) and the stepping equality are
isotropic, so x and y stay decoupled in any rotated frame.

Angles: measured yaws come from atan2 and jump at ±π; planned yaws accumulate without bound
(a robot turning in place plans 2π per turn). Differences are always wrapped to (−π, π].
"""

from __future__ import annotations

import math

import numpy as np

from controller.lipm import FloatArray

TWO_PI = 2.0 * math.pi


def wrap_angle(a_rad: float) -> float:
    """``a_rad`` wrapped to (−π, π]."""
    w = math.fmod(a_rad + math.pi, TWO_PI)
    if w <= 0.0:
        w += TWO_PI
    return w - math.pi


def mean_yaw(a_rad: float, b_rad: float) -> float:
    """The heading half-way between ``a_rad`` and ``b_rad`` along the shorter arc.

    (a + b) / 2 is wrong across ±π: the mean of 179° and −179° is 180°, not 0°.
    """
    return a_rad + 0.5 * wrap_angle(b_rad - a_rad)


def yaw_toward(from_rad: float, to_rad: float) -> float:
    """``to_rad`` moved by a multiple of 2π to within π of ``from_rad`` (for interpolation)."""
    return from_rad + wrap_angle(to_rad - from_rad)


class SupportFrame:
    """A frame rotated by ``yaw_rad`` about world z: sagittal x, lateral y of a support foot.

    ``to_local`` / ``to_world`` rotate (x, y) floats; ``rows_to_local`` / ``rows_to_world``
    rotate (n, 2) arrays of row vectors.
    """

    __slots__ = ("_m_local", "_m_world", "c", "s", "yaw_rad")

    def __init__(self, yaw_rad: float) -> None:
        self.yaw_rad = float(yaw_rad)
        self.c = math.cos(self.yaw_rad)
        self.s = math.sin(self.yaw_rad)
        # The 2x2 matrices of rows_to_local / rows_to_world, made on first use: an MPC solve
        # rotates seven arrays in one frame (each np.array ~1-3 µs in that cold code).
        self._m_local: FloatArray | None = None
        self._m_world: FloatArray | None = None

    @classmethod
    def from_parts(cls, yaw_rad: float, c: float, s: float) -> SupportFrame:
        """The frame of ``yaw_rad`` whose cos and sin were computed already (``c``, ``s``:
        math.cos and math.sin of it, as ``__init__`` computes them; a compiled kernel's)."""
        frame = cls.__new__(cls)
        frame.yaw_rad, frame.c, frame.s = yaw_rad, c, s
        frame._m_local = frame._m_world = None
        return frame

    def to_local(self, x: float, y: float) -> tuple[float, float]:
        c, s = self.c, self.s
        return c * x + s * y, -s * x + c * y

    def to_world(self, x: float, y: float) -> tuple[float, float]:
        c, s = self.c, self.s
        return c * x - s * y, s * x + c * y

    def rows_to_local(self, v: FloatArray) -> FloatArray:
        # row vector v_local = R^T v  <=>  v @ R with R = [[c, -s], [s, c]]
        m = self._m_local
        if m is None:
            m = self._m_local = np.array(((self.c, -self.s), (self.s, self.c)))
        return np.asarray(v) @ m

    def rows_to_world(self, v: FloatArray) -> FloatArray:
        m = self._m_world
        if m is None:
            m = self._m_world = np.array(((self.c, self.s), (-self.s, self.c)))
        return np.asarray(v) @ m

    def box_extent_world(self, half_x: float, half_y: float) -> tuple[float, float]:
        """Half-extents along world x and y of a ±(half_x, half_y) box of this frame."""
        c, s = abs(self.c), abs(self.s)
        return c * half_x + s * half_y, s * half_x + c * half_y
