"""The lab's plot history: a few seconds of decimated telemetry in a lock-guarded ring.

The loop thread writes a row every `LabConfig.ring_every_ticks` ticks and one entry per
finished step; readers (the viser UI, FastAPI) take a copy with `read()`, oldest first.
"""

from __future__ import annotations

import collections
import threading

import numpy as np

from controller.assets import CONTROL_DT_S
from controller.telemetry import Telemetry

RING_COLUMNS = (
    "t",
    "cp_x",
    "cp_y",
    "cp_ref_x",
    "cp_ref_y",
    "zmp_des_x",
    "zmp_des_y",
    "zmp_meas_x",
    "zmp_meas_y",
    "zmp_lb_x",
    "zmp_lb_y",
    "zmp_ub_x",
    "zmp_ub_y",
    "dsp_s",
)


class PlotRing:
    """`ring_s` sim seconds of RING_COLUMNS rows, one every `every_ticks` control ticks, and
    the last 24 steps' timing (index, T_ssp, T_dsp, DSP scale)."""

    def __init__(self, ring_s: float, every_ticks: int) -> None:
        self._lock = threading.Lock()
        n_rows = int(ring_s / (CONTROL_DT_S * every_ticks))
        self._rows = np.full((n_rows, len(RING_COLUMNS)), np.nan)
        self._n = 0  # rows written in this episode
        self._steps: collections.deque[dict[str, float]] = collections.deque(maxlen=24)

    def add(self, tel: Telemetry) -> None:
        row = (
            tel.time_s,
            *tel.cp_xy,
            *tel.cp_ref_xy,
            *tel.zmp_des_xy,
            *tel.zmp_meas_xy,
            *tel.zmp_lb_xy,
            *tel.zmp_ub_xy,
            tel.dsp_s,
        )
        with self._lock:
            self._rows[self._n % len(self._rows)] = row
            self._n += 1

    def add_step(self, index: int, t_ssp_s: float, t_dsp_s: float, dsp_s: float) -> None:
        with self._lock:
            self._steps.append(
                {"index": float(index), "t_ssp_s": t_ssp_s, "t_dsp_s": t_dsp_s, "dsp_s": dsp_s}
            )

    def clear(self) -> None:
        """A new episode: no rows, no steps."""
        with self._lock:
            self._rows[:] = np.nan
            self._n = 0
            self._steps.clear()

    def read(self) -> dict[str, np.ndarray]:
        """This episode's history, oldest first: one array per RING_COLUMNS name, and
        step_index, step_t_ssp_s, step_t_dsp_s, step_dsp_s."""
        with self._lock:
            n = min(self._n, len(self._rows))
            start = self._n % len(self._rows)
            rows = (
                np.roll(self._rows, -start, axis=0)[-n:]
                if self._n > len(self._rows)
                else self._rows[:n].copy()
            )
            steps = list(self._steps)
        out = {name: rows[:, i].copy() for i, name in enumerate(RING_COLUMNS)}
        for key in ("index", "t_ssp_s", "t_dsp_s", "dsp_s"):
            out[f"step_{key}"] = np.array([s[key] for s in steps], dtype=float)
        return out
