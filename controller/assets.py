"""Where the robot's data files are: the MuJoCo model (``models/``). Everything that opens
one of them takes its path from here (the landing page's folder: app/lab/assets.py).

In the repository ``models/`` is a top-level folder (beside this package, which is how an
editable install and ``PYTHONPATH=checkout`` see it). A wheel (``pip install .`` without
``-e``) carries it inside this package as ``controller/models``: ``pyproject.toml`` maps the
folder onto that subpackage and ships every file in it. The paths are real files either way
(MuJoCo and pinocchio open them by name), so a zipped install is not supported.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

_HERE = Path(__file__).resolve().parent


def data_folder(package_dir: Path, name: str) -> Path:
    """The installed copy (``package_dir/NAME``), else the checkout's top-level ``NAME/``;
    when neither exists, the installed path, so that the error names what is missing."""
    installed = package_dir / name
    if installed.is_dir():
        return installed
    checkout = package_dir.parent / name
    return checkout if checkout.is_dir() else installed


MODELS_DIR = data_folder(_HERE, "models")

# MuJoCo simulates the scene (floor, light, sky) that includes the robot; pinocchio is built
# from the robot file itself (models/README.md says why).
SCENE_XML = MODELS_DIR / "scene.xml"
ROBOT_XML = MODELS_DIR / "tocabi.xml"
FACTS_JSON = MODELS_DIR / "tocabi_facts.json"


def _robot_xml() -> ET.Element:
    return ET.parse(ROBOT_XML).getroot()


def _sole_half_xy_m(root: ET.Element) -> tuple[float, float]:
    geom = root.find(".//geom[@name='l_sole']")
    if geom is None:
        raise ValueError(f"{ROBOT_XML} has no geom 'l_sole'")
    x, y, _ = (float(v) for v in geom.get("size", "").split())
    return x, y


def _pos_m(root: ET.Element, tag: str, name: str) -> tuple[float, float, float]:
    """A site's or body's position in its parent body's frame [m] (the ankle-roll link for
    the feet's sites)."""
    element = root.find(f".//{tag}[@name='{name}']")
    if element is None:
        raise ValueError(f"{ROBOT_XML} has no {tag} {name!r}")
    x, y, z = (float(v) for v in element.get("pos", "0 0 0").split())
    return x, y, z


def _leg_lengths_m(root: ET.Element) -> tuple[float, float]:
    """Thigh and shank [m]: hip point to knee, knee to ankle point. The leg IK's closed form
    needs the hip's three axes and the ankle's two to intersect (their links at the origin of
    the one before): refused otherwise, by name."""
    for side in "lr":
        for link in ("hip_roll_link", "thigh", "ankle_roll_link", "foot"):
            if _pos_m(root, "body", f"{side}_{link}") != (0.0, 0.0, 0.0):
                raise ValueError(f"{ROBOT_XML}: body {side}_{link} is not at its parent's origin")
    _, _, knee_z = _pos_m(root, "body", "l_shank")
    _, _, ankle_z = _pos_m(root, "body", "l_ankle_pitch_link")
    return -knee_z, -ankle_z


_ROOT = _robot_xml()
# The numbers that are the model's, read from it (one source of truth):
# - the control period [s]: one control tick per MuJoCo step, at the model's timestep (2 kHz);
_option = _ROOT.find("option")
CONTROL_DT_S = float(_option.get("timestep", "nan") if _option is not None else "nan")
# - the sole box's half length and half width [m] (sole centre based; both soles alike).
SOLE_HALF_XY_M = _sole_half_xy_m(_ROOT)
# - the sole centre on the ground and the foot F/T sensor, in the ankle frame [m] (left; the
#   right foot mirrors it).
SOLE_IN_ANKLE_M = _pos_m(_ROOT, "site", "l_sole_site")
FOOT_FT_IN_ANKLE_M = _pos_m(_ROOT, "site", "l_foot_ft")
# - the legs: the hip point in the pelvis frame per side, thigh and shank lengths [m].
HIP_IN_PELVIS_M = {s: _pos_m(_ROOT, "body", f"{s}_hip_yaw_link") for s in ("l", "r")}
THIGH_M, SHANK_M = _leg_lengths_m(_ROOT)
