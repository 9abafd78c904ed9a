"""Headless Debian Chromium for the browser test and `pushlab bench --lab`.

Playwright cannot download its own browser here, so both drive /usr/bin/chromium with the flags
measured to work on this kind of machine (stack notes): without the background-networking
flags Chromium keeps hitting the closed network at every start.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

CHROMIUM = "/usr/bin/chromium"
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


def launch_chromium(playwright: Any, profile_dir: Path | str) -> Any:
    """A persistent Chromium context with a fresh profile in `profile_dir` (1100 x 750)."""
    return playwright.chromium.launch_persistent_context(
        str(profile_dir),
        executable_path=CHROMIUM,
        args=CHROMIUM_ARGS,
        headless=True,
        viewport={"width": 1100, "height": 750},
    )
