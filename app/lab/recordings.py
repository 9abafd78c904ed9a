"""The live lab's recordings folder: retention, free space, what a failed file becomes, and
which files it lists and serves (the recordings guard).

Why: the lab writes one .rrd per episode (~0.8 MB for a typical few-second episode, measured
on main: 114 files, 90 MB in 8 minutes of pushes), and a lab left running for a week of
experiments would fill the disk. So before each new recording the oldest lab recordings are
deleted until at most `keep_newest` files and `max_total_mb` remain, and a recording is not
started (or is stopped, with its file closed and complete) when the disk's free space is
below a floor. A recording whose writes failed (disk full, folder gone) is renamed
`*.rrd.incomplete`: it is no longer listed or served as a recording, but the data that made
it to disk is not thrown away, and retention deletes it like any other lab file.

Only files this lab names (`lab-*.rrd`, `lab-*.rrd.incomplete`) are ever deleted: anything
else a user puts in the folder is left alone.
"""

from __future__ import annotations

import logging
import os
import re
import stat
from collections.abc import Iterable
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

# What the lab names its own files (app/lab/recording.py `EpisodeRecording.open`): the only
# files pruned.
LAB_FILE = re.compile(r"^lab-[A-Za-z0-9._-]*\.rrd(\.incomplete)?$")
INCOMPLETE_SUFFIX = ".incomplete"
# What the lab lists and serves as a recording.
RECORDING_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*\.rrd$")


def free_disk_mb(folder: Path) -> float:
    """Free space [MB] on the file system holding `folder` (or its nearest existing parent),
    as an unprivileged user sees it (statvfs f_bavail)."""
    probe = Path(folder)
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    st = os.statvfs(probe)
    return st.f_bavail * st.f_frsize / 1e6


def prune_recordings(
    folder: Path, keep_newest: int, max_total_mb: float, protect: Iterable[str] = ()
) -> list[str]:
    """Delete the oldest lab files in `folder` until at most `keep_newest` remain and they
    hold at most `max_total_mb`; files named in `protect` (the one being written) are kept
    and counted. Returns the names deleted, oldest first. Never raises (a file that cannot
    be deleted is logged and skipped)."""
    keep = set(protect)
    try:
        entries = []
        for p in Path(folder).iterdir():
            if LAB_FILE.match(p.name) and p.is_file():
                st = p.stat()
                entries.append((st.st_mtime, p.name, st.st_size))
    except OSError as exc:
        log.warning("cannot list %s for retention: %s", folder, exc)
        return []
    entries.sort()  # oldest first; the name breaks ties (it carries the episode number)
    count = len(entries)
    total_b = sum(size for _, _, size in entries)
    removed: list[str] = []
    for _, name, size in entries:
        if count <= keep_newest and total_b <= max_total_mb * 1e6:
            break
        if name in keep:
            continue
        try:
            (Path(folder) / name).unlink()
        except OSError as exc:
            log.warning("retention could not delete %s: %s", name, exc)
            continue
        removed.append(name)
        count -= 1
        total_b -= size
    if removed:
        log.info("retention deleted %d old recording(s) in %s", len(removed), folder)
    return removed


def mark_incomplete(path: Path) -> Path | None:
    """Rename a recording whose writes failed to `<name>.incomplete` (renaming needs no free
    space); returns the new path, or None if the file is gone or cannot be renamed."""
    target = path.with_name(path.name + INCOMPLETE_SUFFIX)
    try:
        path.rename(target)
    except OSError as exc:
        log.warning("could not mark %s incomplete: %s", path, exc)
        return None
    return target


def recording_file(folder: Path, name: str) -> Path | None:
    """The path of one of our recordings in `folder` (a resolved path), or None for anything
    else (no path tricks)."""
    if not RECORDING_NAME.match(name) or "/" in name or "\\" in name or ".." in name:
        return None
    path = (folder / name).resolve()
    if path.parent != folder or not path.is_file():
        return None
    return path


def list_recordings(folder: Path, current: str | None) -> list[dict[str, Any]]:
    """Our .rrd files in `folder`, newest first: those `recording_file` serves (a symlink out
    of the folder is not ours, and listing it would show the outside file's size and date);
    a file deleted by retention meanwhile is skipped. `current`: the name being written."""
    out: list[dict[str, Any]] = []
    try:
        paths = list(folder.iterdir())
    except OSError:  # no folder (yet), not a folder, or unreadable: nothing to list
        return []
    for p in paths:
        if RECORDING_NAME.match(p.name) and recording_file(folder, p.name) is not None:
            try:
                st = p.stat()
            except OSError:
                continue
            if not stat.S_ISREG(st.st_mode):
                continue
            out.append(
                {
                    "name": p.name,
                    "bytes": st.st_size,
                    "modified_s": st.st_mtime,
                    "current": p.name == current,
                }
            )
    out.sort(key=lambda r: r["modified_s"], reverse=True)
    return out
