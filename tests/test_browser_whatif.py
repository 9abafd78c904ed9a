"""What-if and replay in a real browser (Playwright driving Debian's Chromium, the real lab
stack): "compare with krause", Push, both robots in the scene (screenshot), both outcomes in
the panel and in /api/state, the plots overlaid; then a replay of that push with another
method from the Push tab's list; and paper mode's Fig. 4(a) with its numbers."""

from __future__ import annotations

import json
import time
import urllib.request

import pytest

from tests.helpers import api_server, wait_for
from tests.test_browser import SCREENSHOT_DIR, browser_context, chromium, get_json  # noqa: F401 (fixtures)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def lab_stack(tmp_path_factory):
    """Lab + viser UI + FastAPI in this process, as `pushlab serve` runs them (worker warm)."""
    from app.lab.config import LabConfig
    from app.lab.loop import Lab
    from app.lab.ui import LabUi
    from tests.helpers import free_port

    # Not nice: this machine runs other work too, and a starved worker would only make the
    # test slow (the nice level's effect on the live loop is `pushlab bench --lab --whatif`'s).
    rec = str(tmp_path_factory.mktemp("rec"))
    lab = Lab(LabConfig(recordings_dir=rec, whatif_warm=True, whatif_nice=0))
    lab.start()
    api_port = free_port()
    api = f"http://127.0.0.1:{api_port}"
    ui = LabUi(lab, port=free_port(), api_url=api)
    ui.start()
    with api_server(lab, api_port):
        yield {"lab": lab, "ui": ui, "api": api, "viser": f"http://127.0.0.1:{ui.port}/"}
    ui.stop()
    lab.stop()


def _pick(page, label: str, option: str) -> None:
    page.get_by_role("combobox", name=label).click()
    page.get_by_role("option", name=option, exact=True).click()


def test_whatif_with_krause_then_a_replay_with_another_method(lab_stack, browser_context):  # noqa: F811
    lab, ui, api = lab_stack["lab"], lab_stack["ui"], lab_stack["api"]
    wait_for(lambda: lab.whatif.ready.is_set(), 60)
    page = browser_context.new_page()
    page.goto(lab_stack["viser"])
    page.wait_for_selector("canvas", timeout=30000)
    wait_for(lambda: get_json(api + "/api/state")["step_index"] >= 1, 60)

    _pick(page, "Compare with", "krause")
    wait_for(lambda: get_json(api + "/api/state")["whatif"]["compare_with"] == "krause", 20)
    # A new episode: krause's history of it starts with it, level with the live robot.
    page.get_by_role("tab", name="Simulation").click()
    page.get_by_role("button", name="Reset", exact=True).click()
    wait_for(lambda: get_json(api + "/api/state")["step_index"] >= 1, 60)
    page.get_by_role("tab", name="Push").click()
    page.get_by_role("checkbox", name="Ghost beside (else overlaid)").check()
    wait_for(lambda: bool(ui.whatif.beside.value), 10)
    # A push the two methods answer differently (toward -x, from the front).
    ui.force.value, ui.direction.value = 220.0, 270.0
    time.sleep(0.5)
    page.get_by_role("button", name="Push", exact=True).click()

    def ghost_done():
        s = get_json(api + "/api/state")
        cur = s["whatif"]["current"]
        return cur is not None and cur["status"] == "done" and s

    state = wait_for(ghost_done, 90)
    cur = state["whatif"]["current"]
    print("what-if:", {k: cur[k] for k in ("first_frame_ms", "status")}, state["realtime_factor"])
    assert cur["label"] == "krause" and cur["kind"] == "what-if"
    assert cur["live"]["source"] == "gui" and cur["live"]["force_n"] == 220.0
    assert cur["outcome"]["outcome"] in ("recovered", "fell")
    # Both robots in the scene: the ghost's frame is on show beside the live one.
    wait_for(lambda: lab.snapshot.ghost is not None, 20)
    time.sleep(1.5)
    SCREENSHOT_DIR.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SCREENSHOT_DIR / "whatif-krause.png"))
    # The panel states both outcomes; the plots overlay both runs.
    panel = page.get_by_text("ghost: krause", exact=False).first
    assert panel.count() == 1
    wait_for(lambda: page.get_by_text("largest step shift").count() >= 1, 20)
    x, live, ghost = (list(a) for a in ui.whatif.plots["cp_x"].data)
    assert len(x) > 100 and live != ghost
    page.get_by_text("What-if plots (from the push on)").scroll_into_view_if_needed()
    time.sleep(1.0)
    page.screenshot(path=str(SCREENSHOT_DIR / "whatif-plots.png"))

    # Replay that push with zmp-mpc, from the Push tab's list.
    push_id = cur["push_id"]
    _pick(page, "Compare with", "zmp-mpc")
    wait_for(lambda: get_json(api + "/api/state")["whatif"]["compare_with"] == "zmp-mpc", 20)
    page.get_by_text("Replay an earlier push").scroll_into_view_if_needed()
    wait_for(lambda: any(f"#{push_id} " in o for o in ui.whatif.replay_pick.options), 20)
    page.get_by_role("button", name="Replay with the 'compare with' controller").click()

    def replay_done():
        cur = get_json(api + "/api/state")["whatif"]["current"]
        return cur["kind"] == "replay" and cur["status"] == "done" and cur

    rep = wait_for(replay_done, 120)
    assert rep["label"] == "zmp-mpc" and rep["push_id"] == push_id
    page.screenshot(path=str(SCREENSHOT_DIR / "whatif-replay.png"))

    # A choice made elsewhere (the REST API) shows in the page, as the method does.
    def put(choice: str) -> None:
        req = urllib.request.Request(
            api + "/api/config",
            data=json.dumps({"compare_with": choice}).encode(),
            method="PUT",
            headers={"Content-Type": "application/json"},
        )
        urllib.request.urlopen(req, timeout=10).read()

    put("dsp-flipped+stepping.w_step=300")
    combo = page.get_by_role("combobox", name="Compare with")
    boxes = page.get_by_role("textbox")  # "with --set" has no accessible name in viser's page

    def shown_sets() -> list[str]:
        return [boxes.nth(i).input_value() for i in range(boxes.count())]

    wait_for(lambda: combo.input_value() == "same method, DSP scaler flipped", 20)
    wait_for(lambda: "stepping.w_step=300" in shown_sets(), 20)
    put("none")
    wait_for(
        lambda: combo.input_value() == "none" and "stepping.w_step=300" not in shown_sets(), 20
    )
    assert get_json(api + "/api/state")["whatif"]["compare"] is None
    page.close()


