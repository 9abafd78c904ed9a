"""Write `models/tocabi.xml` from the numbers in `models/tocabi_facts.json`.

Our own TOCABI description: the facts (parents, offsets, masses, CoMs, inertias, joint axes,
ranges, damping, friction loss, collision primitives, torque limits) are read off the public
description; structure, names, defaults, visuals, contacts, sensors and the inertia decision
are ours. Run it after changing the facts or a decision below:

    python models/generate_tocabi.py

The committed XML is the source of truth for MuJoCo *and* pinocchio; a test checks that this
script reproduces it byte for byte, so the two cannot drift apart.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
FACTS_PATH = HERE / "tocabi_facts.json"
MODEL_PATH = HERE / "tocabi.xml"

# Upstream body name -> (our body name, our joint name). Our names say what moves the body.
NAMES: dict[str, tuple[str, str | None]] = {
    "base_link": ("pelvis", None),
    "Waist1_Link": ("waist_yaw_link", "waist_yaw"),
    "Waist2_Link": ("waist_pitch_link", "waist_pitch"),
    "Upperbody_Link": ("torso", "waist_roll"),
    "Neck_Link": ("neck_link", "neck_yaw"),
    "Head_Link": ("head", "head_pitch"),
}
for side, s in (("L", "l"), ("R", "r")):
    NAMES |= {
        f"{side}_HipRoll_Link": (f"{s}_hip_yaw_link", f"{s}_hip_yaw"),
        f"{side}_HipCenter_Link": (f"{s}_hip_roll_link", f"{s}_hip_roll"),
        f"{side}_Thigh_Link": (f"{s}_thigh", f"{s}_hip_pitch"),
        f"{side}_Knee_Link": (f"{s}_shank", f"{s}_knee"),
        f"{side}_AnkleCenter_Link": (f"{s}_ankle_pitch_link", f"{s}_ankle_pitch"),
        f"{side}_AnkleRoll_Link": (f"{s}_ankle_roll_link", f"{s}_ankle_roll"),
        f"{side}_Foot_Link": (f"{s}_foot", None),
        f"{side}_Shoulder1_Link": (f"{s}_shoulder1_link", f"{s}_shoulder1"),
        f"{side}_Shoulder2_Link": (f"{s}_shoulder2_link", f"{s}_shoulder2"),
        f"{side}_Shoulder3_Link": (f"{s}_upper_arm", f"{s}_shoulder3"),
        f"{side}_Armlink_Link": (f"{s}_arm_link", f"{s}_arm"),
        f"{side}_Elbow_Link": (f"{s}_elbow_link", f"{s}_elbow"),
        f"{side}_Forearm_Link": (f"{s}_forearm", f"{s}_forearm"),
        f"{side}_Wrist1_Link": (f"{s}_wrist1_link", f"{s}_wrist1"),
        f"{side}_Wrist2_Link": (f"{s}_hand", f"{s}_wrist2"),
    }

# Colours by body group, for a readable humanoid in the browser.
COLOURS = {
    "pelvis": "0.35 0.38 0.45 1",
    "leg": "0.80 0.82 0.86 1",
    "foot": "0.20 0.22 0.26 1",
    "torso": "0.82 0.84 0.88 1",
    "arm": "0.75 0.77 0.82 1",
    "head": "0.30 0.33 0.40 1",
}


def colour_of(body: str) -> str:
    if body == "pelvis":
        return COLOURS["pelvis"]
    if body.endswith("_foot"):
        return COLOURS["foot"]
    if body in ("head", "neck_link"):
        return COLOURS["head"]
    if body.startswith(("waist", "torso")):
        return COLOURS["torso"]
    if any(k in body for k in ("hip", "thigh", "shank", "ankle")):
        return COLOURS["leg"]
    return COLOURS["arm"]


def fmt(values: object) -> str:
    """Numbers as MJCF text: shortest round-trip repr, so facts stay exact."""
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    return " ".join(repr(float(v)) if v != 0 else "0" for v in arr)


def quat_to_mat(wxyz: list[float]) -> np.ndarray:
    w, x, y, z = np.asarray(wxyz, dtype=float) / np.linalg.norm(wxyz)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def inertia_in_body(body: dict) -> np.ndarray:
    """The facts' inertia about the CoM, expressed in the body frame (3x3)."""
    if "fullinertia_xx_yy_zz_xy_xz_yz" in body:
        xx, yy, zz, xy, xz, yz = body["fullinertia_xx_yy_zz_xy_xz_yz"]
        return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]], dtype=float)
    rot = quat_to_mat(body["inertia_quat_wxyz"])
    return rot @ np.diag(body["diaginertia"]) @ rot.T


