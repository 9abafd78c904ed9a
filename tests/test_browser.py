"""The lab in a real browser (Playwright driving Debian's Chromium): the viser UI shows the
robot, the sliders set a push, the Push button sends it into the simulation (seen in
/api/state, and the robot keeps stepping), the method dropdown switches the controller, and
the landing page links the UI, the docs and the recordings."""

from __future__ import annotations

import json
import os
import time
import urllib.request
from pathlib import Path

import pytest

from app.bench.browser import HOW_TO_INSTALL, find_chromium, launch_chromium
from tests.helpers import api_server, free_port, wait_for

# Chromium and the live lab for ~25 s: out of the fast loop (pytest -m "not slow").
pytestmark = pytest.mark.slow

SCREENSHOT_DIR = Path(os.environ.get("PUSHLAB_SCREENSHOT_DIR", "/tmp/pushlab-screenshots"))


@pytest.fixture(scope="module")
def chromium() -> str:
    """The browser these tests drive. None is a failure, never a skip: a run without it
    would be green with no browser test run."""
    path = find_chromium()
    if path is None:
        pytest.fail(f"the browser tests need Chromium and found none: {HOW_TO_INSTALL}")
    return path


def get_json(url: str) -> dict:
    with urllib.request.urlopen(url, timeout=10) as resp:
        return json.loads(resp.read())


@pytest.fixture(scope="module")
def lab_stack(tmp_path_factory):
    """Lab + viser UI + FastAPI in this process, as `pushlab serve` runs them."""
    from app.lab.config import LabConfig
    from app.lab.loop import Lab
    from app.lab.ui import LabUi

    lab = Lab(LabConfig(recordings_dir=str(tmp_path_factory.mktemp("rec"))))
    lab.start()
    api_port = free_port()
    api = f"http://127.0.0.1:{api_port}"
    ui = LabUi(lab, port=free_port(), api_url=api)
    ui.start()
    viser_url = f"http://127.0.0.1:{ui.port}/"
    with api_server(lab, api_port, viser_url):
        yield {"lab": lab, "ui": ui, "api": api, "viser": viser_url}
    ui.stop()
    lab.stop()


@pytest.fixture(scope="module")
def browser_context(tmp_path_factory, chromium):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        ctx = launch_chromium(p, tmp_path_factory.mktemp("chromium-profile"))
        yield ctx
        ctx.close()


def set_slider(page, index: int, handle, fraction: float) -> float:
    """Click a viser slider's track at `fraction` of its width, like a user (fires the server
    callback), and return the value the server received. (Software-rendered Chromium on two
    busy cores takes ~1.5 s per key press, so one click beats a run of arrow keys.)"""
    before = float(handle.value)
    thumb = page.get_by_role("slider").nth(index)
    root = thumb.locator("xpath=ancestor::div[contains(@class,'Slider-root')][1]")
    box = root.bounding_box()
    assert box is not None
    page.mouse.click(box["x"] + fraction * box["width"], box["y"] + box["height"] / 2)
    wait_for(lambda: float(handle.value) != before, 20)
    return float(handle.value)


def test_ui_push_and_method_switch(lab_stack, browser_context):
    lab, ui, api = lab_stack["lab"], lab_stack["ui"], lab_stack["api"]
    page = browser_context.new_page()
    page.goto(lab_stack["viser"])
    page.wait_for_selector("canvas", timeout=30000)
    wait_for(lambda: page.get_by_role("slider").count() >= 4, 30)
    # Let the robot start walking and the scene draw a few frames.
    wait_for(lambda: get_json(api + "/api/state")["step_index"] >= 0, 60)
    time.sleep(1.0)
    SCREENSHOT_DIR.mkdir(parents=True, exist_ok=True)
    shot = SCREENSHOT_DIR / "lab.png"
    page.screenshot(path=str(shot))
    assert shot.stat().st_size > 20_000

    # Force and direction with the sliders (defaults 150 N, 90 deg).
    force = set_slider(page, 0, ui.force, 0.3)
    direction = set_slider(page, 1, ui.direction, 0.75)
    assert force != 150.0 and direction != 90.0
    step_before = get_json(api + "/api/state")["step_index"]
    page.get_by_role("button", name="Push", exact=True).click()

    def pushed():
        s = get_json(api + "/api/state")
        p = s["last_push"]
        return p is not None and p["latency_ms"] is not None and p["source"] == "gui" and s

    state = wait_for(pushed, 20)
    push = state["last_push"]
    assert push["force_n"] == force and push["direction_deg"] == direction
    assert lab.session.sim.pushes[-1].force_n == force
    page.screenshot(path=str(SCREENSHOT_DIR / "lab-push.png"))
    # ... and the robot steps on (it may take a recovery step; it must not stall).
    wait_for(lambda: get_json(api + "/api/state")["step_index"] > step_before, 30)

    # Switch the method in the Controller tab.
    target = [m for m in get_json(api + "/api/config")["methods"] if m != "proposed"][0]
    page.get_by_role("tab", name="Controller").click()
    page.get_by_role("combobox", name="Method").click()
    page.get_by_role("option", name=target, exact=True).click()
    wait_for(lambda: get_json(api + "/api/state")["settings"]["method"] == target, 20)
    assert lab.session.config.method == target
    page.close()


def test_landing_page_links_ui_docs_and_recordings(lab_stack, browser_context):
    page = browser_context.new_page()
    page.goto(lab_stack["api"] + "/")
    link = page.get_by_role("link", name="Open the 3D lab (viser)")
    wait_for(lambda: link.get_attribute("href") == lab_stack["viser"], 10)
    assert page.get_by_role("link", name="REST API docs (OpenAPI)").get_attribute("href") == (
        "/docs"
    )
    wait_for(lambda: page.locator("#recordings a").count() >= 1, 10)
    page.get_by_role("link", name="REST API docs (OpenAPI)").click()
    page.wait_for_url("**/docs")
    page.close()
