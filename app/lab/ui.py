"""The lab in the browser: a viser server drawing the lab's snapshots and queueing commands.

What it shows: TOCABI from the model's own geoms (one batched mesh per unit primitive), the
floor, the support polygon of the feet in contact, measured / reference CP, desired /
measured ZMP, the planned / adjusted / frozen next footstep, the push as an arrow scaled by
its force while it acts (and a faint preview of the push about to be sent), and the paper's
push-direction convention drawn on the floor.

Why this shape: GUI callbacks run in viser's thread pool, so they only *submit* commands to
the `Lab` (it drains them between ticks); the scene and the status are drawn by one UI thread
from the lab's immutable snapshot (published at ~30 Hz), at FRAME_HZ. The GUI lives on
`server.gui`, so every browser shares it and sees the same robot; the camera is per client.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any, Literal

import numpy as np
import viser
import viser.uplot

from app.core.pushes import PushError, push_direction_xy
from app.core.session import T_DSP_RANGE_S
from app.lab.commands import (
    SPEED_MAX,
    SPEED_MIN,
    ConfigCommand,
    PlayCommand,
    PushCommand,
    ResetCommand,
    SpeedCommand,
    StepCommand,
    WalkCommand,
)
from app.lab.drag_push import DragPush
from app.lab.loop import Lab
from app.lab.scene import closed_loop_segments, robot_geom_batches, unit_mesh
from app.lab.scene_capture import CaptureScene
from app.lab.snapshot import LabSnapshot
from app.lab.ui_budget import BudgetUi
from app.lab.ui_camera import CameraUi
from app.lab.ui_paper import PaperUi
from app.lab.ui_push_form import PushFormUi
from app.lab.ui_whatif import WhatIfUi
from controller.footsteps import StepLimits
from controller.methods import method_names, method_spec

log = logging.getLogger(__name__)

# Scene frames per second sent to the browsers. 20, not 30: every frame costs the UI thread,
# viser's websocket thread and the browser's renderer, and with one software-rendered
# (headless) Chromium on the same 2 cores that came out of the simulation's time (15 Hz
# measured no better than 20 in `pushlab bench --lab`).
FRAME_HZ = 20.0
STATUS_HZ = 5.0
ARROW_M_PER_N = 0.002  # push arrow length per newton (225 N -> 0.45 m)
ARROW_MAX_M = 1.5
SUPPORT_SEGMENTS = 8  # the hull of two soles has at most 8 edges
MARKER_COLORS = {
    "cp": (220, 30, 30),
    "cp_ref": (255, 150, 150),
    "zmp_des": (20, 170, 60),
    "zmp_meas": (30, 90, 230),
}
STEP_COLORS = {"planned": (170, 170, 170), "f_des": (240, 200, 0), "f_fix": (255, 110, 0)}
TIMING_OPTIONS = ("now", "at SSP fraction remaining")
APPLY_OPTIONS = ("now (fresh robot, standing)", "at next reset")
LEGEND = (
    "**Scene**: CP measured <span style='color:#dc1e1e'>●</span> / reference "
    "<span style='color:#ff9696'>●</span>; ZMP desired <span style='color:#14aa3c'>●</span> / "
    "measured <span style='color:#1e5ae6'>●</span>; support polygon (blue line); next footstep "
    "planned (grey) / adjusted (yellow) / frozen (orange); push (red arrow); **capture "
    "region** (green outline: landings that stop the robot in one step; thick dark green: "
    "those inside the stepping QP's step box, grey); sole forces (orange arrows). A what-if's "
    "**ghost** is the translucent violet robot, its CP, ZMP and footstep the same colours, "
    "translucent."
)


class LabUi:
    """viser server + GUI + one drawing thread for a `Lab`."""

    def __init__(
        self,
        lab: Lab,
        host: str = "127.0.0.1",
        port: int = 8080,
        api_url: str | None = None,
    ) -> None:
        self.lab = lab
        self.api_url = api_url
        self.server = viser.ViserServer(host=host, port=port, label="pushlab", verbose=False)
        self.port = self.server.get_port()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_seq = -1
        self._last_status = 0.0
        self._last_recordings = 0.0
        self._status_cache: dict[str, str] = {}
        self.update_errors: dict[str, int] = {}  # "part: error" -> times (see _guarded)
        self._geoms = robot_geom_batches(lab.session.sim.model)
        self.whatif = WhatIfUi(self.server, lab, self._geoms, self._submit, self._set_md)
        self.paper = PaperUi(self.server, lab, self._submit, self._set_md, self.whatif)
        self.push_form = PushFormUi(self.server)
        self.drag = DragPush(
            self.server,
            lab.session.sim.model,
            self._geoms,
            self._submit,
            self._set_md,
            lambda: float(self.duration.value),
        )
        self.camera = CameraUi(self.server)
        self.capture = CaptureScene(self.server)
        self.budget = BudgetUi(self.server)
        self._build_scene()
        self._build_gui()

    # -- lifecycle ---------------------------------------------------------------------------
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="pushlab-ui", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        self.server.stop()

    def _submit(self, command: Any, source: str = "gui") -> None:
        try:
            self.lab.submit(command, source=source)
        except (PushError, ValueError) as exc:
            self._set_md(self.gui_message, f"**Refused:** {exc}")

    # -- scene -------------------------------------------------------------------------------
    def _build_scene(self) -> None:
        scene = self.server.scene
        scene.set_up_direction("+z")
        # No shadow maps: they render the scene once more per light, and in a software-
        # rendered browser on the lab's own 2 cores that frame time comes out of the sim's.
        scene.configure_default_lights(enabled=True, cast_shadow=False)
        scene.add_grid(
            "/floor",
            width=8.0,
            height=8.0,
            cell_size=0.1,
            section_size=1.0,
            cell_color=(150, 150, 150),
            section_color=(90, 90, 90),
            plane_color=(175, 180, 186),
            plane_opacity=1.0,
        )
        snap = self.lab.snapshot
        poses = self._geoms.poses(snap.geom_xpos, snap.geom_xmat)
        self.robot: dict[str, Any] = {}
        for b in self._geoms.batches:
            mesh = unit_mesh(b.kind)
            pos, quat = poses[b.kind]
            self.robot[b.kind] = scene.add_batched_meshes_simple(
                f"/robot/{b.kind}",
                mesh.vertices,
                mesh.faces,
                batched_wxyzs=quat,
                batched_positions=pos,
                batched_scales=b.scale,
                batched_colors=b.rgb,
                lod="off",
            )
        sphere = unit_mesh("sphere")
        self.points = scene.add_batched_meshes_simple(
            "/markers/points",
            sphere.vertices,
            sphere.faces,
            batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (len(MARKER_COLORS), 1)),
            batched_positions=np.zeros((len(MARKER_COLORS), 3)),
            batched_scales=np.zeros((len(MARKER_COLORS), 3)),
            batched_colors=np.array(list(MARKER_COLORS.values()), dtype=np.uint8),
            cast_shadow=False,
            lod="off",
        )
        box = unit_mesh("box")
        self.steps = scene.add_batched_meshes_simple(
            "/markers/footsteps",
            box.vertices,
            box.faces,
            batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (len(STEP_COLORS), 1)),
            batched_positions=np.zeros((len(STEP_COLORS), 3)),
            batched_scales=np.zeros((len(STEP_COLORS), 3)),
            batched_colors=np.array(list(STEP_COLORS.values()), dtype=np.uint8),
            opacity=0.55,
            cast_shadow=False,
            lod="off",
        )
        self.support = scene.add_line_segments(
            "/markers/support",
            closed_loop_segments(snap.support_xy, SUPPORT_SEGMENTS, z=0.006),
            colors=(0, 140, 255),
            thickness=0.008,
        )
        self.arrow = scene.add_arrows(
            "/push/arrow",
            np.array([[[0.0, 0.0, 1.0], [0.0, 0.0, 1.01]]]),
            colors=(230, 40, 20),
            shaft_radius=0.018,
            head_radius=0.045,
            head_length=0.09,
            visible=False,
        )
        self.preview = scene.add_arrows(
            "/push/preview",
            np.array([[[0.0, 0.0, 1.0], [0.0, 0.0, 1.01]]]),
            colors=(250, 170, 150),
            shaft_radius=0.006,
            head_radius=0.02,
            head_length=0.05,
        )
        # The direction convention on the floor, around where the robot starts.
        for deg in (0, 90, 180, 270):
            d = push_direction_xy(deg)
            tip = np.array([*(0.75 * d), 0.005])
            scene.add_arrows(
                f"/convention/arrow_{deg}",
                np.array([[[*(0.45 * d), 0.005], tip]]),
                colors=(120, 120, 140),
                shaft_radius=0.004,
                head_radius=0.015,
                head_length=0.04,
            )
            scene.add_label(
                f"/convention/label_{deg}", f"push θ={deg}°", position=(tip[0], tip[1], tip[2])
            )
        self.whatif.build_scene()
        self.drag.build_scene(self.robot)
        self.capture.build()

    def _draw(self, snap: LabSnapshot) -> None:
        poses = self._geoms.poses(snap.geom_xpos, snap.geom_xmat)
        with self.server.atomic():
            for kind, handle in self.robot.items():
                pos, quat = poses[kind]
                handle.batched_positions = pos
                handle.batched_wxyzs = quat
            pos = np.zeros((len(MARKER_COLORS), 3), dtype=np.float32)
            scale = np.zeros((len(MARKER_COLORS), 3), dtype=np.float32)
            for i, name in enumerate(MARKER_COLORS):
                p = snap.markers.get(name)
                if p is not None:
                    pos[i] = (p[0], p[1], 0.012)  # just above the floor plane
                    scale[i] = 0.022 if name.startswith("cp") else 0.017
            self.points.batched_positions = pos
            self.points.batched_scales = scale
            pos = np.zeros((len(STEP_COLORS), 3), dtype=np.float32)
            scale = np.zeros((len(STEP_COLORS), 3), dtype=np.float32)
            for i, name in enumerate(STEP_COLORS):
                p = snap.markers.get(name)
                if p is not None:
                    pos[i] = (p[0], p[1], 0.004 + 0.002 * i)
                    scale[i] = (0.15, 0.065, 0.001)
            self.steps.batched_positions = pos
            self.steps.batched_scales = scale
            self.support.points = closed_loop_segments(snap.support_xy, SUPPORT_SEGMENTS, z=0.006)
            if snap.push_force is not None:
                f = snap.push_force
                norm = float(np.linalg.norm(f))
                length = min(ARROW_MAX_M, ARROW_M_PER_N * norm)
                head = snap.push_point
                tail = head - f / max(norm, 1e-9) * length
                self.arrow.points = np.array([[tail, head]])
                self.arrow.visible = True
            elif self.arrow.visible:
                self.arrow.visible = False
            self._draw_preview(snap)
            self.whatif.draw(snap)
            self.capture.draw(snap)
        self.drag.draw(snap)

    def _draw_preview(self, snap: LabSnapshot) -> None:
        d = push_direction_xy(float(self.direction.value))
        length = min(ARROW_MAX_M, ARROW_M_PER_N * float(self.force.value))
        head = snap.push_point + np.array([0.0, 0.0, 0.25])
        tail = head - np.array([*d, 0.0]) * max(length, 0.05)
        self.preview.points = np.array([[tail, head]])

    def _follow(self, snap: LabSnapshot) -> None:
        if self.follow.value:
            self.camera.follow_robot(snap.pelvis)
        else:
            self.camera.track(snap.pelvis)

    # -- GUI ---------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.server.gui
        info = self.lab.snapshot.info
        # GUI input handles are typed Any here: mypy reads viser's generic `value` property
        # as read-only, but assigning it is the documented way to sync a value to clients.
        self.method: Any
        self.dsp: Any
        self.t_dsp: Any
        self.speed: Any
        self.status = gui.add_markdown("starting…")
        self.fall_reset = gui.add_button("Reset now (the robot fell)", visible=False)
        self.fall_reset.on_click(lambda e: self._submit(ResetCommand("reset after a fall")))
        self.gui_message = gui.add_markdown("")
        tabs = gui.add_tab_group()

        with tabs.add_tab("Push"):
            self.force = gui.add_slider("Force [N]", 0.0, 1000.0, 5.0, 150.0)
            self.direction = gui.add_slider(
                "Direction θ [deg]",
                0.0,
                355.0,
                5.0,
                90.0,
                hint="force = F (sin θ, −cos θ, 0): 90° toward +x, 270° toward −x, 0° toward −y",
            )
            gui.add_markdown(
                "θ follows the paper: F (sin θ, −cos θ, 0) — **90° pushes toward +x** (from "
                "behind), 270° toward −x, 0° toward −y. Drawn on the floor; the pink arrow "
                "previews the push."
            )
            self.duration = gui.add_slider("Duration [s]", 0.05, 1.0, 0.05, PushCommand.duration_s)
            self.timing = gui.add_dropdown("Timing", TIMING_OPTIONS, initial_value="now")
            self.remaining = gui.add_slider(
                "SSP remaining (fraction)", 0.05, 1.0, 0.05, PushCommand.remaining_fraction
            )
            self.push_form.build()
            self.whatif.build_controls()
            self.impulse = gui.add_markdown("")
            self.push_button = gui.add_button("Push", color="red")
            self.last_push = gui.add_markdown("Last push: none yet")
            self.drag.build_controls()
            self.whatif.build_results()
        for h in (
            self.force,
            self.duration,
            self.push_form.profile,
            self.push_form.delta_v,
        ):
            h.on_update(lambda e: self._update_impulse())
        self._update_impulse()
        self.push_button.on_click(lambda e: self._on_push())

        with tabs.add_tab("Controller"):
            names = method_names()
            self.method = gui.add_dropdown(
                "Method", names, initial_value=str(info["settings"]["method"])
            )
            self.method_note = gui.add_markdown(method_spec(self.method.value).summary)
            self.dsp = gui.add_checkbox(
                "DSP scaler (eq. 8)", initial_value=bool(info["settings"]["dsp_scaler"])
            )
            self.t_dsp = gui.add_slider(
                "Nominal DSP [s]", *T_DSP_RANGE_S, 0.01, float(info["settings"]["t_dsp_s"])
            )
            self.apply = gui.add_dropdown("Switch takes effect", APPLY_OPTIONS)
            self.controller_note = gui.add_markdown("")
        self.method.on_update(lambda e: self._on_config(e, method=self.method.value))
        self.dsp.on_update(lambda e: self._on_config(e, dsp_scaler=bool(self.dsp.value)))
        self.t_dsp.on_update(lambda e: self._on_config(e, t_dsp_s=float(self.t_dsp.value)))

        lim = StepLimits()
        with tabs.add_tab("Walking"):
            self.walk_mode = gui.add_button_group("Walk", ("In place", "Velocity", "Stop"))
            self.vx = gui.add_slider("vx [m/s]", lim.min_vx_mps, lim.max_vx_mps, 0.02, 0.0)
            self.vy = gui.add_slider("vy [m/s]", -lim.max_vy_mps, lim.max_vy_mps, 0.01, 0.0)
            self.yaw = gui.add_slider(
                "yaw rate [rad/s]", -lim.max_yaw_rate_radps, lim.max_yaw_rate_radps, 0.05, 0.0
            )
            gui.add_markdown(
                "*Velocity* applies the sliders (and follows them while selected); *Stop* "
                "brings the feet together; walking again after a stop starts a new episode."
            )
            self.walk_note = gui.add_markdown("")
        self.walk_mode.on_click(lambda e: self._on_walk(e, str(e.target.value)))
        for h in (self.vx, self.vy, self.yaw):
            h.on_update(lambda e: self._on_velocity(e))

        with tabs.add_tab("Simulation"):
            self.play = gui.add_button_group("Run", ("Play", "Pause"))
            self.step = gui.add_button("Step 10 ms")
            self.reset = gui.add_button("Reset")
            self.speed = gui.add_slider(
                "Speed (×)",
                SPEED_MIN,
                SPEED_MAX,
                0.125,
                float(info["speed"]),
                marks=((0.125, "⅛"), (0.25, "¼"), (0.5, "½"), (1.0, "1")),
            )
            self.follow = self.camera.build_controls()
            self.capture.build_controls()
            self.sim_note = gui.add_markdown("")
        self.play.on_click(
            lambda e: (
                self._submit(PlayCommand(str(e.target.value) == "Play"))
                if e.client is not None
                else None
            )
        )
        self.step.on_click(lambda e: self._submit(StepCommand(20)))
        self.reset.on_click(lambda e: self._submit(ResetCommand("reset from the GUI")))
        self.speed.on_update(
            lambda e: (
                self._submit(SpeedCommand(float(self.speed.value)))
                if e.client is not None
                else None
            )
        )

        with tabs.add_tab("Plots"):
            self.plots = self._build_plots()

        with tabs.add_tab("Paper"):
            self.paper.build()

        with tabs.add_tab("Budget"):
            self.budget.build()

        with tabs.add_tab("Recording"):
            self.recording_md = gui.add_markdown("")
        gui.add_markdown(LEGEND)

    def _build_plots(self) -> dict[str, Any]:
        gui = self.server.gui
        empty = np.zeros(2)

        def plot(title: str, labels: tuple[str, ...], colors: tuple[str, ...]) -> Any:
            series = [viser.uplot.Series(label="t [s]")] + [
                viser.uplot.Series(label=lab, stroke=col, width=1.5)
                for lab, col in zip(labels, colors, strict=True)
            ]
            return gui.add_uplot(
                data=tuple(empty for _ in series),
                series=tuple(series),
                title=title,
                scales={"x": viser.uplot.Scale(time=False)},
                aspect=1.6,
            )

        cp = ("meas", "ref")
        cp_col = ("#dc1e1e", "#ff9696")
        zmp = ("desired", "measured", "lower", "upper")
        zmp_col = ("#14aa3c", "#1e5ae6", "#999999", "#999999")
        out = {
            "cp_x": plot("CP x [m]", cp, cp_col),
            "cp_y": plot("CP y [m]", cp, cp_col),
            "zmp_x": plot("ZMP x [m]", zmp, zmp_col),
            "zmp_y": plot("ZMP y [m]", zmp, zmp_col),
        }
        series = (
            viser.uplot.Series(label="step"),
            viser.uplot.Series(label="T_ssp [s]", stroke="#7b3fe4", width=1.5),
            viser.uplot.Series(label="T_dsp [s]", stroke="#e48a3f", width=1.5),
            viser.uplot.Series(label="s", stroke="#3fa7e4", width=1.5),
        )
        out["steps"] = gui.add_uplot(
            data=tuple(empty for _ in series),
            series=series,
            title="per step: T_ssp, T_dsp, DSP scale s",
            scales={"x": viser.uplot.Scale(time=False)},
            aspect=1.6,
        )
        return out

    # -- callbacks (viser's thread pool: only build and submit commands) ---------------------
    def _update_impulse(self) -> None:
        text = self.push_form.impulse_text(float(self.force.value), float(self.duration.value))
        self._set_md(self.impulse, text)

    def _on_push(self) -> None:
        timing: Literal["now", "ssp"] = "now" if self.timing.value == TIMING_OPTIONS[0] else "ssp"
        try:
            form = self.push_form.fields()
        except PushError as exc:
            self._set_md(self.gui_message, f"**Refused:** {exc}")
            return
        self._submit(
            PushCommand(
                force_n=float(self.force.value),
                direction_deg=float(self.direction.value),
                duration_s=float(self.duration.value),
                timing=timing,
                remaining_fraction=float(self.remaining.value),
                compare_with=self.whatif.compare_with(),
                **form,
            )
        )

    def _on_config(self, event: Any, **change: Any) -> None:
        if event.client is None:  # our own sync from the lab state, not a user's change
            return
        apply: Literal["now", "reset"] = "now" if self.apply.value == APPLY_OPTIONS[0] else "reset"
        self._submit(ConfigCommand(apply=apply, **change))

    def _on_walk(self, event: Any, mode: str) -> None:
        if mode == "In place":
            self._submit(WalkCommand("in_place"))
        elif mode == "Stop":
            self._submit(WalkCommand("stop"))
        else:
            self._submit(self._velocity_command())

    def _on_velocity(self, event: Any) -> None:
        if event.client is not None and self.lab.snapshot.info["walking"]["mode"] == "velocity":
            self._submit(self._velocity_command())

    def _velocity_command(self) -> WalkCommand:
        return WalkCommand(
            "velocity", float(self.vx.value), float(self.vy.value), float(self.yaw.value)
        )

    # -- drawing thread ----------------------------------------------------------------------
    def _run(self) -> None:
        period = 1.0 / FRAME_HZ
        next_t = time.perf_counter()
        while not self._stop.is_set():
            try:
                snap = self.lab.snapshot
                if snap.seq != self._last_seq:
                    self._last_seq = snap.seq
                    self._draw(snap)
                    self._follow(snap)
                now = time.perf_counter()
                if now - self._last_status >= 1.0 / STATUS_HZ:
                    self._last_status = now
                    self._guarded("status", self._update_status, snap.info)
                    self._guarded("what-if panel", self.whatif.update, snap.info)
                    self._guarded("paper panel", self.paper.update, snap.info)
                    self._guarded("budget panel", self.budget.update, snap.info)
                    self._guarded("plots", self._update_plots)
                if now - self._last_recordings >= 2.0:
                    self._last_recordings = now
                    self._guarded("recordings", self._update_recordings, snap.info)
            except Exception:  # noqa: BLE001 — a drawing glitch must not stop the UI
                log.exception("UI update failed")
            next_t += period
            delay = next_t - time.perf_counter()
            if delay < 0:
                next_t = time.perf_counter()
                delay = 0.0
            self._stop.wait(delay)

    def _guarded(self, part: str, update: Any, *args: Any) -> None:
        """One part of the panel's update: a failure there is counted in `update_errors` and
        logged with its traceback the first time it happens, and the other parts update on
        (one panel's bad row must not freeze the status line or the paper's numbers)."""
        try:
            update(*args)
        except Exception as exc:  # noqa: BLE001
            key = f"{part}: {type(exc).__name__}: {exc}"
            seen = self.update_errors.get(key, 0)
            self.update_errors[key] = seen + 1
            if not seen:
                log.exception("UI update of the %s failed", part)

    def _set_md(self, handle: Any, text: str) -> None:
        key = str(id(handle))
        if self._status_cache.get(key) != text:
            self._status_cache[key] = text
            handle.content = text

    def _update_status(self, info: dict[str, Any]) -> None:
        s = info["settings"]
        line = (
            f"**t = {info['time_s']:.2f} s** · episode {info['episode']} · "
            f"{'▶' if info['playing'] else '⏸'} ×{info['speed']:g} · "
            f"real-time factor **{info['realtime_factor']:.2f}** · step {info['step_index']} "
            f"({info['phase']}) · {s['method']}" + (" + DSP scaler" if s["dsp_scaler"] else "")
        )
        failures = info.get("mpc_failures") or {}
        if failures:
            line += " · **MPC failures " + ", ".join(f"{n}× {s}" for s, n in failures.items())
            line += "**"
        if info["fallen"]:
            line += (
                f"\n\n**The robot fell** at t = {info['fell_at_s']:.2f} s ({info['fall_reason']})"
                f" — resetting by itself in {info['auto_reset_in_s'] or 0:.1f} s."
            )
        if info["last_error"]:
            line += f"\n\nLast error: `{info['last_error']}`"
        if info.get("recording_error"):
            line += f"\n\n**Not recording** (the lab runs on): {info['recording_error']}"
        self._set_md(self.status, line)
        if self.fall_reset.visible != bool(info["fallen"]):
            self.fall_reset.visible = bool(info["fallen"])
        self._set_md(self.last_push, _push_text(info["last_push"]))
        pending = info["pending"]
        note = (
            "A switch defines a new episode: *now* restarts with a fresh robot standing (2 s, "
            "then it walks again); *at next reset* waits for Reset or a fall."
        )
        if pending:
            note += f"\n\n**Pending until the next reset:** {pending}"
        self._set_md(self.controller_note, note)
        self._set_md(self.method_note, method_spec(str(self.method.value)).summary)
        # Follow changes made elsewhere (another browser, the REST API).
        if not pending:
            if self.method.value != s["method"]:
                self.method.value = s["method"]
            if bool(self.dsp.value) != bool(s["dsp_scaler"]):
                self.dsp.value = bool(s["dsp_scaler"])
            if abs(float(self.t_dsp.value) - float(s["t_dsp_s"])) > 1e-9:
                self.t_dsp.value = float(s["t_dsp_s"])
        if abs(float(self.speed.value) - float(info["speed"])) > 1e-9:
            self.speed.value = float(info["speed"])
        w = info["walking"]
        self._set_md(
            self.walk_note,
            f"Walking: **{w['mode']}**"
            + (
                f" (vx {w['vx_mps']:g} m/s, vy {w['vy_mps']:g} m/s, yaw {w['yaw_rate_radps']:g}"
                " rad/s)"
                if w["mode"] == "velocity"
                else ""
            ),
        )
        self._set_md(
            self.sim_note,
            f"Real-time factor **{info['realtime_factor']:.2f}** (target ×{info['speed']:g}); "
            f"lag p99 {info['lag_ms_p99']:.1f} ms; tick p50 {info['tick_us_p50']:.0f} µs; "
            f"sim time dropped (slower than real time) {info['dropped_sim_s']:.1f} s.",
        )

    def _update_plots(self) -> None:
        ring = self.lab.ring()
        t = ring["t"]
        if len(t) < 2:
            return
        meas = {}
        for axis in ("x", "y"):
            m = ring[f"zmp_meas_{axis}"].copy()
            # Hold the last measurement where none exists (no foot loaded): uPlot wants numbers.
            bad = ~np.isfinite(m)
            if bad.all():
                m[:] = ring[f"zmp_des_{axis}"]
            elif bad.any():
                idx = np.where(~bad, np.arange(len(m)), 0)
                np.maximum.accumulate(idx, out=idx)
                m = m[idx]
            meas[axis] = m
        p = self.plots
        for axis in ("x", "y"):
            p[f"cp_{axis}"].data = (t, ring[f"cp_{axis}"], ring[f"cp_ref_{axis}"])
            p[f"zmp_{axis}"].data = (
                t,
                ring[f"zmp_des_{axis}"],
                meas[axis],
                ring[f"zmp_lb_{axis}"],
                ring[f"zmp_ub_{axis}"],
            )
        k = ring["step_index"]
        if len(k) >= 1:
            p["steps"].data = (k, ring["step_t_ssp_s"], ring["step_t_dsp_s"], ring["step_dsp_s"])

    def _update_recordings(self, info: dict[str, Any]) -> None:
        recs = self.lab.recordings()
        base = self.api_url.rstrip("/") if self.api_url else ""
        current = info["recording"] or f"not recording ({info.get('recording_error') or 'off'})"
        lines = [f"Current episode: `{current}`", ""]
        earlier = [r for r in recs if not r["current"]][:15]
        if earlier:
            lines.append("Earlier episodes:")
            for r in earlier:
                kb = r["bytes"] / 1024
                link = f"{base}/api/recordings/{r['name']}" if base else None
                lines.append(f"- [{r['name']}]({link}) ({kb:.0f} kB)" if link else f"- {r['name']}")
        lines += [
            "",
            f"Folder: `{self.lab.recordings_dir}`. Open a file with `rerun FILE.rrd` "
            "(or `rerun FILE.rrd --web-viewer`). An episode's file is complete once it ends "
            "(reset, fall reset, switch, or shutdown).",
        ]
        self._set_md(self.recording_md, "\n".join(lines))


def _push_text(p: dict[str, Any] | None) -> str:
    if p is None:
        return "Last push: none yet"
    latency = "" if p["latency_ms"] is None else f", force in sim {p['latency_ms']:.0f} ms after"
    where = p["body"] + (
        ""
        if not any(p["point_m"])
        else " at (" + ", ".join(f"{v:+.2f}" for v in p["point_m"]) + ")"
    )
    return (
        f"Last push #{p['id']} ({p['source']}): {p['force_n']:.0f} N {p['profile']} at "
        f"{p['direction_deg']:.0f}° on the {where} for {p['duration_s']:g} s "
        f"({p['impulse_ns']:.1f} N s, Δv {p['delta_v_mps']:.3f} m/s), t = {p['start_s']:.2f} s — "
        f"**{p['outcome']}**; steps until CP recovered {p['steps_taken']}, max CP error "
        f"{100 * p['max_cp_error_m']:.1f} cm, largest step shift "
        f"{100 * p['max_step_shift_m']:.1f} cm{latency}"
    )
