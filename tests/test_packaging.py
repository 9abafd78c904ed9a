"""pushlab as a user installs it: every third-party import of the product is declared in
pyproject.toml."""

from __future__ import annotations

import ast
import importlib.metadata
import re
import shutil
import sys
import tomllib
from pathlib import Path

from tests.helpers import ROOT

PRODUCT = ("app", "controller", "pushlab_assets")
ASSETS = {"models": "pushlab_assets/models", "static": "pushlab_assets/static"}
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
