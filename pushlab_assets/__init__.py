"""Where pushlab's data files are: the MuJoCo model (``models/``) and the landing page
(``static/``). Everything that opens one of them takes its path from here.

In the repository they are the top-level folders ``models/`` and ``static/`` (beside this
package, which is how an editable install and ``PYTHONPATH=checkout`` see them). A wheel
(``pip install .`` without ``-e``) carries them inside this package as
``pushlab_assets/models`` and ``pushlab_assets/static``: ``pyproject.toml`` maps the two
folders onto those subpackages and ships every file in them. The paths are real files either
way (MuJoCo, pinocchio and StaticFiles open them by name), so a zipped install is not
supported.
"""

from __future__ import annotations

from pathlib import Path

_HERE = Path(__file__).resolve().parent


def _folder(name: str) -> Path:
    """The installed copy (``pushlab_assets/NAME``), else the checkout's top-level ``NAME/``;
    when neither exists, the installed path, so that the error names what is missing."""
    installed = _HERE / name
    if installed.is_dir():
        return installed
    checkout = _HERE.parent / name
    return checkout if checkout.is_dir() else installed


MODELS_DIR = _folder("models")
STATIC_DIR = _folder("static")

# MuJoCo simulates the scene (floor, light, sky) that includes the robot; pinocchio is built
# from the robot file itself (models/README.md says why).
SCENE_XML = MODELS_DIR / "scene.xml"
ROBOT_XML = MODELS_DIR / "tocabi.xml"
FACTS_JSON = MODELS_DIR / "tocabi_facts.json"
