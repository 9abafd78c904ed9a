"""pushlab as a user installs it: a built wheel, not this checkout.

The wheel is built from a copy of the checkout and installed with ``--no-deps`` into a fresh
venv that borrows the dev venv's installed dependencies (every one but pushlab itself: its
editable ``.pth`` and finder are skipped, so nothing of the checkout can leak in). From a
folder outside the checkout, the installed ``pushlab`` then runs a short episode and serves
the landing page; the wheel must carry every file of ``models/`` and ``static/`` and every
module of ``app/`` and ``controller/``. And every third-party import of the product is
declared in pyproject.toml.
"""

from __future__ import annotations

import ast
import importlib.metadata
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import sysconfig
import tomllib
import urllib.error
import urllib.request
import zipfile
from pathlib import Path

import pytest

from tests.helpers import ROOT, free_port, wait_for

PRODUCT = ("app", "controller")
ASSETS = {"models": "controller/models", "static": "app/static"}
# What a build must not see of the checkout (its .gitignore, and git itself).
_NOT_SOURCES = shutil.ignore_patterns(
    ".git", ".venv", "__pycache__", "*.egg-info", ".*_cache", "build", "out", "recordings", "*.rrd"
)


def _files(folder: Path) -> list[Path]:
    return sorted(
        p.relative_to(folder)
        for p in folder.rglob("*")
        if p.is_file() and "__pycache__" not in p.parts
    )


# --- every import declared -------------------------------------------------------------------


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _requirement_names(reqs: list[str]) -> set[str]:
    """The distribution names of requirement strings ("numpy>=2,<3" -> "numpy")."""
    return {_canonical(re.split(r"[\s\[<>=!~;@]", r.strip(), maxsplit=1)[0]) for r in reqs}


def _third_party_imports() -> dict[str, dict[str, set[str]]]:
    """{'module' | 'function': {top-level module: files}} of the product's absolute imports
    that are not the standard library's or the product's own, by where they stand: run by any
    import of their module, or inside a function (run when that code runs)."""
    found: dict[str, dict[str, set[str]]] = {"module": {}, "function": {}}

    def visit(node: ast.AST, where: str, path: str) -> None:
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        for name in names:
            top = name.split(".")[0]
            if top not in sys.stdlib_module_names and top not in PRODUCT:
                found[where].setdefault(top, set()).add(path)
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            where = "function"
        for child in ast.iter_child_nodes(node):
            visit(child, where, path)

    for package in PRODUCT:
        for path in sorted((ROOT / package).rglob("*.py")):
            visit(ast.parse(path.read_text(), str(path)), "module", str(path.relative_to(ROOT)))
    return found


def _distributions(module: str, index: dict[str, list[str]]) -> set[str]:
    """The installed distributions that provide the top-level `module`."""
    names = set(index.get(module, ()))
    if not names:  # a distribution with its own site dir inside site-packages (cmeel: pin)
        for dist in importlib.metadata.distributions():
            for f in dist.files or ():
                parts = f.parts
                if "site-packages" in parts[:-2] and parts[parts.index("site-packages") + 1] == (
                    module
                ):
                    names.add(dist.metadata["Name"])
                    break
    return {_canonical(n) for n in names}


def test_every_third_party_import_of_the_product_is_declared() -> None:
    """A module-level import must be in `dependencies` (a plain install runs it); one inside a
    function may come from an optional extra instead (`bench`: playwright for the lab bench)."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    required = _requirement_names(project["dependencies"])
    extras = project.get("optional-dependencies", {})
    optional = set().union(*(_requirement_names(v) for k, v in extras.items() if k != "test"))
    index = importlib.metadata.packages_distributions()
    found = _third_party_imports()
    assert found["module"], "the scan found no imports at all"
    missing = []
    for where, allowed in (("module", required), ("function", required | optional)):
        for module, files in sorted(found[where].items()):
            dists = _distributions(module, index)
            if not dists:
                missing.append(f"{module} ({where} level in {sorted(files)}): not installed")
            elif not dists & allowed:
                missing.append(f"{module} ({where} level in {sorted(files)}): from {dists}")
    assert not missing, "undeclared imports:\n" + "\n".join(missing)


# --- the wheel, installed outside the checkout -----------------------------------------------


class Installed:
    def __init__(self, wheel: Path, venv: Path, outside: Path) -> None:
        self.wheel, self.venv, self.outside = wheel, venv, outside
        self.pushlab = venv / "bin" / "pushlab"
        self.python = venv / "bin" / "python"

    def env(self) -> dict[str, str]:
        """The test run's environment (its temporary home) without any path to the checkout."""
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
        env["PATH"] = f"{self.venv / 'bin'}:/usr/bin:/bin"
        env["PYTHONUNBUFFERED"] = "1"
        return env

    def run(self, *cmd: str | Path, timeout: float = 120) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [str(c) for c in cmd],
            cwd=self.outside,
            env=self.env(),
            capture_output=True,
            text=True,
            timeout=timeout,
        )


