"""The URDF generated from the MJCF agrees with Pinocchio's own reading of that MJCF: masses (per joint, and
the total summed by hand from FACTS §1/§2), inertias, joint types and limits, joint axes and foot placements
at random configurations; with the wheel module, a payload, and a joint anchored off its body's origin."""

from __future__ import annotations

import dataclasses
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from quadcal.model.builder import robot_xml
from quadcal.model.urdf import robot_urdf
from quadcal.profile import Payload, Profile, load_profile
from quadcal.resources import data_root

A1_MASS_KG = 6.0 + 4 * (0.696 + 1.013 + 0.166 + 0.06)  # trunk + four legs (hip, thigh, calf, foot)
MODULE_MASS_KG = 2.28 + 1.13 + 1.30  # box, roll wheel, pitch wheel
FEET = ("FR_foot", "FL_foot", "RR_foot", "RL_foot")
TOL = 1e-9


def _models(profile: Profile) -> tuple[pin.Model, pin.Model, str]:
    """(model from our URDF, model from the MJCF by Pinocchio's MJCF parser, the URDF text)."""
    urdf = robot_urdf(profile)
    from_urdf = pin.buildModelFromXML(urdf, pin.JointModelFreeFlyer())
    with tempfile.NamedTemporaryFile("w", suffix=".xml") as tmp:
        tmp.write(robot_xml(profile, truth=True))
        tmp.flush()
        from_mjcf = pin.buildModelFromMJCF(tmp.name)
    return from_urdf, from_mjcf, urdf


def _q(model: pin.Model, base_pos: np.ndarray, base_quat_xyzw: np.ndarray, angles: dict[str, float]) -> np.ndarray:
    """A configuration by joint name; continuous joints (nq 2) take (cos, sin)."""
    q = pin.neutral(model)
    q[0:3], q[3:7] = base_pos, base_quat_xyzw
    for j in range(2, model.njoints):
        name, idx, nq = model.names[j], model.joints[j].idx_q, model.joints[j].nq
        q[idx:idx + nq] = [angles[name]] if nq == 1 else [np.cos(angles[name]), np.sin(angles[name])]
    return q


def _joint_limits(model: pin.Model) -> dict[str, tuple[float, float, float] | None]:
    """name -> (lower, upper, effort), or None for an unbounded joint (infinite range, or continuous: nq 2)."""
    out: dict[str, tuple[float, float, float] | None] = {}
    for j in range(2, model.njoints):
        iq, iv = model.joints[j].idx_q, model.joints[j].idx_v
        lo, hi = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
        bounded = model.joints[j].nq == 1 and np.isfinite(lo)
        out[model.names[j]] = (float(lo), float(hi), float(model.effortLimit[iv])) if bounded else None
    return out


def _world_axis(model: pin.Model, data: pin.Data, name: str) -> np.ndarray:
    """A one-dof joint's axis in the world: the angular part of its own column of the world Jacobian."""
    j = model.getJointId(name)
    return pin.getJointJacobian(model, data, j, pin.WORLD)[3:, model.joints[j].idx_v]


