"""Only the lab's own recordings are served: `Lab.recording_file` refuses `..`, absolute paths,
subfolders, directories and symlinks that lead out of the folder, and GET
/api/recordings/{name} answers them from that guard (its 404 names the recording).

test_api.py's traversal cases send `%2F`, which the server decodes before routing: those
requests never reach the `{name}` route (the static mount answers them), so they cannot tell
whether the guard exists. The names here reach it.
"""

from __future__ import annotations

import json
import os
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from app.lab.config import LabConfig
from app.lab.loop import Lab
from tests.helpers import api_server

SECRET = b"not a recording: outside the folder"


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """recordings/ with one real-looking recording, a subfolder, a directory named like a
    recording and symlinks; secrets beside it and elsewhere."""
    root = tmp_path_factory.mktemp("access")
    rec = root / "recordings"
    (rec / "sub").mkdir(parents=True)
    (rec / "ep001.rrd").write_bytes(b"RRF2 ours")
    (rec / "sub" / "nested.rrd").write_bytes(b"RRF2 nested")
    (rec / "dir.rrd").mkdir()
    (rec / "notes.txt").write_bytes(b"text")
    outside = root / "outside.rrd"
    outside.write_bytes(SECRET)
    elsewhere = tmp_path_factory.mktemp("elsewhere") / "secret.rrd"
    elsewhere.write_bytes(SECRET)
    (rec / "link-out.rrd").symlink_to(outside)
    (rec / "link-far.rrd").symlink_to(elsewhere)
    (rec / "link-dir.rrd").symlink_to(root)
    return {"rec": rec, "outside": outside, "elsewhere": elsewhere}


@pytest.fixture(scope="module")
def lab(folder: dict[str, Path]) -> Lab:
    """A lab that is not started: the recordings side needs no loop (and records nothing)."""
    return Lab(LabConfig(recordings_dir=str(folder["rec"]), record=False))


def test_our_recording_is_found(lab: Lab, folder: dict[str, Path]) -> None:
    assert lab.recording_file("ep001.rrd") == folder["rec"] / "ep001.rrd"


@pytest.mark.parametrize(
    "name",
    [
        "../outside.rrd",
        "..",
        "../recordings/ep001.rrd",
        "sub/nested.rrd",
        "sub/../ep001.rrd",
        "./ep001.rrd",
        "..\\outside.rrd",
        "dir.rrd",
        "notes.txt",
        "missing.rrd",
        "",
    ],
)
def test_names_that_leave_or_miss_the_folder_are_refused(lab: Lab, name: str) -> None:
    assert lab.recording_file(name) is None


def test_absolute_paths_are_refused_even_to_existing_recordings(
    lab: Lab, folder: dict[str, Path]
) -> None:
    for path in (folder["outside"], folder["elsewhere"], folder["rec"] / "ep001.rrd"):
        assert path.is_file()
        assert lab.recording_file(str(path)) is None


@pytest.mark.parametrize("name", ["link-out.rrd", "link-far.rrd", "link-dir.rrd"])
def test_a_symlink_in_the_folder_that_points_out_is_refused(
    lab: Lab, folder: dict[str, Path], name: str
) -> None:
    link = folder["rec"] / name
    assert link.is_symlink() and os.path.exists(link)  # a valid name, and it leads somewhere
    assert lab.recording_file(name) is None


def test_recordings_lists_only_what_can_be_downloaded(lab: Lab) -> None:
    """The listing and the guard agree: a symlink out of the folder is neither listed (its
    size and date are the outside file's) nor served."""
    names = {r["name"] for r in lab.recordings()}
    assert names == {"ep001.rrd"}
    assert all(lab.recording_file(n) is not None for n in names)


# --- through the API ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def base(lab: Lab) -> str:
    with api_server(lab) as url:
        yield url


def _get(url: str) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=20) as resp:
            return resp.status, resp.read()
    except urllib.error.HTTPError as err:
        return err.code, err.read()


def test_the_api_serves_our_recording(base: str) -> None:
    assert _get(f"{base}/api/recordings/ep001.rrd") == (200, b"RRF2 ours")


@pytest.mark.parametrize("name", ["link-out.rrd", "link-far.rrd", "link-dir.rrd", "dir.rrd"])
def test_the_api_refuses_from_the_guard(base: str, name: str) -> None:
    """These names reach the `{name}` route (one path segment); the 404 is the handler's."""
    status, body = _get(f"{base}/api/recordings/{name}")
    assert status == 404 and SECRET not in body
    assert json.loads(body) == {"detail": f"no recording named {name!r}"}


def test_encoded_slashes_never_reach_the_route_and_serve_nothing(base: str) -> None:
    """What test_api.py's traversal cases exercise: decoded before routing, no route
    matches, the static mount answers, and nothing outside is served."""
    for name in ("..%2Foutside.rrd", "..%2F..%2Foutside.rrd", "%2E%2E%2Foutside.rrd"):
        status, body = _get(f"{base}/api/recordings/{name}")
        assert status == 404 and SECRET not in body
        assert json.loads(body) == {"detail": "Not Found"}  # the static mount's, not ours