def is_physical(inertia: np.ndarray, tol: float = 1e-12) -> bool:
    """Positive principal moments that satisfy the triangle inequality."""
    lam = np.linalg.eigvalsh(inertia)
    return bool(lam[0] > 0 and lam[0] + lam[1] >= lam[2] - tol)


def split_rotor_inertia(inertia: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, float]:
    """Move the joint-axis excess of a link inertia to the joint's armature.

    Upstream lumps the motor rotor inertia reflected through the 100:1 harmonic drive into the
    link, as a large moment about the link's own joint axis (thigh: 0.71 kg m^2 about y, ~7x
    what a 5.4 kg, 0.35 m link can have). A rotor inertia acts on its own joint only, which is
    exactly what MuJoCo's `armature` models; lumped into the link it would also load every
    parent joint and violates the triangle inequality. So: the on-axis moment is cut to the
    largest of the two other moments (a thin-rod-like link stays valid) and the excess becomes
    armature. Masses and CoMs are untouched.
    """
    a = axis / np.linalg.norm(axis)
    on_axis = float(a @ inertia @ a)
    # Moments about two axes orthogonal to a.
    helper = np.eye(3)[int(np.argmin(np.abs(a)))]
    b = np.cross(a, helper)
    b /= np.linalg.norm(b)
    c = np.cross(a, b)
    others = max(float(b @ inertia @ b), float(c @ inertia @ c))
    excess = max(0.0, on_axis - others)
    # Rounded so the XML stays readable; 1e-9 kg m^2 is far below any number in the facts.
    return np.round(inertia - excess * np.outer(a, a), 12), round(excess, 9)


def add_geoms(body_el: ET.Element, body_name: str, geoms: list[dict]) -> None:
    rgba = colour_of(body_name)
    for i, g in enumerate(geoms):
        # group 1 of the facts is a visual-only helper box inside the pelvis: skip it.
        if g.get("group") == "1":
            continue
        attrs = {"type": g["type"], "size": fmt(g["size"]), "rgba": rgba}
        if g.get("pos") is not None:
            attrs["pos"] = fmt(g["pos"])
        if g.get("quat") is not None:
            attrs["quat"] = fmt(g["quat"])
        is_sole = body_name.endswith("_foot") and g["type"] == "box"
        if is_sole:
            attrs["name"] = body_name.replace("_foot", "_sole")
            attrs["class"] = "sole"
        else:
            attrs["name"] = f"{body_name}_geom{i}"
            attrs["class"] = "body"
        ET.SubElement(body_el, "geom", attrs)


