"""The what-if part of the lab's browser UI: the ghost robot, "compare with", outcomes, replays.

What it shows: the ghost of the other controller (app/lab/whatif.py) as a translucent violet
robot, overlaid on the live one or beside it (a toggle), with its CP, ZMP and footstep
markers in the live markers' colours, translucent; in the Push tab the outcome of both runs
side by side, plots that overlay both from the push on, and the list of this episode's
pushes to replay with another controller. Like the rest of the UI, callbacks only submit
commands (app/lab/commands.py); drawing reads the lab's snapshot and the ghosts' buffers.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import viser
import viser.uplot

from app.lab.commands import CompareCommand, CompareWith, ReplayCommand
from app.lab.loop import Lab
from app.lab.plots import TRACE_COLUMNS
from app.lab.scene import GeomBatches, unit_mesh
from app.lab.snapshot import LabSnapshot
from controller.methods import method_names

GHOST_RGB = (150, 105, 240)  # the ghost robot and its plot lines
GHOST_HEX = "#9669f0"
LIVE_HEX = "#dc1e1e"
GHOST_OPACITY = 0.35
# "beside": 0.9 m to the robot's left (+y), away from the initial camera (at -y)
BESIDE_OFFSET_M = np.array([0.0, 0.9, 0.0])
NONE = "none"
FLIPPED = "same method, DSP scaler flipped"
# The ghost's markers: the live markers' colours (app/lab/ui.py), translucent.
GHOST_POINTS = {"cp": (220, 30, 30), "zmp_des": (20, 170, 60)}
GHOST_STEPS = {"f_des": (240, 200, 0)}
_COL = {name: i for i, name in enumerate(TRACE_COLUMNS)}


# After a choice in this GUI, the lab's state shows the old one until it has applied it: the
# GUI follows the state again only this long after its own last change.
OWN_CHANGE_HOLD_S = 1.5


def compare_options() -> tuple[str, ...]:
    return (NONE, *method_names(), FLIPPED)


def compare_choice(compare: dict[str, Any] | None) -> tuple[str, str] | None:
    """The dropdown option and "--set" text that show the lab's "compare with" (its
    CompareWith fields, as /api/state has them); None where the dropdown cannot say it (the
    live settings themselves, an explicit DSP scaler setting without a method)."""
    if compare is None:
        return NONE, ""
    sets = ", ".join(compare["overrides"]) if compare["overrides"] is not None else ""
    if compare["flip_dsp_scaler"]:
        return FLIPPED, sets
    if compare["method"] is not None:
        return str(compare["method"]), sets
    if compare["dsp_scaler"] is None and sets:
        return NONE, sets  # the live method with other settings
    return None


class WhatIfUi:
    """The ghost in the scene and the what-if controls of the Push tab."""

    def __init__(
        self,
        server: viser.ViserServer,
        lab: Lab,
        geoms: GeomBatches,
        submit: Callable[[Any], None],
        set_md: Callable[[Any, str], None],
    ) -> None:
        self.server, self.lab, self.geoms = server, lab, geoms
        self._submit, self._set_md = submit, set_md
        self._replay_ids: dict[str, int] = {}
        self._plotted: tuple[Any, ...] | None = None
        self._own_change_s = -1e9  # when a browser last changed "compare with" here

    # -- scene ------------------------------------------------------------------------------
    def build_scene(self) -> None:
        scene = self.server.scene
        snap = self.lab.snapshot
        poses = self.geoms.poses(snap.geom_xpos, snap.geom_xmat)
        self.robot: dict[str, Any] = {}
        for b in self.geoms.batches:
            mesh = unit_mesh(b.kind)
            pos, quat = poses[b.kind]
            self.robot[b.kind] = scene.add_batched_meshes_simple(
                f"/ghost/robot/{b.kind}",
                mesh.vertices,
                mesh.faces,
                batched_wxyzs=quat,
                batched_positions=pos,
                batched_scales=b.scale,
                batched_colors=np.tile(np.array(GHOST_RGB, dtype=np.uint8), (len(b.geom), 1)),
                opacity=GHOST_OPACITY,
                cast_shadow=False,
                receive_shadow=False,
                lod="off",
                visible=False,
            )
        sphere, box = unit_mesh("sphere"), unit_mesh("box")
        self.points = scene.add_batched_meshes_simple(
            "/ghost/markers/points",
            sphere.vertices,
            sphere.faces,
            batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (len(GHOST_POINTS), 1)),
            batched_positions=np.zeros((len(GHOST_POINTS), 3)),
            batched_scales=np.zeros((len(GHOST_POINTS), 3)),
            batched_colors=np.array(list(GHOST_POINTS.values()), dtype=np.uint8),
            opacity=0.45,
            cast_shadow=False,
            lod="off",
            visible=False,
        )
        self.steps = scene.add_batched_meshes_simple(
            "/ghost/markers/footsteps",
            box.vertices,
            box.faces,
            batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (len(GHOST_STEPS), 1)),
            batched_positions=np.zeros((len(GHOST_STEPS), 3)),
            batched_scales=np.zeros((len(GHOST_STEPS), 3)),
            batched_colors=np.array(list(GHOST_STEPS.values()), dtype=np.uint8),
            opacity=0.3,
            cast_shadow=False,
            lod="off",
            visible=False,
        )
        self.label = scene.add_label("/ghost/label", "ghost", position=(0.0, 0.0, 1.9))
        self.label.visible = False
        self._shown = False

    def _set_visible(self, visible: bool) -> None:
        if visible == self._shown:
            return
        self._shown = visible
        for h in (*self.robot.values(), self.points, self.steps, self.label):
            h.visible = visible

    def draw(self, snap: LabSnapshot) -> None:
        """Inside the UI's `server.atomic()` block: the ghost's frame, or nothing."""
        frame = snap.ghost
        if frame is None or not self.show.value:
            self._set_visible(False)
            return
        offset = BESIDE_OFFSET_M if self.beside.value else np.zeros(3)
        poses = self.geoms.poses(
            np.asarray(frame.geom_xpos, dtype=np.float64), np.asarray(frame.geom_xmat, np.float64)
        )
        for kind, handle in self.robot.items():
            pos, quat = poses[kind]
            handle.batched_positions = pos + offset
            handle.batched_wxyzs = quat
        pos = np.zeros((len(GHOST_POINTS), 3), dtype=np.float32)
        scale = np.zeros((len(GHOST_POINTS), 3), dtype=np.float32)
        for i, name in enumerate(GHOST_POINTS):
            p = frame.markers.get(name)
            if p is not None:
                pos[i] = (p[0] + offset[0], p[1] + offset[1], 0.014)
                scale[i] = 0.02 if name == "cp" else 0.016
        self.points.batched_positions = pos
        self.points.batched_scales = scale
        p = frame.markers.get("f_des")
        spos = np.zeros((1, 3), dtype=np.float32)
        sscale = np.zeros((1, 3), dtype=np.float32)
        if p is not None:
            spos[0] = (p[0] + offset[0], p[1] + offset[1], 0.012)
            sscale[0] = (0.15, 0.065, 0.001)
        self.steps.batched_positions = spos
        self.steps.batched_scales = sscale
        head = frame.geom_xpos.max(axis=0)
        pelvis = np.asarray(frame.geom_xpos).mean(axis=0)
        self.label.position = (
            float(pelvis[0] + offset[0]),
            float(pelvis[1] + offset[1]),
            float(head[2]) + 0.15,
        )
        if self.label.text != f"ghost: {frame.label}":
            self.label.text = f"ghost: {frame.label}"
        self._set_visible(True)

    # -- GUI (inside the Push tab) ----------------------------------------------------------
    def build_controls(self) -> None:
        """The 'compare with' choice, above the Push button."""
        gui = self.server.gui
        # Typed Any: mypy reads viser's `value` as read-only; assigning it syncs the clients.
        self.compare: Any = gui.add_dropdown(
            "Compare with",
            compare_options(),
            initial_value=NONE,
            hint="what-if: the same push also on this controller, from this episode's own "
            "history of it (a second process), shown as a ghost",
        )
        self.overrides: Any = gui.add_text(
            "  with --set", "", hint="e.g. cp_mpc.w_f=0.001, stepping.w_step=300 (comma-separated)"
        )
        self.compare.on_update(lambda e: self._on_compare(e))
        self.overrides.on_update(lambda e: self._on_compare(e))

    def build_results(self) -> None:
        """Outcomes, replays and the overlay plots, below the Push button."""
        gui = self.server.gui
        self.show = gui.add_checkbox("Show the ghost", initial_value=True)
        self.beside = gui.add_checkbox("Ghost beside (else overlaid)", initial_value=False)
        self.outcome = gui.add_markdown("")
        # Typed Any: mypy reads viser's `value` as read-only; assigning it syncs the clients.
        self.replay_pick: Any
        with gui.add_folder("Replay an earlier push"):
            self.replay_pick = gui.add_dropdown("Push", ("none yet",))
            self.replay_button = gui.add_button("Replay with the 'compare with' controller")
        self.replay_button.on_click(lambda e: self._on_replay())
        with gui.add_folder("What-if plots (from the push on)"):
            self.plots = {
                key: self._overlay_plot(title)
                for key, title in (
                    ("cp_x", "CP x [m]"),
                    ("cp_y", "CP y [m]"),
                    ("zmp_des_x", "desired ZMP x [m]"),
                )
            }

    def _overlay_plot(self, title: str) -> Any:
        series = (
            viser.uplot.Series(label="t − push [s]"),
            viser.uplot.Series(label="live", stroke=LIVE_HEX, width=1.5),
            viser.uplot.Series(label="ghost", stroke=GHOST_HEX, width=1.5, dash=(6, 3)),
        )
        empty = np.zeros(2)
        return self.server.gui.add_uplot(
            data=(empty, empty, empty),
            series=series,
            title=title,
            scales={"x": viser.uplot.Scale(time=False)},
            aspect=2.0,
        )

    def compare_with(self) -> CompareWith | None:
        choice = str(self.compare.value)
        sets = tuple(p.strip() for p in str(self.overrides.value).split(",") if p.strip())
        overrides = sets or None
        if choice == NONE:
            return None if overrides is None else CompareWith(overrides=overrides)
        if choice == FLIPPED:
            return CompareWith(flip_dsp_scaler=True, overrides=overrides)
        return CompareWith(method=choice, overrides=overrides)

    def _on_compare(self, event: Any) -> None:
        if event.client is None:  # set by _follow_compare: the lab has it already
            return
        self._own_change_s = time.monotonic()
        self._submit(CompareCommand(self.compare_with()))

    def _follow_compare(self, compare: dict[str, Any] | None) -> None:
        """Show a "compare with" chosen elsewhere (another browser, PUT /api/config), as the
        Controller tab follows the method."""
        if time.monotonic() - self._own_change_s < OWN_CHANGE_HOLD_S:
            return
        shown = compare_choice(compare)
        if shown is None:
            return
        choice, sets = shown
        if self.compare.value != choice:
            self.compare.value = choice
        if self.overrides.value != sets:
            self.overrides.value = sets

    def _on_replay(self) -> None:
        push_id = self._replay_ids.get(str(self.replay_pick.value))
        if push_id is None:
            return
        self._submit(ReplayCommand(push_id, self.compare_with() or CompareWith()))

    # -- status (the UI thread, at STATUS_HZ) ------------------------------------------------
    def update(self, info: dict[str, Any]) -> None:
        w = info.get("whatif") or {}
        self._follow_compare(w.get("compare"))
        self._set_md(self.outcome, outcome_markdown(info, w.get("current")))
        labels = {}
        for p in reversed(info["pushes"]):
            text = (
                f"#{p['id']} t={p['start_s']:.2f} s {p['force_n']:g} N {p['direction_deg']:g}° "
                f"— {p['outcome']}"
            )
            labels[text] = p["id"]
        if labels and list(labels) != list(self._replay_ids):
            self._replay_ids = labels
            keep = self.replay_pick.value if self.replay_pick.value in labels else None
            self.replay_pick.options = tuple(labels)
            self.replay_pick.value = keep or next(iter(labels))
        self._update_plots(w.get("current"))

    def _update_plots(self, current: dict[str, Any] | None) -> None:
        if current is None:
            return
        ghost = self.lab.whatif.get(int(current["id"]))
        if ghost is None:
            return
        shown = float(current.get("shown_at_s", np.inf))
        g_rows = [r for r in ghost.trace() if r[_COL["t"]] <= shown + 1e-9]
        l_rows = self.lab.push_trace(ghost.job.push_id)
        key = (ghost.id, len(g_rows), len(l_rows))
        if key == self._plotted or not (g_rows or l_rows):
            return
        self._plotted = key
        x, series = overlay(l_rows, g_rows, ghost.job.fork_tick, self.lab.session.sim.dt_s)
        for name, handle in self.plots.items():
            live, gh = series[name]
            handle.data = (x, live, gh)


def overlay(
    live_rows: list[tuple[float, ...]],
    ghost_rows: list[tuple[float, ...]],
    fork_tick: int,
    dt_s: float,
) -> tuple[np.ndarray, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Both traces on one axis, t − (the push's tick) [s], one point per tick either has;
    a run that has no row there holds its nearest earlier one (uPlot wants numbers)."""
    ticks = sorted({int(r[0]) for r in live_rows} | {int(r[0]) for r in ghost_rows})
    x = (np.array(ticks, dtype=float) - fork_tick) * dt_s
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def column(rows: list[tuple[float, ...]], name: str) -> np.ndarray:
        by_tick = {int(r[0]): r[_COL[name]] for r in rows}
        vals = np.full(len(ticks), np.nan)
        last = next(iter(by_tick.values()), 0.0)
        for i, t in enumerate(ticks):
            last = by_tick.get(t, last)
            vals[i] = last
        return vals

    for name in ("cp_x", "cp_y", "zmp_des_x"):
        out[name] = (column(live_rows, name), column(ghost_rows, name))
    return x, out


