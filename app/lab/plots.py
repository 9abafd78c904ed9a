"""The lab's plot history: a few seconds of decimated telemetry in a lock-guarded ring.

The loop thread writes a row every `LabConfig.ring_every_ticks` ticks and one entry per
finished step; readers (the viser UI, FastAPI) take a copy with `read()`, oldest first.
"""

from __future__ import annotations

import collections
import threading
from typing import Any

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


# One row of a push's trace, live or ghost (app/lab/whatif.py), every ROW ticks from its start:
# the what-if plots overlay the two runs on the push's own time axis.
TRACE_COLUMNS = ("tick", "t", "cp_x", "cp_y", "cp_ref_x", "cp_ref_y", "zmp_des_x", "zmp_des_y")


def ghost_row(tick: int, tel: Telemetry) -> tuple[float, ...]:
    """A TRACE_COLUMNS row of `tel` at control tick `tick`."""
    return (float(tick), tel.time_s, *tel.cp_xy.tolist(), *tel.cp_ref_xy.tolist(),
            *tel.zmp_des_xy.tolist())  # fmt: skip


# Paper mode (the Paper tab): the signals of the paper's Fig. 3(a) and 4(a), in x, at 100 Hz.
PAPER_COLUMNS = (
    "t", "zmp_ref_x", "zmp_des_x", "df1_x", "cp_err_x", "foot_l_x", "foot_r_x", "f_des_x",
    "f_opt_x", "f_fix_x", "t_ssp_opt_s", "dsp_s", "ssp_flag",
)  # fmt: skip
PAPER_ROWS = 3000  # 30 s at 100 Hz: the 14-step walk (~15 s) and its settling


class PaperRing:
    """One paper episode's PAPER_COLUMNS rows (NaN where a signal does not exist, e.g. F_opt
    outside the SSP), written by the loop thread, read by the UI."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._rows = np.full((PAPER_ROWS, len(PAPER_COLUMNS)), np.nan)
        self._n = 0
        self._sites: tuple[int, int] | None = None

    def clear(self) -> None:
        with self._lock:
            self._rows[:] = np.nan
            self._n = 0

    def add(self, tel: Telemetry, sim: Any) -> None:
        if self._sites is None:
            self._sites = (sim.model.site("l_sole_site").id, sim.model.site("r_sole_site").id)
        left, right = self._sites
        nan = float("nan")
        row = (
            tel.time_s,
            tel.zmp_ref_xy[0],
            tel.zmp_des_xy[0],
            tel.df_xy[0, 0],
            tel.cp_xy[0] - tel.cp_ref_xy[0],
            sim.data.site_xpos[left, 0],
            sim.data.site_xpos[right, 0],
            nan if tel.f_des_xy is None or tel.phase != "ssp" else tel.f_des_xy[0],
            nan if tel.f_opt_xy is None else tel.f_opt_xy[0],
            nan if tel.f_fix_xy is None or tel.phase != "ssp" else tel.f_fix_xy[0],
            nan if tel.t_ssp_opt_s is None else tel.t_ssp_opt_s,
            tel.dsp_s,
            1.0 if tel.phase == "ssp" else 0.0,
        )
        with self._lock:
            if self._n < PAPER_ROWS:
                self._rows[self._n] = row
                self._n += 1

    def read(self) -> dict[str, np.ndarray]:
        with self._lock:
            rows = self._rows[: self._n].copy()
        return {name: rows[:, i] for i, name in enumerate(PAPER_COLUMNS)}
