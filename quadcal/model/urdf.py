"""A URDF of the robot from the same MJCF the model builder assembles (wheel module and payloads included),
for viewers that read URDF and not MJCF (Foxglove's URDF layer).

The MJCF is compiled by MuJoCo and its bodies are read back, so defaults, `fromto` shapes and full inertias
are already resolved. Each body becomes a link named after it; the trunk is the root link (its free joint is
left out: a viewer places it from the logged base pose). A body's hinge becomes a `revolute` joint when
limited and `continuous` when not (the wheels), a slide a `prismatic` one, a body without a joint a `fixed`
one named `<body>_fixed`. A link's frame is its body's frame moved to the joint's anchor (MJCF joints may sit
off their body's origin; URDF joints sit at their child link's origin), so a link's contents shift by −anchor.

Inertials: the body's mass at its CoM, the inertia tensor R·diag(I)·Rᵀ in link axes (R from MuJoCo's
principal frame). Visuals: boxes, spheres and cylinders as such, capsules as a cylinder with a sphere at
each end, in the geom's colour; mesh, plane, height-field and ellipsoid geoms are not drawn.
Limits: effort from the joint's actuator force range (else its actuators' control range × gear), velocity
from the profile (`limits.velocity_rad_s` for the legs, `speed_max_rpm` for a wheel).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import TYPE_CHECKING

import numpy as np

from quadcal.errors import ProfileError
from quadcal.model.builder import MJCF_JOINT_NAMES, mujoco_error_text, robot_xml
from quadcal.profile import Profile
from quadcal.rotations import quat_wxyz_to_matrix, quat_wxyz_to_rpy

if TYPE_CHECKING:
    import mujoco


def robot_urdf(profile: Profile, *, truth: bool = True) -> str:
    """The URDF text of the profile's robot: truth (the simulated robot, payloads as fixed links) or belief
    (the controllers' model, mass_properties applied), as `builder.robot_xml` makes them."""
    import mujoco

    xml = robot_xml(profile, truth=truth)
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise ProfileError(f"{profile.model.robot_mjcf}: MuJoCo rejected the model: "
                           f"{mujoco_error_text(exc)}") from None
    roots = [_body_name(model, b) for b in range(1, model.nbody) if model.body_parentid[b] == 0]
    if len(roots) != 1:
        raise ProfileError(f"{profile.model.robot_mjcf}: URDF needs one root body under <worldbody>, got {roots}")
    velocity_rad_s = {name: profile.limits.velocity_rad_s for name in MJCF_JOINT_NAMES}
    velocity_rad_s.update({w.joint: w.speed_max_rad_s for w in profile.wheels})
    robot = ET.Element("robot", name=profile.name)
    anchors = {0: np.zeros(3)}
    for body in range(1, model.nbody):
        joint = _body_joint(model, body)
        anchors[body] = np.zeros(3) if joint is None else model.jnt_pos[joint].copy()
        link = ET.SubElement(robot, "link", name=_body_name(model, body))
        _add_inertial(link, model, body, anchors[body])
        for geom in range(model.body_geomadr[body], model.body_geomadr[body] + model.body_geomnum[body]):
            _add_visuals(link, model, geom, anchors[body])
        if model.body_parentid[body] != 0:
            _add_joint(robot, model, body, joint, anchors, velocity_rad_s)
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def _body_name(model: "mujoco.MjModel", body: int) -> str:
    return model.body(body).name or f"body{body}"


def _body_joint(model: "mujoco.MjModel", body: int) -> int | None:
    """The body's one joint (None if welded); the root's free joint counts as none."""
    import mujoco

    count, first = int(model.body_jntnum[body]), int(model.body_jntadr[body])
    if count == 0:
        return None
    name = _body_name(model, body)
    if count > 1:
        raise ProfileError(f"URDF: body '{name}' has {count} joints; a URDF link has one")
    kind = int(model.jnt_type[first])
    if kind == mujoco.mjtJoint.mjJNT_FREE:
        if model.body_parentid[body] != 0:
            raise ProfileError(f"URDF: body '{name}' has a free joint below the root")
        return None
    if kind == mujoco.mjtJoint.mjJNT_BALL:
        raise ProfileError(f"URDF: body '{name}' has a ball joint, which URDF cannot express")
    return first


def _origin(parent: ET.Element, xyz: np.ndarray, quat_wxyz: np.ndarray | None = None) -> None:
    rpy = np.zeros(3) if quat_wxyz is None else quat_wxyz_to_rpy(quat_wxyz)
    ET.SubElement(parent, "origin", xyz=_fmt(xyz), rpy=_fmt(rpy))


def _add_inertial(link: ET.Element, model: "mujoco.MjModel", body: int, anchor: np.ndarray) -> None:
    inertial = ET.SubElement(link, "inertial")
    _origin(inertial, model.body_ipos[body] - anchor)
    ET.SubElement(inertial, "mass", value=f"{float(model.body_mass[body]):.12g}")
    rot = quat_wxyz_to_matrix(model.body_iquat[body])
    tensor = rot @ np.diag(model.body_inertia[body]) @ rot.T
    ET.SubElement(inertial, "inertia", {f"i{'xyz'[i]}{'xyz'[j]}": f"{tensor[i, j]:.10g}"
                                        for i in range(3) for j in range(i, 3)})


def _add_visuals(link: ET.Element, model: "mujoco.MjModel", geom: int, anchor: np.ndarray) -> None:
    import mujoco

    kind, size = int(model.geom_type[geom]), model.geom_size[geom]  # int: mjtGeom == np.int32 is False
    pos, quat = model.geom_pos[geom] - anchor, model.geom_quat[geom]
    name = model.geom(geom).name or f"geom{geom}"
    shapes: list[tuple[str, dict[str, str], np.ndarray]] = []
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        shapes.append(("box", {"size": _fmt(2.0 * size)}, pos))
    elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        shapes.append(("sphere", {"radius": f"{size[0]:.12g}"}, pos))
    elif kind in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE):
        shapes.append(("cylinder", {"radius": f"{size[0]:.12g}", "length": f"{2.0 * size[1]:.12g}"}, pos))
        if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            axis = quat_wxyz_to_matrix(quat)[:, 2] * size[1]
            shapes += [("sphere", {"radius": f"{size[0]:.12g}"}, pos + end) for end in (axis, -axis)]
    rgba = model.mat_rgba[model.geom_matid[geom]] if model.geom_matid[geom] >= 0 else model.geom_rgba[geom]
    for i, (shape, attributes, centre) in enumerate(shapes):
        visual = ET.SubElement(link, "visual", name=name if i == 0 else f"{name}_{i}")
        _origin(visual, centre, quat)
        ET.SubElement(ET.SubElement(visual, "geometry"), shape, attributes)
        material = ET.SubElement(visual, "material", name=f"{name}_colour")
        ET.SubElement(material, "color", rgba=" ".join(f"{float(c):.6g}" for c in rgba))  # float32 in MuJoCo