def _outcome_cell(p: dict[str, Any] | None, fell_at: float | None = None) -> list[str]:
    if p is None:
        return ["—"] * 5
    outcome = str(p["outcome"])
    t_fell = fell_at if fell_at is not None else p.get("fell_at_s")
    if outcome == "fell" and t_fell is not None:
        outcome = f"**fell at t = {t_fell:.2f} s**"
    elif outcome == "recovered":
        outcome = "**recovered**"
    dsp = p.get("min_dsp_s")
    return [
        outcome,
        str(p["steps_taken"]),
        f"{100 * p['max_step_shift_m']:.1f} cm",
        f"{100 * p['max_cp_error_m']:.1f} cm",
        "—" if dsp is None else f"{dsp:.3f} s",
    ]


def outcome_markdown(info: dict[str, Any], current: dict[str, Any] | None) -> str:
    """The two runs' outcomes side by side (live | ghost), and the ghost's state."""
    if current is None:
        return (
            "*What-if*: choose **Compare with**, then Push: the same push also runs on that "
            "controller, from this episode's own history of it."
        )
    live = current.get("live")
    s = current["settings"]
    ep = info.get("episode_settings") or info["settings"]
    live_name = ep["method"] + (" + DSP scaler" if ep["dsp_scaler"] else "")
    rows = ("outcome", "steps taken", "largest step shift", "max CP error", "DSP used")
    a = _outcome_cell(live)
    b = _outcome_cell(current.get("outcome"), current.get("fell_at_s"))
    lines = [
        f"| push #{current['push_id']} | live: {live_name} | ghost: {current['label']} |",
        "|---|---|---|",
        *(f"| {r} | {x} | {y} |" for r, x, y in zip(rows, a, b, strict=True)),
    ]
    status = current["status"]
    extra = [f"{current['kind']}, {status}"]
    if current.get("first_frame_ms") is not None:
        extra.append(f"first ghost frame {current['first_frame_ms']:.0f} ms after the request")
    if status == "catching up":
        extra.append(
            f"its history of this episode at t = {current['history_s']:.1f} s of "
            f"{current['push']['start_s']:.1f} s (choose *Compare with* before pushing, or "
            "reset, to keep it level)"
        )
    elif status not in ("done", "failed"):
        extra.append(f"computed to t = {current['computed_until_s']:.2f} s")
    behind = current.get("shown_behind_live_s")
    if behind and current["kind"] == "what-if":
        extra.append(f"shown {behind:.1f} s behind the live robot (the ghost came late)")
    if current.get("same_as_live") is not None:
        extra.append(f"starts from the live bytes: {'yes' if current['same_as_live'] else 'NO'}")
    if s.get("overrides"):
        extra.append("overrides " + ", ".join(f"{k}={v}" for k, v in s["overrides"].items()))
    text = "\n".join(lines) + "\n\n" + " · ".join(extra)
    if current.get("error"):
        text += f"\n\n**Ghost failed** (the live robot is unaffected): {current['error']}"
    return text
