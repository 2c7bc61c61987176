"""MuJoCo (the simulated robot) and Pinocchio (the controllers' belief) are built from the same MJCF and must
agree: mass, CoM, foot positions, Jacobians, composite inertia. Payloads change only MuJoCo's robot,
mass_properties.com_offset_in_base_m only Pinocchio's."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from quadcal.robot import LEG_NAMES
from quadcal.model.builder import MJCF_JOINT_NAMES, load_mujoco, load_pinocchio
from quadcal.model.kinematics import RobotKinematics
from quadcal.rotations import quat_wxyz_to_matrix
from quadcal.profile import MassProperties, Payload

N_CONFIGS = 20
TOL = 1e-9


class Pair:
    """One profile's MuJoCo model/data and Pinocchio kinematics, with helpers to pose both identically."""

    def __init__(self, profile):
        self.profile = profile
        self.m = load_mujoco(profile)
        self.d = mujoco.MjData(self.m)
        self.kin = RobotKinematics(profile)
        m = self.m
        self.trunk = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "trunk")
        self.feet = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_foot") for leg in LEG_NAMES]
        legs = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in MJCF_JOINT_NAMES]
        self.leg_qadr = m.jnt_qposadr[legs]
        self.leg_vadr = m.jnt_dofadr[legs]
        self.leg_range = m.jnt_range[legs]
        wheels = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, w.joint) for w in profile.wheels]
        self.wheel_qadr = m.jnt_qposadr[wheels].astype(int)
        self.wheel_vadr = m.jnt_dofadr[wheels].astype(int)

    def random_config(self, rng):
        pos = rng.uniform(-1.0, 1.0, 3)
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        qj = rng.uniform(self.leg_range[:, 0], self.leg_range[:, 1])
        wheels = rng.uniform(-np.pi, np.pi, len(self.wheel_qadr))
        return pos, quat, qj, wheels

    def pose_mujoco(self, pos, quat, qj, wheels):
        d = self.d
        d.qpos[:] = 0.0
        d.qpos[0:3] = pos
        d.qpos[3:7] = quat
        d.qpos[self.leg_qadr] = qj
        d.qpos[self.wheel_qadr] = wheels
        mujoco.mj_kinematics(self.m, d)
        mujoco.mj_comPos(self.m, d)


@pytest.fixture(scope="module", params=["a1", "a1_rw"])
def pair(request):
    from quadcal.profile import load_profile

    return Pair(load_profile(request.param).profile)


def _configs(pair, n=N_CONFIGS, seed=0):
    rng = np.random.default_rng(seed)
    return [pair.random_config(rng) for _ in range(n)]


def test_no_payload_or_offset_in_shipped_profiles(pair):
    assert pair.profile.simulation.payloads == ()
    assert not any(pair.profile.mass_properties.com_offset_in_base_m)


def test_total_mass_agrees(pair):
    m_mj = float(pair.m.body_subtreemass[pair.trunk])
    m_pin = float(pin.computeTotalMass(pair.kin.model))
    assert m_mj == pytest.approx(m_pin, abs=TOL)
    assert pair.kin.mass_kg == pytest.approx(m_mj, abs=TOL)
    # and both equal the MJCF's own sum of masses (robot bodies only; the world body has none)
    assert m_mj == pytest.approx(float(pair.m.body_mass[1:].sum()), abs=TOL)
    expected = 13.74 if not pair.profile.has_wheels else 13.74 + 4.71
    assert m_mj == pytest.approx(expected, abs=1e-9)


def test_com_and_feet_agree_at_random_configs(pair):
    kin = pair.kin
    for pos, quat, qj, wheels in _configs(pair):
        pair.pose_mujoco(pos, quat, qj, wheels)
        q = kin.q_pin(pos, quat, qj, wheels)
        com_pin = np.array(pin.centerOfMass(kin.model, kin.data, q))
        np.testing.assert_allclose(com_pin, pair.d.subtree_com[pair.trunk], atol=TOL, rtol=0)
        feet_mj = pair.d.xpos[pair.feet]
        np.testing.assert_allclose(kin.foot_positions_world(q), feet_mj, atol=TOL, rtol=0)
        # base-frame quantities (base at identity) are the world ones expressed in the base frame
        rot = quat_wxyz_to_matrix(quat)
        np.testing.assert_allclose(kin.foot_positions_base(qj), (feet_mj - pos) @ rot, atol=TOL, rtol=0)
        np.testing.assert_allclose(kin.com_base(qj), rot.T @ (pair.d.subtree_com[pair.trunk] - pos),
                                   atol=TOL, rtol=0)


