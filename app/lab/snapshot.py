"""What the live lab publishes: an immutable snapshot of the scene and the loop's state.

The loop thread builds a `LabSnapshot` at ~30 Hz (and right after applying commands);
readers (the viser UI, FastAPI) only ever read the last one. `LoopStats` is the loop's own
timing, published through the snapshot.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from controller.capture_region import CaptureRegion
from controller.telemetry import Telemetry

MARKERS = ("cp", "cp_ref", "zmp_des", "zmp_meas", "planned", "f_des", "f_fix")


@dataclass(frozen=True)
class LabSnapshot:
    """What the loop published last: never mutated after publication.

    geom_xpos (ngeom, 3) [m] and geom_xmat (ngeom, 9) in world; markers: name -> (x, y, z) or
    None; support_xy (K, 2) hull of the feet in contact; push_force: world force [N] acting
    now (or None) applied at push_point; info: JSON-able state (GET /api/state); ghost: the
    frame of the what-if or replay on show, in sync with the live time (None: none)."""

    seq: int
    geom_xpos: np.ndarray
    geom_xmat: np.ndarray
    markers: dict[str, tuple[float, float, float] | None]
    support_xy: np.ndarray
    push_force: np.ndarray | None
    push_point: np.ndarray
    pelvis: np.ndarray
    info: dict[str, Any]
    ghost: Any = None  # the what-if ghost's frame to draw (app/lab/whatif.py GhostFrame)
    # (2, 2, 3): per sole (left, right) its centre of pressure [m] and the floor's force [N]
    contacts: np.ndarray | None = None
    # The one-step capture region (controller/capture_region.py) in single support, else None;
    # step_box_xy (4, 2): the stepping QP's box on the step, world corners (None: no QP ran)
    capture: CaptureRegion | None = None
    step_box_xy: np.ndarray | None = None


@dataclass
class LoopStats:
    """Loop timing, owned by the loop thread, published through the snapshot."""

    rtf_window: collections.deque[tuple[float, float]] = field(
        default_factory=lambda: collections.deque(maxlen=40)  # 2 s at 20 Hz
    )
    lag_s: collections.deque[float] = field(default_factory=lambda: collections.deque(maxlen=600))
    tick_s: collections.deque[float] = field(default_factory=lambda: collections.deque(maxlen=2000))
    sim_total_s: float = 0.0
    dropped_sim_s: float = 0.0
    # The solvers' times: the MPC's at each solve (50 Hz), the stepping QP's whenever it ran
    mpc_s: collections.deque[float] = field(default_factory=lambda: collections.deque(maxlen=500))
    stepping_s: collections.deque[float] = field(
        default_factory=lambda: collections.deque(maxlen=2000)
    )

    def rtf(self) -> float:
        """Real-time factor over the window: sim seconds per wall second."""
        w = self.rtf_window
        if len(w) < 2:
            return 0.0
        (w0, s0), (w1, s1) = w[0], w[-1]
        return (s1 - s0) / (w1 - w0) if w1 > w0 else 0.0


def settings_json(settings: dict[str, Any]) -> dict[str, Any]:
    """Episode settings for JSON: the overrides as {key: value}, as the reports write them."""
    out = dict(settings)
    if "overrides" in out:
        out["overrides"] = dict(out["overrides"])
    return out


def markers(
    tel: Telemetry | None, planned_landing: tuple[int, tuple[float, float]] | None
) -> dict[str, tuple[float, float, float] | None]:
    """The scene's markers (MARKERS) on the floor, None where there is nothing to show;
    `planned`: the landing as planned when the current step began (shown in its SSP)."""

    def at(xy: Any, z: float = 0.0) -> tuple[float, float, float] | None:
        if xy is None:
            return None
        a = np.asarray(xy, dtype=float)
        if not np.all(np.isfinite(a)):
            return None
        return (float(a[0]), float(a[1]), z)

    if tel is None or tel.step_index < 0:
        return {k: None for k in MARKERS}
    planned = None
    if tel.phase == "ssp" and planned_landing is not None:
        k_planned, xy = planned_landing
        planned = xy if k_planned == tel.step_index else None
    return {
        "cp": at(tel.cp_xy),
        "cp_ref": at(tel.cp_ref_xy),
        "zmp_des": at(tel.zmp_des_xy),
        "zmp_meas": at(tel.zmp_meas_xy),
        "planned": at(planned),
        "f_des": at(tel.f_des_xy) if tel.phase == "ssp" else None,
        "f_fix": at(tel.f_fix_xy) if tel.phase == "ssp" else None,
    }


def budget_info(
    stats: LoopStats, control_dt_s: float, mpc_failures: dict[str, int]
) -> dict[str, Any]:
    """The real-time budget for /api/state and the UI's panel: solver times (p50, p99, max
    over the last ~10 s), the tick's share of its budget (sim time per tick), RTF, dropped
    sim time, MPC failures by status. (~0.3 ms: the loop calls it at BUDGET_HZ, not per
    snapshot.)"""

    def pcts(values: Any, scale: float) -> list[float | None]:
        if len(values) == 0:
            return [None, None, None]
        return [float(v) * scale for v in np.percentile(np.fromiter(values, float), (50, 99, 100))]

    mpc = pcts(stats.mpc_s, 1e3)
    stepping = pcts(stats.stepping_s, 1e6)
    ticks = np.fromiter(stats.tick_s, float)
    share = pcts(ticks, 1.0 / control_dt_s)
    return {
        "mpc_ms_p50": mpc[0],
        "mpc_ms_p99": mpc[1],
        "mpc_ms_max": mpc[2],
        "stepping_us_p50": stepping[0],
        "stepping_us_p99": stepping[1],
        # the mean is what decides the real-time factor; p99 falls on the MPC's ticks (1 in 40)
        "tick_share_mean": float(ticks.mean() / control_dt_s) if len(ticks) else None,
        "tick_share_p50": share[0],
        "tick_share_p99": share[1],
        "tick_share_max": share[2],
        "realtime_factor": stats.rtf(),
        "dropped_sim_s": stats.dropped_sim_s,
        "mpc_failures": dict(mpc_failures),
    }
