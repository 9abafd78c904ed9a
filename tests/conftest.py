"""Shared fixtures: the compiled model, the facts, and the model generator module."""

from __future__ import annotations

import importlib.util
import json
import os
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

# rerun and friends write config under $HOME on first use: keep the test run hermetic.
_home = tempfile.mkdtemp(prefix="pushlab-test-home-")
os.environ.setdefault("XDG_CONFIG_HOME", os.path.join(_home, "config"))
os.environ.setdefault("XDG_DATA_HOME", os.path.join(_home, "data"))
os.environ.setdefault("XDG_CACHE_HOME", os.path.join(_home, "cache"))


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