_BORROW = '''"""Test venv of tests/test_packaging.py: the dev venv's packages, not pushlab."""
import os
import site
import sys

for _dir in {dirs!r}:
    if _dir not in sys.path:
        sys.path.append(_dir)
    for _name in sorted(os.listdir(_dir)):  # their .pth files (cmeel's pinocchio has one)
        if _name.endswith(".pth") and "pushlab" not in _name.lower():
            site.addpackage(_dir, _name, None)
'''


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Installed:
    """Build (pip wheel, isolated like any build: setuptools from the package index or pip's
    cache, as for `pip install -e .`), then install the wheel alone into a fresh venv."""
    tmp = tmp_path_factory.mktemp("wheel")
    src, dist, venv, outside = tmp / "src", tmp / "dist", tmp / "venv", tmp / "elsewhere"
    shutil.copytree(ROOT, src, ignore=_NOT_SOURCES)
    outside.mkdir()
    # No PYTHONPATH: a checkout on it (its pushlab.egg-info) makes pip take the wheel as
    # installed already and install nothing.
    quiet = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    quiet["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(dist), str(src)],
        capture_output=True,
        text=True,
        timeout=300,
        env=quiet,
    )
    assert build.returncode == 0, build.stdout + build.stderr
    (wheel,) = dist.glob("pushlab-*.whl")
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    site_packages = subprocess.run(
        [
            str(venv / "bin" / "python"),
            "-c",
            "import sysconfig; print(sysconfig.get_paths()['purelib'])",
        ],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    borrowed = sorted({sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]})
    (Path(site_packages) / "_pushlab_test_borrow.py").write_text(_BORROW.format(dirs=borrowed))
    (Path(site_packages) / "_pushlab_test_borrow.pth").write_text("import _pushlab_test_borrow\n")
    install = subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"), "install"]
        + ["-q", "--no-deps", "--no-index", str(wheel)],
        capture_output=True,
        text=True,
        timeout=300,
        env=quiet,
    )
    assert install.returncode == 0, install.stdout + install.stderr
    return Installed(wheel, venv, outside)


def test_the_wheel_carries_models_static_and_every_module(installed: Installed) -> None:
    with zipfile.ZipFile(installed.wheel) as whl:
        names = set(whl.namelist())
    expected = [f"{ASSETS[d]}/{p.as_posix()}" for d in ASSETS for p in _files(ROOT / d)]
    expected += [f"{pkg}/{p.as_posix()}" for pkg in PRODUCT for p in _files(ROOT / pkg)]
    missing = [name for name in expected if name not in names]
    assert "controller/models/scene.xml" in expected  # the scan saw the model
    assert not missing, f"{installed.wheel.name} lacks {missing}"


def test_the_installed_wheel_runs_an_episode_outside_the_checkout(installed: Installed) -> None:
    out = installed.outside / "stand.json"
    proc = installed.run(
        installed.pushlab, "run", "--scenario", "stand", "--duration", "0.5", "--json", out
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads(out.read_text())
    assert report["scenario"] == "stand" and report["survived"] is True
    assert report["timing"]["ticks"] == 1000  # 0.5 s at 2 kHz
    # ... and it was the wheel that ran, with the wheel's model and page.
    where = installed.run(
        installed.python,
        "-c",
        "import app, controller, app.lab.assets as a, controller.assets as c;"
        "print(app.__file__, controller.__file__, c.SCENE_XML, c.ROBOT_XML, a.STATIC_DIR)",
    )
    assert where.returncode == 0, where.stderr
    paths = [Path(p) for p in where.stdout.split()]
    assert len(paths) == 5 and all(p.exists() for p in paths), paths
    venv = installed.venv.resolve()
    assert all(p.resolve().is_relative_to(venv) for p in paths), paths
    assert not any(p.resolve().is_relative_to(ROOT) for p in paths), paths


def test_the_installed_wheel_serves_the_landing_page(installed: Installed) -> None:
    port = free_port()
    log = (installed.outside / "serve.log").open("wb")
    proc = subprocess.Popen(
        [str(installed.pushlab), "serve", "--port", str(port)]
        + ["--viser-port", str(free_port()), "--recordings", "rec"],
        cwd=installed.outside,
        env=installed.env(),
        stdin=subprocess.DEVNULL,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    base = f"http://127.0.0.1:{port}"

    def get(path: str) -> tuple[int, bytes] | None:
        assert proc.poll() is None, (installed.outside / "serve.log").read_text()
        try:
            with urllib.request.urlopen(base + path, timeout=5) as resp:
                return resp.status, resp.read()
        except (urllib.error.URLError, ConnectionError):
            return None

    try:
        status, page = wait_for(lambda: get("/"), timeout_s=60, period_s=0.2)
        assert status == 200 and page == (ROOT / "static" / "index.html").read_bytes()
        status, body = wait_for(lambda: get("/api/state"), timeout_s=10)
        assert status == 200 and json.loads(body)["loop_alive"]
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0, (installed.outside / "serve.log").read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        log.close()
