"""Headless Debian Chromium for the browser test and `pushlab bench --lab`.

Playwright cannot download its own browser here, so both drive a system Chromium with the
flags measured to work on this kind of machine (stack notes): without the background-networking
flags Chromium keeps hitting the closed network at every start. Which Chromium:
$PUSHLAB_CHROMIUM if set, else `chromium` (or `chromium-browser`) on PATH, else Debian's
/usr/bin/chromium — for any user, not only root.

Run as root, Chromium raises its display-critical threads (the browser's main and IO
threads, the compositors) to nice −8, above the lab's loop at 0: measured here, `ps -L` on a
headless Chromium drawing WebGL. An ordinary user's Chromium cannot (that needs
CAP_SYS_NICE) and runs them at 0. With the browser on the lab's own cores, that root-only
boost takes the lab's time, so `pushlab bench --lab` by default starts it as an ordinary
user's would be: without CAP_SYS_NICE (util-linux `setpriv`), nothing else changed.
"""

from __future__ import annotations

import os
import shutil
import stat
from pathlib import Path
from typing import Any

CHROMIUM_ENV = "PUSHLAB_CHROMIUM"
DEBIAN_CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
HOW_TO_INSTALL = (
    "install Debian's Chromium (`apt-get install -y chromium`, as root; tests/run.sh does "
    f"that when run as root) or set {CHROMIUM_ENV} to a Chromium executable"
)


def find_chromium() -> str | None:
    """The Chromium executable to drive, or None when there is none (see the module doc)."""
    explicit = os.environ.get(CHROMIUM_ENV)
    if explicit:
        return explicit if os.access(explicit, os.X_OK) else None
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    return DEBIAN_CHROMIUM if os.access(DEBIAN_CHROMIUM, os.X_OK) else None


# The one found at import (Debian's path when none: callers check that it exists).
CHROMIUM = find_chromium() or DEBIAN_CHROMIUM


def _without_nice_boost(executable: str, profile_dir: Path) -> str:
    """A launcher next to the profile that runs `executable` without CAP_SYS_NICE (as an
    ordinary user's browser runs), or `executable` itself when that is already so (not root)
    or cannot be done (no setpriv)."""
    setpriv = shutil.which("setpriv")
    if os.geteuid() != 0 or setpriv is None:
        return executable
    launcher = profile_dir.parent / f"{profile_dir.name}-chromium-as-user.sh"
    launcher.write_text(
        "#!/bin/sh\n"
        f'exec {setpriv} --inh-caps=-sys_nice --bounding-set=-sys_nice {executable} "$@"\n'
    )
    launcher.chmod(launcher.stat().st_mode | stat.S_IXUSR)
    return str(launcher)


def launch_chromium(
    playwright: Any, profile_dir: Path | str, *, root_nice_boost: bool = True
) -> Any:
    """A persistent Chromium context with a fresh profile in `profile_dir` (1100 x 750).

    root_nice_boost=False: start it as an ordinary user's would run (the module doc), which
    `pushlab bench --lab` does by default. The tests keep Chromium's own way. (The
    test_browser_view failures once blamed on this launcher — 0.45 of the view instead of
    0.7 — were the lab's camera following a stale pose; app/lab/ui_camera.py.)"""
    executable = find_chromium()
    if executable is None:
        raise FileNotFoundError(f"no Chromium found: {HOW_TO_INSTALL}")
    profile = Path(profile_dir)
    profile.mkdir(parents=True, exist_ok=True)
    if not root_nice_boost:
        executable = _without_nice_boost(executable, profile)
    return playwright.chromium.launch_persistent_context(
        str(profile),
        executable_path=executable,
        args=CHROMIUM_ARGS,
        headless=True,
        viewport={"width": 1100, "height": 750},
    )