def build_tree(facts: dict) -> tuple[ET.Element, dict[str, float], list[tuple[str, float]]]:
    bodies = facts["bodies"]
    torque_limit = {a["joint"]: a["ctrlrange"][1] for a in facts["actuators_torque_limits_Nm"]}
    elements: dict[str, ET.Element] = {}
    armatures: dict[str, float] = {}
    actuated: list[tuple[str, float]] = []

    worldbody = ET.Element("worldbody")
    for body in bodies:
        name, joint_name = NAMES[body["name"]]
        parent_el = worldbody if body["parent"] == "world" else elements[body["parent"]]
        attrs = {"name": name, "pos": fmt(body["pos_in_parent"])}
        if body["parent"] == "world":
            attrs["pos"] = "0 0 0.93"  # overwritten by the keyframe
            attrs["childclass"] = "tocabi"
        if body.get("quat_in_parent_wxyz") is not None:
            attrs["quat"] = fmt(body["quat_in_parent_wxyz"])
        el = ET.SubElement(parent_el, "body", attrs)
        elements[body["name"]] = el

        inertia = inertia_in_body(body)
        joint = body["joints"][0] if body["joints"] else None
        excess = 0.0
        if joint is not None and joint["type"] == "hinge" and not is_physical(inertia):
            inertia, excess = split_rotor_inertia(inertia, np.asarray(joint["axis"], float))
        if not is_physical(inertia):
            # The hands' rotor moment sits about an axis other than their joint's (the facts
            # give it in a rotated frame); cut the dominant principal moment the same way and
            # still give the excess to the body's own joint, the only one it can belong to.
            lam, vec = np.linalg.eigh(inertia)
            inertia, extra = split_rotor_inertia(inertia, vec[:, 2])
            excess = round(excess + extra, 9)
        if not is_physical(inertia):
            raise ValueError(f"{name}: inertia still not physical after the rotor split")
        ET.SubElement(
            el,
            "inertial",
            {
                "pos": fmt(body["com"]),
                "mass": fmt(body["mass"]),
                "fullinertia": fmt(
                    [
                        inertia[0, 0],
                        inertia[1, 1],
                        inertia[2, 2],
                        inertia[0, 1],
                        inertia[0, 2],
                        inertia[1, 2],
                    ]
                ),
            },
        )
        if joint is not None and joint["type"] == "free":
            ET.SubElement(el, "freejoint", {"name": "root"})
        elif joint is not None:
            assert joint_name is not None
            armatures[joint_name] = excess
            ET.SubElement(
                el,
                "joint",
                {
                    "name": joint_name,
                    "axis": fmt(joint["axis"]),
                    "range": fmt(joint["range"]),
                    "damping": fmt(joint["damping"]),
                    "frictionloss": fmt(joint["frictionloss"]),
                    "armature": fmt(excess),
                },
            )
            actuated.append((joint_name, float(torque_limit[joint["name"]])))
        add_geoms(el, name, body.get("collision_geoms", []))
        for site in body.get("sites", []):
            site_names = {
                "Pelvis_IMU": "imu",
                "LF_FT": "l_foot_ft",
                "RF_FT": "r_foot_ft",
                "LH_FT": "l_hand_ft",
                "RH_FT": "r_hand_ft",
            }
            s_attrs = {"name": site_names[site["name"]], "size": "0.01"}
            if site.get("pos") is not None:
                s_attrs["pos"] = fmt(site["pos"])
            ET.SubElement(el, "site", s_attrs)
        if name.endswith("_foot"):
            # Sole centre on the ground plane of the foot: the frame the controller plans with.
            ET.SubElement(
                el, "site", {"name": name.replace("_foot", "_sole_site"), "pos": "0.03 0 -0.1585"}
            )
    return worldbody, armatures, actuated


# Standing pose: legs (hip yaw, roll, pitch, knee, ankle pitch, roll) from the upstream "front"
# keyframe; arms as the authors hold them while walking (shoulder2 +-10 deg, shoulder3 +-70 deg,
# elbow -+90 deg; left sign first).
STAND_LEG = (0.0, 0.0, -0.24, 0.6, -0.36, 0.0)
STAND_ARM_DEG = {"shoulder2": (10.0, -10.0), "shoulder3": (70.0, -70.0), "elbow": (-90.0, 90.0)}


def stand_joint_values(joint_names: list[str]) -> dict[str, float]:
    values = dict.fromkeys(joint_names, 0.0)
    for s in ("l", "r"):
        for jn, v in zip(
            ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll"),
            STAND_LEG,
            strict=True,
        ):
            values[f"{s}_{jn}"] = v
    for jn, (left, right) in STAND_ARM_DEG.items():
        values[f"l_{jn}"] = math.radians(left)
        values[f"r_{jn}"] = math.radians(right)
    return values


