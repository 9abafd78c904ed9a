"""Drag-push in a real browser (Playwright, headless Chromium): press on the robot's torso,
drag, release; the push lands on the torso at the grabbed point, toward the drag, and shows
in /api/state, in Last push and (while dragging) as the green arrow. A second browser's drag
while the first holds is ignored; the first one's push is the only one sent."""

from __future__ import annotations

import json
import math
import time
import urllib.request

import numpy as np
import pytest

from app.core.pushes import direction_deg_of_xy
from app.lab.commands import StepCommand
from app.lab.drag_push import DRAG_MAX_FORCE_N, DRAG_N_PER_M
from tests.helpers import wait_for
from tests.test_browser import (  # noqa: F401 — fixtures shared with the UI tests
    SCREENSHOT_DIR,
    browser_context,
    chromium,
    get_json,
    lab_stack,
)

pytestmark = pytest.mark.slow

CAMERA_POSITION = (1.6, -2.0, 1.5)
CAMERA_LOOK_AT = (0.0, 0.0, 0.9)


def _put(url: str, body: dict) -> dict:
    req = urllib.request.Request(
        url,
        data=json.dumps(body).encode(),
        method="PUT",
        headers={"content-type": "application/json"},
    )
    with urllib.request.urlopen(req, timeout=10) as resp:
        return json.loads(resp.read())


def _open_with_camera(context, ui, url: str, known: set[int]):
    """A new page and its viser client, its camera put where the test projects from (the lab's
    initial view, set from the server so each page's camera is known, not assumed)."""
    page = context.new_page()
    page.goto(url)
    page.wait_for_selector("canvas", timeout=30000)
    client = wait_for(
        lambda: next((c for i, c in ui.server.get_clients().items() if i not in known), None), 30
    )
    known.add(client.client_id)
    wait_for(lambda: client.camera.update_timestamp > 0.0, 30)
    stamp = client.camera.update_timestamp
    client.camera.position = CAMERA_POSITION
    client.camera.look_at = CAMERA_LOOK_AT
    # The browser answers with its new camera: from then on its pixels are ours to project.
    wait_for(
        lambda: (
            client.camera.update_timestamp > stamp
            and np.allclose(client.camera.position, CAMERA_POSITION, atol=1e-3)
        ),
        30,
    )
    return page, client


def _project(cam, p_world: np.ndarray) -> tuple[float, float, float]:
    """Pixel (u, v) and depth of a world point in the client's camera (OpenCV convention:
    P_world = R p_cam + t; +z forward, +y down; fov vertical)."""
    w, x, y, z = cam.wxyz
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    pc = r.T @ (np.asarray(p_world) - np.asarray(cam.position))
    f = 0.5 * cam.image_height / math.tan(0.5 * cam.fov)
    return (
        0.5 * cam.image_width + f * pc[0] / pc[2],
        0.5 * cam.image_height + f * pc[1] / pc[2],
        pc[2],
    )


def _torso_point(lab) -> np.ndarray:
    """The centre of the torso's largest geom, as the last snapshot drew it."""
    model = lab.session.sim.model
    b = model.body("torso").id
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == b]
    g = max(geoms, key=lambda g: float(np.prod(model.geom_size[g][:2])))
    return np.array(lab.snapshot.geom_xpos[g])


def _expected_direction(cam, grab: np.ndarray, target: np.ndarray) -> float:
    """θ of the drag viser reports for a pointer moved from `grab`'s pixel to `target`'s: the
    pointer ray meets the camera-facing plane through the grabbed point; its horizontal part."""
    c = np.asarray(cam.position)
    fwd = np.asarray(cam.look_at) - c
    fwd /= np.linalg.norm(fwd)
    ray = target - c
    end = c + ray * float((grab - c) @ fwd) / float(ray @ fwd)
    return direction_deg_of_xy(*(end - grab)[:2])


def call_post(url: str) -> dict:
    req = urllib.request.Request(url, data=b"{}", method="POST")
    req.add_header("content-type", "application/json")
    with urllib.request.urlopen(req, timeout=10) as resp:
        return json.loads(resp.read())


def _angle_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def _drag(page, start: tuple[float, float], end: tuple[float, float], hold=None) -> None:
    page.mouse.move(*start)
    page.mouse.down()
    for k in range(1, 11):
        s = k / 10
        page.mouse.move(start[0] + s * (end[0] - start[0]), start[1] + s * (end[1] - start[1]))
        time.sleep(0.08)
    if hold is not None:
        hold()
    page.mouse.up()