def test_paper_mode_runs_fig4a_with_its_numbers(lab_stack, browser_context):  # noqa: F811
    api, ui = lab_stack["api"], lab_stack["ui"]
    page = browser_context.new_page()
    page.goto(lab_stack["viser"])
    page.wait_for_selector("canvas", timeout=30000)
    _pick(page, "Compare with", "none")
    page.get_by_role("tab", name="Paper").click()
    page.get_by_role("button", name="Run Fig. 4(a) (DSP scaler)").click()
    wait_for(lambda: get_json(api + "/api/state")["paper"] == "4a", 20)
    s = get_json(api + "/api/state")
    assert s["episode_settings"] == {
        "scenario": "paper-fig4a",
        "method": "proposed",
        "dsp_scaler": True,
    }
    assert s["whatif"]["current"]["label"] == "proposed, DSP scaler off"
    # Past the push and the shortened double support (t ≈ 6.4 s).
    wait_for(lambda: get_json(api + "/api/state")["time_s"] > 7.2, 60)
    try:
        wait_for(lambda: page.get_by_text("52 % less than the nominal").count() >= 1, 20)
    except AssertionError as exc:
        # Once in four full runs (never alone) the text did not come: say whose side it is.
        raise AssertionError(
            f"{exc}; the server's Paper numbers: {ui.paper.numbers.content!r}; "
            f"UI update errors: {ui.update_errors}"
        ) from None
    time.sleep(1.5)
    page.screenshot(path=str(SCREENSHOT_DIR / "paper-fig4a.png"))
    push = next(p for p in get_json(api + "/api/state")["pushes"] if p["source"] == "paper")
    assert push["min_dsp_s"] is not None and push["min_dsp_s"] < 0.2
    # No part of the panel failed to update in this module's episodes (each would be logged).
    assert ui.update_errors == {}
    page.close()
