"""Shared fixtures: the compiled model, the facts, and the model generator module; and one
temporary home for the whole run. Helpers that tests import are in tests/helpers.py."""

from __future__ import annotations

# Imports here stay light (stdlib, pytest, controller.assets): the temporary home below must be in
# place before anything imports rerun or the app (the test modules, tests.helpers).
import importlib.util
import json
import os
import tempfile

import pytest

from controller.assets import FACTS_JSON, MODELS_DIR, SCENE_XML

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


@pytest.fixture(scope="session")
def facts() -> dict:
    return json.loads(FACTS_JSON.read_text())


@pytest.fixture(scope="session")
def generator():
    spec = importlib.util.spec_from_file_location(
        "generate_tocabi", MODELS_DIR / "generate_tocabi.py"
    )
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def mj_model():
    import mujoco

    return mujoco.MjModel.from_xml_path(str(SCENE_XML))