def _add_joint(robot: ET.Element, model: "mujoco.MjModel", body: int, joint: int | None,
               anchors: dict[int, np.ndarray], velocity_rad_s: dict[str, float]) -> None:
    import mujoco

    parent = int(model.body_parentid[body])
    xyz = model.body_pos[body] + quat_wxyz_to_matrix(model.body_quat[body]) @ anchors[body] - anchors[parent]
    child = _body_name(model, body)
    if joint is None:
        element = ET.SubElement(robot, "joint", name=f"{child}_fixed", type="fixed")
    else:
        name = model.joint(joint).name
        if int(model.jnt_type[joint]) == mujoco.mjtJoint.mjJNT_SLIDE:
            kind = "prismatic"
        else:
            kind = "revolute" if model.jnt_limited[joint] else "continuous"
        element = ET.SubElement(robot, "joint", name=name, type=kind)
    _origin(element, xyz, model.body_quat[body])
    ET.SubElement(element, "parent", link=_body_name(model, parent))
    ET.SubElement(element, "child", link=child)
    if joint is None:
        return
    ET.SubElement(element, "axis", xyz=_fmt(model.jnt_axis[joint]))
    if name not in velocity_rad_s:
        raise ProfileError(f"URDF: joint '{name}' is neither a leg joint nor a profile wheel: no velocity limit")
    limit = {"effort": f"{_effort_limit(model, joint):.12g}", "velocity": f"{velocity_rad_s[name]:.12g}"}
    if model.jnt_limited[joint]:
        limit.update(lower=f"{model.jnt_range[joint][0]:.12g}", upper=f"{model.jnt_range[joint][1]:.12g}")
    ET.SubElement(element, "limit", limit)
    dof = model.jnt_dofadr[joint]
    ET.SubElement(element, "dynamics", damping=f"{model.dof_damping[dof]:.12g}")


def _effort_limit(model: "mujoco.MjModel", joint: int) -> float:
    """The joint's force/torque limit: its actuator force range, else its actuators' control range × gear."""
    import mujoco

    if model.jnt_actfrclimited[joint]:
        return float(np.max(np.abs(model.jnt_actfrcrange[joint])))
    efforts = [float(np.max(np.abs(model.actuator_ctrlrange[a])) * abs(model.actuator_gear[a][0]))
               for a in range(model.nu)
               if int(model.actuator_trntype[a]) == mujoco.mjtTrn.mjTRN_JOINT and model.actuator_trnid[a][0] == joint
               and model.actuator_ctrllimited[a]]
    if not efforts:
        raise ProfileError(f"URDF: joint '{model.joint(joint).name}' has no force range and no limited actuator")
    return max(efforts)


def _fmt(v: np.ndarray) -> str:
    return " ".join(f"{float(x):.12g}" for x in v)
