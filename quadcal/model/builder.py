"""One MJCF for both engines: the A1 from `models/`, the wheel module attached on the trunk, and a scene.

Two variants of the robot XML come out of a profile:
- truth (MuJoCo, the simulated robot): the MJCF plus the profile's `simulation.payloads` welded to the trunk;
- belief (Pinocchio and the controllers): the MJCF plus `mass_properties` corrections, never the payloads.
Pinocchio reads only the robot (first body under worldbody); MuJoCo gets the robot merged with the scene.
"""

from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from quadcal.robot import JOINT_NAMES
from quadcal.errors import ProfileError
from quadcal.profile import Profile

if TYPE_CHECKING:
    import mujoco
    import pinocchio

MJCF_JOINT_NAMES = tuple(f"{name}_joint" for name in JOINT_NAMES)


def _parse(path: Path, what: str) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ProfileError(f"{path}: {what} is not valid XML: {exc}") from None


def _section(root: ET.Element, tag: str) -> ET.Element:
    found = root.find(tag)
    if found is None:
        found = ET.SubElement(root, tag)
    return found


def _trunk(root: ET.Element, path: Path) -> ET.Element:
    trunk = root.find("./worldbody/body")
    if trunk is None:
        raise ProfileError(f"{path}: robot MJCF has no body under <worldbody>")
    return trunk


def robot_xml(profile: Profile, *, truth: bool) -> str:
    """The robot MJCF as a string: truth adds simulation payloads, belief applies mass_properties."""
    path = profile.model.robot_mjcf
    root = _parse(path, "robot MJCF")
    trunk = _trunk(root, path)
    if profile.model.wheel_module_mjcf is not None:
        _attach_module(root, trunk, profile.model.wheel_module_mjcf)
    if truth:
        for i, load in enumerate(profile.simulation.payloads):
            body = ET.SubElement(trunk, "body", name=f"payload_{i}", pos=_fmt(load.pos_in_base_m))
            ET.SubElement(body, "inertial", pos="0 0 0", mass=f"{max(load.mass_kg, 1e-9):.9g}",
                          diaginertia="1e-6 1e-6 1e-6")
        _section(root, "option").set("timestep", f"{profile.simulation.physics_dt_s:.9g}")
    else:
        _shift_trunk_com(root, trunk, np.asarray(profile.mass_properties.com_offset_in_base_m))
    return ET.tostring(root, encoding="unicode")


def _attach_module(root: ET.Element, trunk: ET.Element, module_path: Path) -> None:
    module = _parse(module_path, "wheel module MJCF")
    bodies = module.findall("./worldbody/body")
    if not bodies:
        raise ProfileError(f"{module_path}: wheel module MJCF has no body under <worldbody>")
    trunk.extend(bodies)
    for tag in ("actuator", "sensor", "default", "asset"):
        part = module.find(tag)
        if part is not None:
            _section(root, tag).extend(list(part))


def _shift_trunk_com(root: ET.Element, trunk: ET.Element, offset_m: np.ndarray) -> None:
    """Move the whole-robot CoM by offset: shift the trunk's CoM by offset·m_total/m_trunk."""
    if not np.any(offset_m):
        return
    masses = [float(e.get("mass", "0")) for e in root.iter("inertial")]
    inertial = trunk.find("inertial")
    mass = None if inertial is None else inertial.get("mass")
    if inertial is None or mass is None:
        raise ProfileError("model: the trunk has no <inertial mass=...>, so its CoM cannot be shifted")
    m_trunk = float(mass)
    pos = np.array([float(v) for v in inertial.get("pos", "0 0 0").split()])
    inertial.set("pos", _fmt(pos + offset_m * sum(masses) / m_trunk))


def scene_xml(profile: Profile, scene_mjcf: Path | None = None,
              geom_overrides: tuple[tuple[str, str, str], ...] = ()) -> str:
    """The MuJoCo world: the truth robot merged with a scene file (its worldbody, assets, visual), with
    named scene geoms' attributes overridden by (geom, attribute, value) triples."""
    root = ET.fromstring(robot_xml(profile, truth=True))
    scene_path = scene_mjcf or profile.model.scene_mjcf
    scene = _parse(scene_path, "scene MJCF")
    for name, attr, value in geom_overrides:
        geom = scene.find(f".//geom[@name='{name}']")
        if geom is None:
            raise ProfileError(f"{scene_path}: scene has no geom '{name}' to set {attr} on")
        geom.set(attr, value)
    for tag in ("asset", "worldbody", "default", "visual", "equality", "contact"):
        part = scene.find(tag)
        if part is not None:
            _section(root, tag).extend(list(part))
    equality = _section(root, "equality")
    for joint in MJCF_JOINT_NAMES:  # inactive locks; the MuJoCo backend sets their targets and switches them on
        ET.SubElement(equality, "joint", name=f"lock_{joint}", joint1=joint, polycoef="0 0 0 0 0", active="false")
    return ET.tostring(root, encoding="unicode")


def load_mujoco(profile: Profile, scene_mjcf: Path | None = None,
                geom_overrides: tuple[tuple[str, str, str], ...] = ()) -> "mujoco.MjModel":
    import mujoco

    xml = scene_xml(profile, scene_mjcf, geom_overrides)
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise ProfileError(f"{profile.model.robot_mjcf}: MuJoCo rejected the model: "
                           f"{mujoco_error_text(exc)}") from None


def mujoco_error_text(exc: ValueError) -> str:
    """MuJoCo's compile error (several lines: the error, then the element) on one line."""
    return "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())


def load_pinocchio(profile: Profile) -> "pinocchio.Model":
    """Pinocchio model of the belief robot (free-flyer root), read from the same MJCF."""
    import pinocchio as pin

    xml = robot_xml(profile, truth=False)
    with tempfile.NamedTemporaryFile("w", suffix=".xml", delete=True) as tmp:
        tmp.write(xml)
        tmp.flush()
        return pin.buildModelFromMJCF(tmp.name)


def _fmt(v: np.ndarray | tuple[float, ...]) -> str:
    return " ".join(f"{float(x):.12g}" for x in v)