def test_a_drag_on_the_torso_pushes_the_torso_toward_the_drag(lab_stack, browser_context):  # noqa: F811
    lab, ui, api = lab_stack["lab"], lab_stack["ui"], lab_stack["api"]
    wait_for(lambda: get_json(api + "/api/state")["step_index"] >= 0, 60)
    # Paused, so the robot holds still under the pointer; a push then waits for play (or a
    # step): it is scheduled, never acting while paused.
    _put(api + "/api/config", {"playing": False})
    ui.follow.value = False
    known: set[int] = set(ui.server.get_clients())
    page, client = _open_with_camera(browser_context, ui, lab_stack["viser"], known)
    other, client_other = _open_with_camera(browser_context, ui, lab_stack["viser"], known)
    cam, cam_other = client.camera, client_other.camera
    time.sleep(1.0)
    box = page.locator("canvas").first.bounding_box()
    assert box is not None
    grab = _torso_point(lab)
    u0, v0, depth = _project(cam, grab)
    assert depth > 0 and 0 < u0 < cam.image_width and 0 < v0 < cam.image_height
    # Drag 0.5 m across the view (horizontal, perpendicular to the camera's heading).
    heading = (np.asarray(cam.look_at) - np.asarray(cam.position))[:2]
    side = np.array([heading[1], -heading[0], 0.0]) / np.linalg.norm(heading)
    target = grab + 0.5 * side
    u1, v1, _ = _project(cam, target)
    expected = _expected_direction(cam, grab, target)
    start_px = (
        box["x"] + u0 * box["width"] / cam.image_width,
        box["y"] + v0 * box["height"] / cam.image_height,
    )
    end_px = (
        box["x"] + u1 * box["width"] / cam.image_width,
        box["y"] + v1 * box["height"] / cam.image_height,
    )
    before = get_json(api + "/api/state")["pushes_total"]

    def hold() -> None:
        # While the first browser holds its drag: the green arrow is drawn (for everyone),
        # and the second browser's drag on the robot is ignored.
        wait_for(lambda: ui.drag.arrow.visible, 10)
        time.sleep(0.6)
        SCREENSHOT_DIR.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOT_DIR / "drag_push.png"))
        other.screenshot(path=str(SCREENSHOT_DIR / "drag_push_other_browser.png"))
        ou, ov, _ = _project(cam_other, _torso_point(lab))
        obox = other.locator("canvas").first.bounding_box()
        _drag(other, (obox["x"] + ou, obox["y"] + ov), (obox["x"] + ou - 150, obox["y"] + ov))
        time.sleep(0.5)

    _drag(page, start_px, end_px, hold)
    state = wait_for(lambda: (s := get_json(api + "/api/state"))["pushes_total"] > before and s, 20)
    push = state["last_push"]
    assert push["source"] == "drag" and push["body"] == "torso"
    assert ui.drag.last_client_id == client.client_id  # the first browser's drag
    assert state["pushes_total"] == before + 1  # the other browser's drag sent nothing
    assert _angle_deg(push["direction_deg"], expected) < 10.0, (push, expected)
    # About 0.5 m of drag at 500 N/m (the drag plane makes it a little longer or shorter).
    assert 0.6 * 0.5 * DRAG_N_PER_M < push["force_n"] <= DRAG_MAX_FORCE_N
    # The grabbed point: on the torso, off its CoM.
    assert 0.0 < np.linalg.norm(push["point_m"]) < 0.5
    # Paused: simulated time stands still, so the push waits (it starts at the next tick).
    time.sleep(1.0)
    still = get_json(api + "/api/state")
    assert still["time_s"] == state["time_s"] and still["last_push"]["outcome"] == "scheduled"
    # Play: the push acts, at the torso.
    _put(api + "/api/config", {"playing": True})
    acting = wait_for(lambda: (s := get_json(api + "/api/state"))["push_active"] and s, 20)
    assert acting["push_body"] == "torso"
    f = np.array(acting["push_force_xyz"][:2])
    assert _angle_deg(direction_deg_of_xy(*f), expected) < 10.0
    page.screenshot(path=str(SCREENSHOT_DIR / "drag_push_acting.png"))

    # "While held": back-to-back 0.1 s pushes on the torso for as long as the button is held,
    # one per 0.1 s of simulated time, so none while paused until the lab is stepped. On a
    # fresh robot, paused (the pages catch up with the pose before the pointer goes down).
    episode = get_json(api + "/api/state")["episode"]
    call_post(api + "/api/reset")
    wait_for(
        lambda: (s := get_json(api + "/api/state"))["episode"] > episode and s["time_s"] > 1.0, 60
    )
    _put(api + "/api/config", {"playing": False})
    ui.drag.mode.value = "while held"
    time.sleep(2.0)
    before = get_json(api + "/api/state")["pushes_total"]
    u0, v0, _ = _project(cam, _torso_point(lab))
    start_px = (box["x"] + u0, box["y"] + v0)

    def held_pushes() -> list[dict]:
        return [p for p in get_json(api + "/api/state")["pushes"] if p["id"] > before]

    def hold_and_step() -> None:
        first = wait_for(held_pushes, 20)
        time.sleep(1.0)
        assert len(held_pushes()) == len(first) == 1  # paused: time stands still, one slice
        # Stepped 10 ms at a time, slow enough for the UI's frames to follow: the next
        # slice is sent before the first ends and starts exactly at its end.
        for _ in range(30):
            lab.submit(StepCommand(ticks=20), source="test")
            time.sleep(0.15)
            if len(held_pushes()) >= 2:
                break
        wait_for(lambda: len(held_pushes()) >= 2, 30)

    _drag(page, start_px, (start_px[0] + 60, start_px[1]), hold=hold_and_step)
    held = held_pushes()
    assert all(p["source"] == "drag" and p["body"] == "torso" for p in held), held
    assert all(p["duration_s"] == pytest.approx(0.1) for p in held)
    # Back to back: the second starts where the first ends (to the tick).
    assert held[1]["start_s"] == pytest.approx(held[0]["start_s"] + 0.1, abs=1e-6)
    page.close()
    other.close()
