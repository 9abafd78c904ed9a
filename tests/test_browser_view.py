"""What a user sees in the lab (Chromium, 1600 x 1000): the robot framed large by the default
camera, the capture region on the floor in single support, the view presets and the
sole-force toggle, the Budget tab.

The robot's size in the view is computed from the browser's own camera (position, look-at,
field of view, as viser reports them back from the client) and the robot's geoms: the share
of the view's height its bounding box spans."""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.bench.browser import HOW_TO_INSTALL, find_chromium, launch_chromium
from tests.helpers import api_server, free_port, wait_for

pytestmark = pytest.mark.slow

SCREENSHOT_DIR = Path(os.environ.get("PUSHLAB_SCREENSHOT_DIR", "/tmp/pushlab-screenshots"))


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    from app.lab.config import LabConfig
    from app.lab.loop import Lab
    from app.lab.ui import LabUi

    if find_chromium() is None:
        pytest.fail(f"the browser tests need Chromium and found none: {HOW_TO_INSTALL}")
    lab = Lab(LabConfig(recordings_dir=str(tmp_path_factory.mktemp("rec"))))
    lab.start()
    api_port = free_port()
    ui = LabUi(lab, port=free_port(), api_url=f"http://127.0.0.1:{api_port}")
    ui.start()
    from playwright.sync_api import sync_playwright

    with api_server(lab, api_port), sync_playwright() as p:
        ctx = launch_chromium(p, tmp_path_factory.mktemp("chromium-profile"))
        page = ctx.new_page()
        page.set_viewport_size({"width": 1600, "height": 1000})
        page.goto(f"http://127.0.0.1:{ui.port}/")
        page.wait_for_selector("canvas", timeout=30000)
        yield {"lab": lab, "ui": ui, "page": page}
        ctx.close()
    ui.stop()
    lab.stop()


def robot_height_share(ui, lab) -> float:
    """The share of the view's height the robot's geoms span, seen from the (one) client's
    camera: a pinhole projection of every geom centre plus its size."""
    (client,) = ui.server.get_clients().values()
    cam = client.camera
    pos, look = np.asarray(cam.position), np.asarray(cam.look_at)
    fwd = (look - pos) / np.linalg.norm(look - pos)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    snap = lab.snapshot
    robot = lab.session.sim.model.geom_bodyid > 0
    size = lab.session.sim.model.geom_size[robot].max(axis=1)
    pts = snap.geom_xpos[robot]
    ys = []
    for p, r in zip(pts, size, strict=True):
        for dz in (-r, r):
            rel = p + np.array([0.0, 0.0, dz]) - pos
            ys.append((rel @ up) / (rel @ fwd))
    half = math.tan(cam.fov / 2.0)
    return (max(ys) - min(ys)) / (2.0 * half)


def test_the_default_view_frames_the_robot_and_the_capture_region_is_drawn(stack):
    lab, ui, page = stack["lab"], stack["ui"], stack["page"]
    wait_for(lambda: len(ui.server.get_clients()) == 1, 30)
    # In single support of an adjustable step (of the 14 in place).
    wait_for(lambda: lab.state()["step_index"] >= 2, 90)
    # viser's "software WebGL" notice (headless Chromium) covers a corner of the view
    notice = page.locator(".mantine-Notification-root button")
    if notice.count():
        notice.first.click()
    state = wait_for(lambda: (s := lab.state())["capture_region"] is not None and s, 30)
    region = np.array(state["capture_region"]["region_xy"])
    assert len(region) >= 4
    assert state["capture_region"]["capturable_in_reach"] is True  # an unpushed step
    time.sleep(1.5)  # a few frames
    SCREENSHOT_DIR.mkdir(parents=True, exist_ok=True)
    shot = SCREENSHOT_DIR / "lab-view.png"

    def region_drawn() -> bool:
        seg = ui.capture.region.points  # the scene's outline, not collapsed onto a point
        return bool(np.ptp(seg[:, :, 0]) > 0.1 and np.ptp(seg[:, :, 1]) > 0.1)

    wait_for(region_drawn, 30)
    time.sleep(0.15)  # the browser renders the frame
    page.screenshot(path=str(shot))
    assert shot.stat().st_size > 30_000
    share = robot_height_share(ui, lab)
    # viser's default (75° from ~2.6 m) showed it at ~0.4 of the height; MuJoCo's 45° from
    # ~2.9 m at ~0.7.
    (client,) = ui.server.get_clients().values()
    framing = (
        f"share {share:.3f}, client fov {math.degrees(float(client.camera.fov)):.1f} deg, "
        f"position {np.round(client.camera.position, 2).tolist()}, look at "
        f"{np.round(client.camera.look_at, 2).tolist()}, "
        f"pelvis {np.round(lab.snapshot.pelvis, 2).tolist()}, "
        f"camera ui seen {ui.camera._seen}, ui update errors {dict(ui.update_errors)}"
    )

    # The paper's push (225 N toward -x at 70 % of the SSP left): the region while it acts.
    from app.lab.commands import PushCommand

    assert lab.submit(PushCommand(225.0, 270.0, 0.2, "ssp", 0.7)).wait(10.0)
    wait_for(lambda: lab.state()["push_active"] and region_drawn(), 30)
    page.screenshot(path=str(SCREENSHOT_DIR / "lab-view-push.png"))
    # Was flaky (0.45: the client kept viser's own first pose, from -x at floor height) until
    # the camera followed the browser's reports instead of viser's mirror (app/lab/ui_camera.py).
    assert share > 0.55, framing


def test_view_presets_move_the_camera_and_the_contact_toggle_hides_the_arrows(stack):
    lab, ui, page = stack["lab"], stack["ui"], stack["page"]
    page.get_by_role("tab", name="Simulation").click()
    (client,) = ui.server.get_clients().values()

    seen: list = []

    def side_view() -> bool:
        pos, look = np.asarray(client.camera.position), np.asarray(client.camera.look_at)
        d = pos - look
        seen[:] = [pos, look]
        return abs(d[0]) < 0.2 and d[1] < -2.5

    def click_until(button: str, done: Any) -> None:
        # A click on the software-rendered page under load is sometimes lost (seen in about
        # one run in four: the camera never moved); a user clicks again.
        for _ in range(3):
            page.get_by_role("button", name=button, exact=True).click()
            try:
                wait_for(done, 15)
                return
            except AssertionError:
                continue
        raise AssertionError(f"{button}: camera at {seen}")

    click_until("Side", side_view)
    page.screenshot(path=str(SCREENSHOT_DIR / "lab-view-side.png"))
    click_until("Top", lambda: np.asarray(client.camera.position)[2] > 4.0)

    def default_view() -> bool:
        d = np.asarray(client.camera.position) - np.asarray(client.camera.look_at)
        return 2.7 < float(np.linalg.norm(d)) < 3.1 and d[0] > 1.5 and d[1] < -1.5

    click_until("Reset view", default_view)
    assert any(h.visible for h in ui.capture.contacts)  # a loaded sole has its arrow
    page.get_by_text("Sole contact forces (arrows)").click()
    wait_for(lambda: not any(h.visible for h in ui.capture.contacts), 20)
    page.get_by_role("tab", name="Budget").click()
    page.get_by_text("CP-MPC solve [ms]").wait_for(timeout=20000)
    page.screenshot(path=str(SCREENSHOT_DIR / "lab-budget.png"))
    budget = lab.state()["budget"]
    assert budget["mpc_ms_p50"] is not None and budget["tick_share_p50"] is not None
