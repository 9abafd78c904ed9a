"""Shared fixtures: the compiled model, the facts, and the model generator module."""

from __future__ import annotations

import importlib.util
import json
import os
import socket
import sys
import tempfile
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

# rerun and friends write config under $HOME / XDG dirs on first use: the whole test run (and
# the servers and CLIs it starts, which inherit the environment) gets one temporary home.
_home = tempfile.mkdtemp(prefix="pushlab-test-home-")
os.environ["HOME"] = _home
for _var, _sub in (
    ("XDG_CONFIG_HOME", "config"),
    ("XDG_DATA_HOME", "data"),
    ("XDG_CACHE_HOME", "cache"),
):
    os.environ[_var] = os.path.join(_home, _sub)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for(pred, timeout_s: float = 20.0, period_s: float = 0.05):  # noqa: ANN001, ANN201
    """Poll pred() until it returns something truthy (returned) or fail after timeout_s."""
    t0 = time.perf_counter()
    last = None
    while time.perf_counter() - t0 < timeout_s:
        last = pred()
        if last:
            return last
        time.sleep(period_s)
    raise AssertionError(f"condition not met in {timeout_s} s (last: {last!r})")


@pytest.fixture(scope="session")
def facts() -> dict:
    return json.loads((ROOT / "models" / "tocabi_facts.json").read_text())


@pytest.fixture(scope="session")
def generator():
    spec = importlib.util.spec_from_file_location(
        "generate_tocabi", ROOT / "models" / "generate_tocabi.py"
    )
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def mj_model():
    import mujoco

    return mujoco.MjModel.from_xml_path(str(ROOT / "models" / "scene.xml"))