def test_q_pin_conventions(pair):
    pos, quat, qj, wheels = _configs(pair, 1, seed=3)[0]
    q = pair.kin.q_pin(pos, quat, qj, wheels)
    assert q.shape == (pair.kin.model.nq,) == (pair.m.nq,)
    np.testing.assert_array_equal(q[3:7], [quat[1], quat[2], quat[3], quat[0]])  # (x, y, z, w)
    placement = pin.XYZQUATToSE3(q[0:7])
    np.testing.assert_allclose(placement.rotation, quat_wxyz_to_matrix(quat), atol=1e-12)


def test_foot_jacobians_world_finite_differences(pair):
    kin, eps = pair.kin, 1e-6
    nv = kin.model.nv
    for pos, quat, qj, wheels in _configs(pair, 5, seed=1):
        q = kin.q_pin(pos, quat, qj, wheels)
        jac = kin.foot_jacobians_world(q)
        assert jac.shape == (4, 3, nv)
        fd = np.empty_like(jac)
        for k in range(nv):
            v = np.zeros(nv)
            v[k] = eps
            plus = kin.foot_positions_world(pin.integrate(kin.model, q, v))
            minus = kin.foot_positions_world(pin.integrate(kin.model, q, -v))
            fd[:, :, k] = (plus - minus) / (2 * eps)
        np.testing.assert_allclose(jac, fd, atol=1e-7, rtol=0)
        # base linear velocity is in the base frame in Pinocchio: dp/dv_base = R
        rot = quat_wxyz_to_matrix(quat)
        for i in range(4):
            np.testing.assert_allclose(jac[i, :, 0:3], rot, atol=1e-12)
            # each foot depends on its own leg's three joints only, never on the wheels
            others = np.delete(np.arange(12), np.arange(3 * i, 3 * i + 3))
            np.testing.assert_allclose(jac[i, :, 6 + others], 0.0, atol=1e-12)
            np.testing.assert_allclose(jac[i, :, 18:], 0.0, atol=1e-12)


def test_leg_jacobians_base_finite_differences(pair):
    kin, eps = pair.kin, 1e-6
    for pos, quat, qj, wheels in _configs(pair, 5, seed=2):
        jac = kin.leg_jacobians_base(qj)
        assert jac.shape == (4, 3, 3)
        for i in range(4):
            for j in range(3):
                dq = np.zeros(12)
                dq[3 * i + j] = eps
                fd = (kin.foot_positions_base(qj + dq)[i] - kin.foot_positions_base(qj - dq)[i]) / (2 * eps)
                np.testing.assert_allclose(jac[i][:, j], fd, atol=1e-7, rtol=0)
        # the world Jacobian's leg block is the base one rotated into the world
        jw = kin.foot_jacobians_world(kin.q_pin(pos, quat, qj, wheels))
        rot = quat_wxyz_to_matrix(quat)
        for i in range(4):
            np.testing.assert_allclose(jw[i, :, 6 + 3 * i:9 + 3 * i], rot @ jac[i], atol=1e-12)


def test_foot_jacobians_against_mujoco_jac_body(pair):
    kin, m, d = pair.kin, pair.m, pair.d
    for pos, quat, qj, wheels in _configs(pair, 8, seed=4):
        pair.pose_mujoco(pos, quat, qj, wheels)
        jac = kin.foot_jacobians_world(kin.q_pin(pos, quat, qj, wheels))
        for i, body in enumerate(pair.feet):
            jacp = np.zeros((3, m.nv))
            mujoco.mj_jacBody(m, d, jacp, None, body)
            np.testing.assert_allclose(jac[i][:, 6:18], jacp[:, pair.leg_vadr], atol=TOL, rtol=0)
            # MuJoCo's free-joint angular velocity is in the body frame, like Pinocchio's
            np.testing.assert_allclose(jac[i][:, 3:6], jacp[:, 3:6], atol=TOL, rtol=0)
            np.testing.assert_allclose(jacp[:, 0:3], np.eye(3), atol=1e-12)  # MuJoCo linear dofs are world
            if len(pair.wheel_vadr):
                np.testing.assert_allclose(jacp[:, pair.wheel_vadr], 0.0, atol=1e-12)


def _parallel_axis_inertia(m, d, bodies):
    """Inertia of `bodies` about their joint CoM, world axes, summed independently from MuJoCo's data."""
    masses = m.body_mass[bodies]
    com = (masses[:, None] * d.xipos[bodies]).sum(axis=0) / masses.sum()
    total = np.zeros((3, 3))
    for b in bodies:
        rot = d.ximat[b].reshape(3, 3)
        r = d.xipos[b] - com
        total += rot @ np.diag(m.body_inertia[b]) @ rot.T + m.body_mass[b] * (r @ r * np.eye(3) - np.outer(r, r))
    return total, com