def _check_agreement(profile: Profile, total_mass_kg: float) -> str:
    from_urdf, from_mjcf, urdf = _models(profile)
    names = sorted(from_mjcf.names[2:])
    assert sorted(from_urdf.names[2:]) == names
    masses = [sum(m.inertias[j].mass for j in range(m.njoints)) for m in (from_urdf, from_mjcf)]
    assert masses == pytest.approx([total_mass_kg] * 2, abs=1e-9)
    for name in names:  # each joint's body (with what is welded to it) has the same inertia
        a, b = from_urdf.inertias[from_urdf.getJointId(name)], from_mjcf.inertias[from_mjcf.getJointId(name)]
        assert a.mass == pytest.approx(b.mass, abs=TOL)
        np.testing.assert_allclose(a.lever, b.lever, atol=TOL)
        np.testing.assert_allclose(a.inertia, b.inertia, atol=TOL)
    limits = _joint_limits(from_mjcf)
    assert _joint_limits(from_urdf) == limits
    ranges = {n: (-np.pi, np.pi) if lim is None else lim[:2] for n, lim in limits.items()}
    rng = np.random.default_rng(19)
    data_u, data_m = from_urdf.createData(), from_mjcf.createData()
    for _ in range(5):
        pos, quat = rng.uniform(-1, 1, 3), rng.normal(size=4)
        angles = {n: rng.uniform(*ranges[n]) for n in names}
        q_u = _q(from_urdf, pos, quat / np.linalg.norm(quat), angles)
        q_m = _q(from_mjcf, pos, quat / np.linalg.norm(quat), angles)
        for model, data, q in ((from_urdf, data_u, q_u), (from_mjcf, data_m, q_m)):
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
        for foot in FEET:
            a = data_u.oMf[from_urdf.getFrameId(foot, pin.BODY)]
            b = data_m.oMf[from_mjcf.getFrameId(foot, pin.BODY)]
            np.testing.assert_allclose(a.translation, b.translation, atol=TOL)
            np.testing.assert_allclose(a.rotation, b.rotation, atol=TOL)
        for name in names:  # the joint's axis in the world: the angular column of its Jacobian
            axis_u, axis_m = (_world_axis(m, d, name) for m, d in ((from_urdf, data_u), (from_mjcf, data_m)))
            np.testing.assert_allclose(axis_u, axis_m, atol=TOL)
            assert np.linalg.norm(axis_u) == pytest.approx(1.0, abs=1e-12)
    return urdf


def test_a1_urdf_agrees_with_the_mjcf(a1_profile_file) -> None:
    urdf = _check_agreement(a1_profile_file.profile, A1_MASS_KG)
    root = ET.fromstring(urdf)
    joints = {j.get("name"): j for j in root.iter("joint")}
    assert sorted(n for n, j in joints.items() if j.get("type") == "revolute") == sorted(
        f"{leg}_{part}_joint" for leg in ("FR", "FL", "RR", "RL") for part in ("hip", "thigh", "calf"))
    limit = joints["FR_calf_joint"].find("limit").attrib
    assert {k: float(v) for k, v in limit.items()} == {"effort": 33.5, "velocity": 21.0, "lower": -2.696534,
                                                       "upper": -0.916298}
    assert joints["FR_foot_fixed"].get("type") == "fixed"
    shapes = [g[0].tag for link in root.iter("link") if link.get("name") == "FR_calf" for g in link.iter("geometry")]
    assert shapes == ["cylinder", "sphere", "sphere"]  # the calf capsule


def test_wheel_module_urdf_agrees_with_the_mjcf(a1_rw_profile_file) -> None:
    urdf = _check_agreement(a1_rw_profile_file.profile, A1_MASS_KG + MODULE_MASS_KG)
    joints = {j.get("name"): j for j in ET.fromstring(urdf).iter("joint")}
    roll = joints["roll_wheel_joint"]
    assert roll.get("type") == "continuous" and roll.find("axis").get("xyz") == "1 0 0"
    assert float(roll.find("limit").get("velocity")) == pytest.approx(1900 * 2 * np.pi / 60)
    assert float(roll.find("limit").get("effort")) == 5.0
    assert joints["rw_module_fixed"].get("type") == "fixed"


def test_payload_and_off_origin_joint_anchor(tmp_path: Path, write_yaml) -> None:
    """A hinge anchored off its body's origin (URDF has no such thing) and a payload welded to the trunk."""
    mjcf = (data_root() / "models" / "a1.xml").read_text().replace(
        '<joint name="FR_calf_joint" axis="0 1 0"', '<joint name="FR_calf_joint" pos="0.01 -0.02 0.03" axis="0 1 0"')
    (tmp_path / "a1_anchored.xml").write_text(mjcf)
    path = write_yaml("anchored.yaml", f"""
        inherits: {data_root() / 'profiles' / 'a1_rw.yaml'}
        name: anchored
        model:
          robot_mjcf: a1_anchored.xml
        """)
    profile = load_profile(path).profile
    profile = dataclasses.replace(profile, simulation=dataclasses.replace(
        profile.simulation, payloads=(Payload(mass_kg=1.5, pos_in_base_m=(0.05, -0.02, 0.08)),)))
    _check_agreement(profile, A1_MASS_KG + MODULE_MASS_KG + 1.5)
