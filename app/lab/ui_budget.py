"""The Budget tab: is the lab keeping up, and what do the solvers cost?

Shows, from the snapshot's `budget` (app/lab/snapshot.py `budget_info`): the CP-MPC's and
the stepping QP's solve times (p50 / p99 / worst over the last ~10 s), the control tick's
share of its 0.5 ms (p50 / p99 / worst: above 100 % the loop falls behind), the real-time
factor and the sim time dropped so far, and the MPC's failures by solver status; and a plot
of the last minute of those (MPC p99 [ms], tick mean [% of budget], RTF [%]), kept here.
"""

from __future__ import annotations

import collections
from typing import Any

import numpy as np
import viser
import viser.uplot

HISTORY_POINTS = 300  # at the UI's 5 Hz status rate: one minute
PLOT_EVERY_UPDATES = 5  # the plot redrawn at 1 Hz (a message and a redraw in every browser)


def _fmt(value: float | None, digits: int = 2) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def budget_markdown(b: dict[str, Any]) -> str:
    """The panel's table for one `budget_info` dict."""
    failures = b.get("mpc_failures") or {}
    fail = ", ".join(f"{n}× {s}" for s, n in failures.items()) if failures else "none"
    share = {
        k: None if b[k] is None else 100.0 * b[k]
        for k in ("tick_share_mean", "tick_share_p50", "tick_share_p99", "tick_share_max")
    }
    return "\n".join(
        [
            "| | p50 | p99 | worst |",
            "|---|---|---|---|",
            f"| CP-MPC solve [ms] | {_fmt(b['mpc_ms_p50'])} | {_fmt(b['mpc_ms_p99'])} | "
            f"{_fmt(b['mpc_ms_max'])} |",
            f"| stepping QP [µs] | {_fmt(b['stepping_us_p50'], 1)} | "
            f"{_fmt(b['stepping_us_p99'], 1)} | |",
            f"| tick [% of 0.5 ms] | {_fmt(share['tick_share_p50'], 0)} | "
            f"{_fmt(share['tick_share_p99'], 0)} | {_fmt(share['tick_share_max'], 0)} |",
            "",
            f"Tick mean **{_fmt(share['tick_share_mean'], 0)} %** of its 0.5 ms (above 100 % the "
            "loop falls behind real time; p99 is the MPC's ticks, 1 in 40).",
            "",
            f"Real-time factor **{b['realtime_factor']:.2f}**; sim time dropped "
            f"**{b['dropped_sim_s']:.2f} s**; MPC failures this episode: **{fail}**.",
        ]
    )


class BudgetUi:
    """The tab's contents and its rolling history."""

    def __init__(self, server: viser.ViserServer) -> None:
        self.server = server
        self._t: collections.deque[float] = collections.deque(maxlen=HISTORY_POINTS)
        self._rows: collections.deque[tuple[float, float, float]] = collections.deque(
            maxlen=HISTORY_POINTS
        )
        self._last_md = ""
        self._updates = 0

    def build(self) -> None:
        gui = self.server.gui
        self.md = gui.add_markdown("waiting for the first ticks…")
        empty = np.zeros(2)
        series = (
            viser.uplot.Series(label="t [s]"),
            viser.uplot.Series(label="MPC p99 [ms]", stroke="#1f77b4", width=1.5),
            viser.uplot.Series(label="tick mean [% of 0.5 ms]", stroke="#d62728", width=1.5),
            viser.uplot.Series(label="RTF [%]", stroke="#2ca02c", width=1.5),
        )
        self.plot = gui.add_uplot(
            data=tuple(empty for _ in series),
            series=series,
            title="real-time budget (last minute)",
            scales={"x": viser.uplot.Scale(time=False)},
            aspect=1.6,
        )

    def update(self, info: dict[str, Any]) -> None:
        """From the UI thread at its status rate."""
        b = info.get("budget")
        if not b:
            return
        text = budget_markdown(b)
        if text != self._last_md:
            self._last_md = text
            self.md.content = text
        mean = b["tick_share_mean"]
        t = float(info["time_s"])
        if self._t and t < self._t[-1]:  # a new episode: its clock starts again
            self._t.clear()
            self._rows.clear()
        self._t.append(t)
        self._rows.append(
            (
                np.nan if b["mpc_ms_p99"] is None else b["mpc_ms_p99"],
                np.nan if mean is None else 100.0 * mean,
                100.0 * b["realtime_factor"],
            )
        )
        self._updates += 1
        if len(self._t) >= 2 and self._updates % PLOT_EVERY_UPDATES == 0:
            rows = np.nan_to_num(np.array(self._rows))  # uPlot draws nothing once a NaN is in
            self.plot.data = (np.array(self._t), rows[:, 0], rows[:, 1], rows[:, 2])
