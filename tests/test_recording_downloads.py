"""Recordings while the lab writes and prunes them: a download of the live episode's file is
always whole (as long as its Content-Length) and a prefix of the finished file; a download
of a file that retention deletes mid-transfer still completes; retention keeps the newest N,
removes the oldest first and never the file being written.

A real lab (loop thread, rerun writing the .rrd) behind the real API, read by slow clients
(64 kB every 20 ms) so that the loop appends, resets and prunes while they read."""

from __future__ import annotations

import http.client
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from app.lab.commands import PushCommand, ResetCommand
from app.lab.config import LabConfig
from app.lab.loop import Lab
from tests.helpers import api_server, free_port, wait_for

pytestmark = pytest.mark.slow  # a live lab for ~30 s

KEEP = 3


@pytest.fixture()
def served(tmp_path: Path) -> Any:
    lab = Lab(
        LabConfig(recordings_dir=str(tmp_path / "rec"), max_recordings=KEEP, max_resets_per_s=50)
    )
    lab.start()
    port = free_port()
    with api_server(lab, port):
        yield lab, port, tmp_path / "rec"
    lab.stop()


def slow_download(port: str | int, name: str, out: dict[str, Any]) -> None:
    """GET one recording, reading 64 kB every 20 ms; `out` gets status, length, body."""
    conn = http.client.HTTPConnection("127.0.0.1", int(port), timeout=60)
    conn.request("GET", f"/api/recordings/{name}")
    resp = conn.getresponse()
    out["status"] = resp.status
    out["length"] = int(resp.getheader("Content-Length") or -1)
    body = bytearray()
    try:
        while chunk := resp.read(1 << 16):
            body += chunk
            time.sleep(0.02)
    except http.client.IncompleteRead as exc:  # the failure this test is about
        out["incomplete"] = repr(exc)
    out["body"] = bytes(body)
    conn.close()


def reset(lab: Lab) -> str:
    ticket = lab.submit(ResetCommand("download test"))
    assert ticket.wait(30.0) and ticket.error is None
    return lab.state()["recording"]


def test_the_live_file_downloads_whole_while_it_is_written_and_closed(served: Any) -> None:
    lab, port, folder = served
    live = lab.state()["recording"]
    wait_for(lambda: (folder / live).stat().st_size > 300_000, 60)  # a few batches in
    downloads = [dict() for _ in range(4)]
    threads = []
    for out in downloads:
        th = threading.Thread(target=slow_download, args=(port, live, out))
        th.start()
        threads.append(th)
        assert lab.submit(PushCommand(60.0, 90.0)).wait(5.0)
        time.sleep(1.5)  # the file grows between the downloads' starts
    reset(lab)  # the episode ends while the last ones are still reading: the file closes
    for th in threads:
        th.join(60)
    final = (folder / live).read_bytes()
    lengths = []
    for out in downloads:
        assert out["status"] == 200 and "incomplete" not in out, out.get("incomplete")
        assert len(out["body"]) == out["length"]
        assert out["body"] == final[: out["length"]], "not a prefix of the finished file"
        lengths.append(out["length"])
    assert lengths == sorted(lengths) and lengths[-1] > lengths[0]  # it was growing
    assert len(final) > lengths[-1]


def test_retention_deletes_the_oldest_never_the_live_one_and_downloads_complete(
    served: Any,
) -> None:
    """KEEP + 3 episodes: the oldest go first, KEEP files stay, the live one among them (it
    is listed as current and still grows); a slow download of the oldest file, deleted by
    retention while it is read, still arrives whole."""
    lab, port, folder = served
    names = [lab.state()["recording"]]
    wait_for(lambda: (folder / names[0]).stat().st_size > 200_000, 60)
    names.append(reset(lab))
    oldest = dict[str, Any]()
    reader = threading.Thread(target=slow_download, args=(port, names[0], oldest))
    reader.start()
    for _ in range(KEEP + 1):
        time.sleep(0.5)
        names.append(reset(lab))
    reader.join(60)
    assert not (folder / names[0]).exists(), "the oldest was not deleted"
    assert oldest["status"] == 200 and "incomplete" not in oldest
    assert len(oldest["body"]) == oldest["length"] > 200_000
    assert oldest["body"][:4] == b"RRF2"  # rerun's stream header
    left = sorted(p.name for p in folder.iterdir())
    assert left == sorted(names[-KEEP:]), (left, names)
    live = names[-1]
    listed = {r["name"]: r for r in lab.recordings()}
    assert listed[live]["current"] and lab.state()["recording"] == live
    size = (folder / live).stat().st_size
    wait_for(lambda: (folder / live).stat().st_size > size, 30)  # still being written
    # A size cap below one file's size: everything old goes, the live file stays.
    from app.lab.recordings import prune_recordings

    removed = prune_recordings(folder, KEEP, 0.0, protect={live})
    assert sorted(removed) == sorted(names[-KEEP:-1])
    assert [p.name for p in folder.iterdir()] == [live]
