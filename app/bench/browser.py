"""Headless Debian Chromium for the browser test and `pushlab bench --lab`.

Playwright cannot download its own browser here, so both drive a system Chromium with the
flags measured to work on this kind of machine (stack notes): without the background-networking
flags Chromium keeps hitting the closed network at every start. Which Chromium:
$PUSHLAB_CHROMIUM if set, else `chromium` (or `chromium-browser`) on PATH, else Debian's
/usr/bin/chromium — for any user, not only root.
"""

from __future__ import annotations

import os
import shutil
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


def launch_chromium(playwright: Any, profile_dir: Path | str) -> Any:
    """A persistent Chromium context with a fresh profile in `profile_dir` (1100 x 750)."""
    executable = find_chromium()
    if executable is None:
        raise FileNotFoundError(f"no Chromium found: {HOW_TO_INSTALL}")
    return playwright.chromium.launch_persistent_context(
        str(profile_dir),
        executable_path=executable,
        args=CHROMIUM_ARGS,
        headless=True,
        viewport={"width": 1100, "height": 750},
    )