def test_composite_inertia_against_parallel_axis_sum(pair):
    kin, m = pair.kin, pair.m
    bodies = [b for b in range(1, m.nbody)]
    rng = np.random.default_rng(5)
    stand = np.tile(pair.profile.gains.stand_q_rad, 4)
    for qj in [stand] + [rng.uniform(pair.leg_range[:, 0], pair.leg_range[:, 1]) for _ in range(5)]:
        pair.pose_mujoco(np.zeros(3), np.array([1.0, 0, 0, 0]), qj, np.zeros(len(pair.wheel_qadr)))
        expected, com = _parallel_axis_inertia(m, pair.d, bodies)
        np.testing.assert_allclose(com, kin.com_base(qj), atol=TOL)
        got = kin.composite_inertia_base(qj)
        np.testing.assert_allclose(got, got.T, atol=1e-12)
        np.testing.assert_allclose(got, expected, atol=TOL, rtol=0)
        assert np.all(np.linalg.eigvalsh(got) > 0)


def test_inertia_override(pair):
    profile = dataclasses.replace(pair.profile, mass_properties=MassProperties(inertia_kgm2=(0.1, 0.2, 0.3)))
    got = RobotKinematics(profile).composite_inertia_base(np.tile(profile.gains.stand_q_rad, 4))
    np.testing.assert_array_equal(got, np.diag([0.1, 0.2, 0.3]))


# --- truth vs belief: payloads only in MuJoCo, com offset only in Pinocchio ---------------------------
PAYLOADS = (Payload(mass_kg=2.0, pos_in_base_m=(0.10, -0.05, 0.08)),
            Payload(mass_kg=0.5, pos_in_base_m=(-0.15, 0.06, 0.02)))


def test_payload_moves_mujoco_com_only(pair):
    loaded = Pair(dataclasses.replace(
        pair.profile, simulation=dataclasses.replace(pair.profile.simulation, payloads=PAYLOADS)))
    m0 = float(pair.m.body_subtreemass[pair.trunk])
    m_pay = sum(p.mass_kg for p in PAYLOADS)
    assert float(loaded.m.body_subtreemass[loaded.trunk]) == pytest.approx(m0 + m_pay, abs=TOL)
    assert loaded.kin.mass_kg == pytest.approx(pair.kin.mass_kg, abs=TOL)
    for pos, quat, qj, wheels in _configs(pair, 6, seed=6):
        pair.pose_mujoco(pos, quat, qj, wheels)
        loaded.pose_mujoco(pos, quat, qj, wheels)
        rot = quat_wxyz_to_matrix(quat)
        c0 = pair.d.subtree_com[pair.trunk]
        weighted = m0 * c0 + sum(p.mass_kg * (pos + rot @ np.array(p.pos_in_base_m)) for p in PAYLOADS)
        np.testing.assert_allclose(loaded.d.subtree_com[loaded.trunk], weighted / (m0 + m_pay), atol=TOL)
        # the belief model ignores simulation payloads
        q = pair.kin.q_pin(pos, quat, qj, wheels)
        np.testing.assert_allclose(pin.centerOfMass(loaded.kin.model, loaded.kin.data, q),
                                   pin.centerOfMass(pair.kin.model, pair.kin.data, q), atol=TOL)
    assert load_pinocchio(loaded.profile).nq == pair.kin.model.nq


def test_com_offset_moves_pinocchio_com_exactly(pair):
    offset = np.array([0.012, -0.021, 0.004])
    shifted_profile = dataclasses.replace(
        pair.profile, mass_properties=MassProperties(com_offset_in_base_m=tuple(offset)))
    shifted = RobotKinematics(shifted_profile)
    assert shifted.mass_kg == pytest.approx(pair.kin.mass_kg, abs=TOL)
    for pos, quat, qj, wheels in _configs(pair, 6, seed=7):
        np.testing.assert_allclose(shifted.com_base(qj) - pair.kin.com_base(qj), offset, atol=TOL, rtol=0)
        q = pair.kin.q_pin(pos, quat, qj, wheels)
        com0 = np.array(pin.centerOfMass(pair.kin.model, pair.kin.data, q))
        com1 = np.array(pin.centerOfMass(shifted.model, shifted.data, q))
        np.testing.assert_allclose(com1 - com0, quat_wxyz_to_matrix(quat) @ offset, atol=TOL, rtol=0)
        # feet do not move
        np.testing.assert_allclose(shifted.foot_positions_world(q), pair.kin.foot_positions_world(q), atol=TOL)
    # the simulated robot (truth) does not see the controller's belief
    m_shift = load_mujoco(shifted_profile)
    np.testing.assert_array_equal(m_shift.body_ipos, pair.m.body_ipos)
