"""Disturbance polygons (the paper's Fig. 3(b), 4(b)): vertices, area, comparisons, the plot.

A DP has one vertex per push direction θ, at the largest endurable impulse along the force
vector F (sin θ, −cos θ), drawn from the robot outward (θ = 90° is a push toward +x). Its area
[(N s)²] is the paper's single robustness number, so it is computed here, apart from the
sweep, where a unit test can pin it on a known polygon.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from app.core.pushes import push_direction_xy


class PolygonError(ValueError):
    """A polygon that has no area: the message names the value and what is allowed."""


def dp_vertices_xy(directions_deg: Sequence[float], impulses_ns: Sequence[float]) -> np.ndarray:
    """Vertices [N s], shape (n, 2), in the order of increasing θ (counter-clockwise)."""
    if len(directions_deg) != len(impulses_ns):
        raise PolygonError(
            f"{len(directions_deg)} directions but {len(impulses_ns)} impulses; "
            "need one impulse per direction"
        )
    if len(directions_deg) < 3:
        raise PolygonError(f"{len(directions_deg)} directions; a polygon needs at least 3")
    bad = [v for v in impulses_ns if not (math.isfinite(v) and v >= 0.0)]
    if bad:
        raise PolygonError(f"impulses {bad} are outside the allowed range [0, inf) N s")
    order = sorted(range(len(directions_deg)), key=lambda i: directions_deg[i] % 360.0)
    return np.array([impulses_ns[i] * push_direction_xy(directions_deg[i]) for i in order])


def dp_area_ns2(directions_deg: Sequence[float], impulses_ns: Sequence[float]) -> float:
    """Shoelace area [(N s)²] of the DP: the vertices ordered by θ around the robot."""
    v = dp_vertices_xy(directions_deg, impulses_ns)
    x, y = v[:, 0], v[:, 1]
    return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def percent_larger(area_a: float, area_b: float) -> float:
    """How much larger A is than B, the paper's form ("proposed … larger by 10.9 %")."""
    if not area_b > 0.0:
        raise PolygonError(f"area_b={area_b} is outside the allowed range (0, inf) (N s)^2")
    return 100.0 * (area_a / area_b - 1.0)


def plot_polygons(
    title: str,
    polygons: Mapping[str, tuple[Sequence[float], Sequence[float]]],
    flagged: Mapping[str, Sequence[float]],
    out_stem: Path,
) -> list[Path]:
    """One polar figure: a closed polygon per label; flagged (non-monotonic) θ marked with x.

    The polar angle is θ itself: with +x up and −y to the right, F (sin θ, −cos θ) points at
    polar angle θ, so the figure reads like a top view of the robot facing up.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(6.0, 6.0))
    ax: Any = fig.add_subplot(projection="polar")  # a PolarAxes; stubs say Axes
    for label, (dirs, imps) in polygons.items():
        order = sorted(range(len(dirs)), key=lambda i: dirs[i] % 360.0)
        th = [math.radians(dirs[i]) for i in order]
        r = [imps[i] for i in order]
        (line,) = ax.plot(th + th[:1], r + r[:1], marker="o", ms=3, label=label)
        bad = set(flagged.get(label, ()))
        marks = [(math.radians(d), imps[i]) for i, d in enumerate(dirs) if d in bad]
        if marks:
            ax.plot(*zip(*marks, strict=True), "x", ms=9, color=line.get_color())
    ax.set_thetagrids(range(0, 360, 30))
    ax.set_title(
        f"{title}\nmax endurable impulse [N s], 90° = push toward +x\nx: survival not monotonic",
        fontsize=10,
    )
    ax.legend(loc="lower left", bbox_to_anchor=(-0.1, -0.12), fontsize=8)
    fig.tight_layout()
    paths = [out_stem.with_suffix(".png"), out_stem.with_suffix(".svg")]
    for p in paths:
        fig.savefig(p, dpi=120)
    plt.close(fig)
    return paths
