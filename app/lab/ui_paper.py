"""Paper mode in the lab's browser UI: Fig. 3(a) and Fig. 4(a) at one click, drawn as the paper
draws them, with the paper's numbers beside ours.

One click submits a `PaperCommand` (app/lab/commands.py): a new episode built as `pushlab run
--scenario paper-fig3a|paper-fig4a` builds it (the in-place protocol, 225 N × 0.2 s toward −x
at 70 % / 30 % of step 4's SSP left; Fig. 4(a) with the DSP scaler), so the lab shows the
very run the CLI reports, and a ghost beside it (Fig. 4(a): the DSP scaler off, the paper's
"could not maintain the balance when the DSP scaler is not used"). The plots follow the
paper's panels: (a, upper) p_x^ref, desired p_x, ΔF_x,1 and ξ_err,x; (lower) the foot x
trajectories, F_x^des and T_ssp^opt; for 4(a) also F_x^opt against F_x,fix^opt, the scale
factor s and the SSP flag. Numbers: the paper's text (Section VI) beside this run's.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import viser
import viser.uplot

from app.lab.commands import PaperCommand
from app.lab.loop import Lab

PAPER_PLOT_PERIOD_S = 1.0  # the paper plots hold a whole episode: redrawn once a second
# What the paper's text says of each figure (Section VI): (quantity, the paper's words).
PAPER_NUMBERS = {
    "3a": (
        ("push", "225 N × 0.2 s toward −x at 5.9 s (5th SSP, left support, 70 % left)"),
        ("outcome", "recovered: ZMP control and two backward steps"),
        ("ΔF_x,1", "generated when p_x hits its bound (plotted, no number given)"),
        ("T_ssp^opt", "optimised online (plotted, no number given)"),
        ("ghost", "— (the paper shows the proposed method alone)"),
    ),
    "4a": (
        ("push", "225 N × 0.2 s toward −x at ≈ 6.2 s (30 % of the SSP left)"),
        ("F_x^opt − F_x,fix^opt", "about 2 cm"),
        ("next DSP", "0.14 s: 52 % less than the nominal 0.3 s"),
        ("ghost", "without the DSP scaler the robot could not maintain its balance"),
    ),
}


def _filled(a: np.ndarray) -> np.ndarray:
    """NaN (a signal that does not exist then, e.g. F_opt outside the SSP) held at its last
    value, and 0 before its first: uPlot wants numbers."""
    a = np.asarray(a, dtype=float).copy()
    bad = ~np.isfinite(a)
    if bad.all():
        return np.zeros_like(a)
    idx = np.where(~bad, np.arange(len(a)), 0)
    np.maximum.accumulate(idx, out=idx)
    out = a[idx]
    first = int(np.argmax(~bad))
    out[:first] = a[first]
    return out


class PaperUi:
    """The Paper tab."""

    def __init__(
        self,
        server: viser.ViserServer,
        lab: Lab,
        submit: Callable[[Any], None],
        set_md: Callable[[Any, str], None],
        whatif: Any,
    ) -> None:
        self.server, self.lab, self._submit, self._set_md = server, lab, submit, set_md
        self.whatif = whatif
        self._last_plot = 0.0
        self._plotted_n = -1

    def build(self) -> None:
        gui = self.server.gui
        gui.add_markdown(
            "The paper's experiments, as `pushlab run --scenario paper-fig3a|paper-fig4a` "
            "runs them (a new episode: 14 steps in place, proposed method). The ghost: the "
            "*Compare with* choice of the Push tab; Fig. 4(a) without one compares with the "
            "DSP scaler off."
        )
        self.run3a = gui.add_button("Run Fig. 3(a)")
        self.run4a = gui.add_button("Run Fig. 4(a) (DSP scaler)")
        self.run3a.on_click(lambda e: self._run("3a"))
        self.run4a.on_click(lambda e: self._run("4a"))
        self.numbers = gui.add_markdown("")
        self.plots = {
            "upper": self._plot(
                "(a) upper: p_x^ref, p_x, ΔF_x,1, ξ_err,x [m]",
                ("p_x ref", "p_x (MPC)", "ΔF_x,1", "ξ_err,x"),
                ("#ff7f0e", "#1f77b4", "#9467bd", "#d62728"),
            ),
            "feet": self._plot(
                "(a) lower: foot x trajectories and F_x^des [m]",
                ("left foot x", "right foot x", "F_x des"),
                ("#d62728", "#1f77b4", "#2ca02c"),
            ),
            "timing": self._plot(
                "T_ssp^opt [s], scale factor s, SSP flag",
                ("T_ssp opt", "s", "SSP flag"),
                ("#d62728", "#2ca02c", "#444444"),
            ),
            "fix": self._plot(
                "4(a): F_x^opt and F_x,fix^opt [m]",
                ("F_x opt", "F_x,fix opt"),
                ("#d62728", "#222222"),
            ),
        }

    def _plot(self, title: str, labels: tuple[str, ...], colors: tuple[str, ...]) -> Any:
        series = [viser.uplot.Series(label="t [s]")] + [
            viser.uplot.Series(label=lab, stroke=col, width=1.5)
            for lab, col in zip(labels, colors, strict=True)
        ]
        empty = np.zeros(2)
        return self.server.gui.add_uplot(
            data=tuple(empty for _ in series),
            series=tuple(series),
            title=title,
            scales={"x": viser.uplot.Scale(time=False)},
            aspect=1.8,
        )

    def _run(self, figure: str) -> None:
        cw = self.whatif.compare_with()
        self._submit(PaperCommand(figure, cw))  # type: ignore[arg-type]

    def update(self, info: dict[str, Any]) -> None:
        figure = info.get("paper")
        if figure is None:
            self._set_md(self.numbers, "No paper run in this episode.")
            return
        ring = self.lab.paper_ring()
        self._set_md(self.numbers, numbers_markdown(figure, info, ring))
        now = time.perf_counter()
        if now - self._last_plot < PAPER_PLOT_PERIOD_S:
            return
        self._last_plot = now
        t = ring["t"]
        if len(t) < 2 or len(t) == self._plotted_n:
            return
        self._plotted_n = len(t)
        f = {k: _filled(v) for k, v in ring.items()}
        self.plots["upper"].data = (t, f["zmp_ref_x"], f["zmp_des_x"], f["df1_x"], f["cp_err_x"])
        self.plots["feet"].data = (t, f["foot_l_x"], f["foot_r_x"], f["f_des_x"])
        self.plots["timing"].data = (t, f["t_ssp_opt_s"], f["dsp_s"], f["ssp_flag"])
        self.plots["fix"].data = (t, f["f_opt_x"], f["f_fix_x"])


def paper_ours(figure: str, info: dict[str, Any], ring: dict[str, np.ndarray]) -> dict[str, str]:
    """This run's numbers for the rows of PAPER_NUMBERS[figure]."""
    push = next((p for p in info["pushes"] if p["source"] == "paper"), None)
    ghost = (info.get("whatif") or {}).get("current")
    out: dict[str, str] = {}
    if push is not None:
        out["push"] = (
            f"{push['force_n']:g} N × {push['duration_s']:g} s at {push['start_s']:.2f} s "
            f"(step {push['step_index_at_start']})"
        )
        tail = f"{push['steps_taken']} step(s) until the CP is back within 3 cm"
        if push["outcome"] == "fell":
            out["outcome"] = f"fell at {push['fell_at_s']:.2f} s"
        else:
            out["outcome"] = f"{push['outcome']}; {tail}"
        dsp = push.get("min_dsp_s")
        nominal = float(info["settings"]["t_dsp_s"])
        if dsp is not None:
            out["next DSP"] = f"{dsp:.3f} s ({100 * (1 - dsp / nominal):.0f} % less)"
    t = ring.get("t", np.zeros(0))
    if push is not None and len(t):
        after = t >= push["start_s"]
        df1 = ring["df1_x"][after]
        if np.isfinite(df1).any():
            lo, hi = 100 * float(np.nanmin(df1)), 100 * float(np.nanmax(df1))
            out["ΔF_x,1"] = f"from {lo:.1f} to {hi:.1f} cm"
        tss = ring["t_ssp_opt_s"][after]
        if np.isfinite(tss).any():
            out["T_ssp^opt"] = f"{float(np.nanmin(tss)):.3f} … {float(np.nanmax(tss)):.3f} s"
        err = np.abs(ring["f_opt_x"] - ring["f_fix_x"])[after]
        if np.isfinite(err).any():
            out["F_x^opt − F_x,fix^opt"] = f"up to {100 * float(np.nanmax(err)):.1f} cm"
    if ghost is not None:
        g = ghost.get("outcome") or {}
        state = ghost["status"]
        verdict = (
            f"fell at {ghost['fell_at_s']:.2f} s"
            if ghost.get("fell_at_s") is not None
            else str(g.get("outcome", state))
        )
        out["ghost"] = f"{ghost['label']}: {verdict} ({state})"
    return out


def numbers_markdown(figure: str, info: dict[str, Any], ring: dict | None = None) -> str:
    rows = PAPER_NUMBERS[figure]
    ours = paper_ours(figure, info, ring if ring is not None else {})
    lines = [f"| Fig. {figure[0]}({figure[1]}) | paper | this run |", "|---|---|---|"]
    for key, theirs in rows:
        lines.append(f"| {key} | {theirs} | {ours.get(key, '…')} |")
    return "\n".join(lines)