def build_xml(facts: dict, pelvis_z: float | None = None) -> str:
    root = ET.Element("mujoco", {"model": "tocabi"})
    ET.SubElement(root, "compiler", {"angle": "radian", "autolimits": "true"})
    # Upstream: Euler, Newton 50 iterations, tol 1e-5, dense Jacobian, elliptic cones.
    # noslip is off, and so is Euler's implicit joint damping: see models/README.md.
    option = ET.SubElement(
        root,
        "option",
        {
            "timestep": "0.0005",
            "integrator": "Euler",
            "solver": "Newton",
            "iterations": "50",
            "tolerance": "1e-5",
            "jacobian": "dense",
            "cone": "elliptic",
        },
    )
    ET.SubElement(option, "flag", {"eulerdamp": "disable"})
    default = ET.SubElement(root, "default")
    tocabi = ET.SubElement(default, "default", {"class": "tocabi"})
    ET.SubElement(tocabi, "joint", {"limited": "true"})
    ET.SubElement(tocabi, "motor", {"ctrllimited": "true"})
    # Robot geoms touch the floor (contype 1) but not each other (conaffinity 1 only).
    body_cls = ET.SubElement(tocabi, "default", {"class": "body"})
    ET.SubElement(
        body_cls, "geom", {"contype": "2", "conaffinity": "1", "group": "1", "density": "0"}
    )
    sole_cls = ET.SubElement(tocabi, "default", {"class": "sole"})
    ET.SubElement(
        sole_cls,
        "geom",
        {
            "contype": "2",
            "conaffinity": "1",
            "group": "1",
            "density": "0",
            "friction": "1 0.005 0.0001",
        },
    )

    worldbody, _armatures, actuated = build_tree(facts)
    if pelvis_z is not None:
        worldbody.find("body").set("pos", f"0 0 {pelvis_z:.6f}")  # type: ignore[union-attr]
    root.append(worldbody)

    actuator = ET.SubElement(root, "actuator")
    for joint_name, limit in actuated:
        ET.SubElement(
            actuator,
            "motor",
            {"name": joint_name, "joint": joint_name, "ctrlrange": fmt([-limit, limit])},
        )

    sensor = ET.SubElement(root, "sensor")
    for s in ("l", "r"):
        ET.SubElement(sensor, "force", {"name": f"{s}_foot_force", "site": f"{s}_foot_ft"})
        ET.SubElement(sensor, "torque", {"name": f"{s}_foot_torque", "site": f"{s}_foot_ft"})
    ET.SubElement(sensor, "gyro", {"name": "imu_gyro", "site": "imu"})
    ET.SubElement(sensor, "accelerometer", {"name": "imu_accel", "site": "imu"})
    ET.SubElement(sensor, "framequat", {"name": "imu_quat", "objtype": "site", "objname": "imu"})

    if pelvis_z is not None:
        joint_names = [j for j, _ in actuated]
        values = stand_joint_values(joint_names)
        qpos = [0.0, 0.0, pelvis_z, 1.0, 0.0, 0.0, 0.0] + [values[j] for j in joint_names]
        keyframe = ET.SubElement(root, "keyframe")
        ET.SubElement(
            keyframe,
            "key",
            {
                "name": "stand",
                "qpos": " ".join(f"{v:.6f}" for v in qpos),
                "ctrl": " ".join("0" for _ in joint_names),
            },
        )

    ET.indent(root, space="  ")
    header = (
        "<!-- TOCABI for pushlab: written by models/generate_tocabi.py"
        " from models/tocabi_facts.json. Do not edit by hand. -->\n"
    )
    return header + ET.tostring(root, encoding="unicode") + "\n"


def standing_pelvis_height(xml: str) -> float:
    """Pelvis z that puts the soles' lowest corners exactly on z = 0 in the stand pose."""
    import mujoco

    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    joint_names = [model.joint(i).name for i in range(1, model.njnt)]
    values = stand_joint_values(joint_names)
    data.qpos[:7] = [0, 0, 1.0, 1, 0, 0, 0]
    for jn, v in values.items():
        data.qpos[model.joint(jn).qposadr[0]] = v
    mujoco.mj_kinematics(model, data)
    lowest = math.inf
    for s in ("l", "r"):
        g = model.geom(f"{s}_sole")
        centre = data.geom_xpos[g.id]
        rot = data.geom_xmat[g.id].reshape(3, 3)
        for corner in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3):
            lowest = min(lowest, float((centre + rot @ (corner * g.size))[2]))
    return 1.0 - lowest


def main() -> None:
    facts = json.loads(FACTS_PATH.read_text())
    draft = build_xml(facts)
    pelvis_z = standing_pelvis_height(draft)
    MODEL_PATH.write_text(build_xml(facts, pelvis_z=round(pelvis_z, 6)))


if __name__ == "__main__":
    main()
