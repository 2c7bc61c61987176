"""Contact forces in newtons (quadcal.control.contact_force): the joint-torque estimate against MuJoCo's contact
forces on a standing robot and on legs pushing in mid-air, the calibration's affine map against hand-computed
values, a straight leg."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from quadcal.backends.mujoco_sim import MujocoBackend
from quadcal.control.contact_force import LEG_DAMPING_M, ContactForces, ContactForceSource, vertical_forces_n
from quadcal.model.kinematics import RobotKinematics
from quadcal.profile import FootForceCalibration
from quadcal.robot import LEG_NAMES, Command, SensorState, StartPose
from quadcal.rotations import quat_wxyz_to_matrix, rpy_to_quat_wxyz

G = 9.81
SETTLE_S = 1.5


def _state(q_joint_rad, tau_joint_nm, quat_wxyz=(1.0, 0.0, 0.0, 0.0), raw=(0.0, 0.0, 0.0, 0.0)) -> SensorState:
    return SensorState(t_s=0.0, q_joint_rad=np.asarray(q_joint_rad, float), dq_joint_rad_s=np.zeros(12),
                       tau_joint_nm=np.asarray(tau_joint_nm, float), imu_quat_wxyz=np.asarray(quat_wxyz, float),
                       imu_gyro_rad_s=np.zeros(3), imu_acc_m_s2=np.array([0.0, 0.0, G]),
                       foot_force_raw=np.asarray(raw, float))


@pytest.fixture(scope="module")
def rw(a1_rw_profile_file):
    return a1_rw_profile_file.profile


@pytest.fixture(scope="module")
def kin(rw):
    return RobotKinematics(rw)


@pytest.fixture(scope="module")
def standing(rw, kin):
    """a1_rw standing on the ideal sim on the servo PD (joints not locked: their torques carry the weight),
    settled; with MuJoCo's contact force (world z, on each foot) and the leg's weight share of each foot."""
    q = np.tile(rw.gains.stand_q_rad, 4)
    height = float(-kin.foot_positions_base(q)[:, 2].min() + 0.02)
    be = MujocoBackend(rw, start=StartPose((0.0, 0.0, height + 0.002), (0.0, 0.0, 0.0), tuple(q)))
    cmd = Command.joint_pd(q, rw.gains.lock_kp_nm_per_rad, rw.gains.lock_kd_nm_s_per_rad, be.n_wheels)
    for _ in range(int(round(SETTLE_S / be.control_dt_s))):
        be.write_command(cmd)
        be.advance()
    m, d = be.model, be.data
    contact_n, share_n = np.zeros(4), np.zeros(4)
    wrench = np.zeros(6)
    for i, leg in enumerate(LEG_NAMES):
        geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_foot_geom")
        for c in range(d.ncon):
            con = d.contact[c]
            if geom in (con.geom1, con.geom2):
                mujoco.mj_contactForce(m, d, c, wrench)  # on geom2, in the contact frame (rows: normal, tangents)
                contact_n[i] += (con.frame.reshape(3, 3).T @ wrench[:3])[2] * (1.0 if con.geom2 == geom else -1.0)
        # The leg's weight share, from MuJoCo's own model: at rest the leg's rows read τ + J_wᵀ f = g(q) (world
        # Jacobian of the foot centre, qfrc_bias = g at zero velocity), so −J_w⁻ᵀ τ = f − J_w⁻ᵀ g.
        jacp = np.zeros((3, m.nv))
        mujoco.mj_jacBody(m, d, jacp, None, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_foot"))
        dofs = [int(m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{leg}_{j}_joint")])
                for j in ("hip", "thigh", "calf")]
        share_n[i] = np.linalg.solve(jacp[:, dofs].T, d.qfrc_bias[dofs])[2]
    leg_below_hip_n = float(m.body_subtreemass[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "FR_thigh")]) * G
    return be.read_state(), contact_n, share_n, leg_below_hip_n, float(m.body_subtreemass[1]) * G


def test_torque_estimate_reads_the_standing_contact_force(rw, kin, standing):
    """Each foot's estimate equals MuJoCo's contact force within 0.25 N: the moment of the ≈ 1 N friction forces
    at the sole, a foot radius (2 cm) below the centre the Jacobian is taken at, over the ≈ 0.2 m calf. Torques
    alone (−J⁻ᵀ τ) would miss the leg's weight share, MuJoCo's own J_w⁻ᵀ g (2.5 N a foot, well outside that)."""
    state, contact_n, share_n, leg_below_hip_n, weight_n = standing
    forces = ContactForces(rw, kin)
    assert forces.source is ContactForceSource.JOINT_TORQUE
    est = forces.vertical_n(state)
    assert contact_n.sum() == pytest.approx(weight_n, rel=1e-3)  # the contact forces read back carry the robot
    assert np.all(share_n > 1.0) and np.all(share_n < leg_below_hip_n)
    np.testing.assert_allclose(est, contact_n, atol=0.25)


def test_legs_pushing_in_mid_air_read_no_contact(rw, kin):
    """Free fall, each leg driven by the torques of a 40 N stance push τ = −Jᵀ Rᵀ (0, 0, 40) and no PD: nothing
    touches (MuJoCo has no contact), −J⁻ᵀ τ reads the 40 N commanded, the estimate (leg inertia from the
    differenced encoder rates) reads within 2 N of 0 — what a touchdown test can tell from 10 N — from the
    second tick on (the first has no rates to difference)."""
    q = np.tile(rw.gains.stand_q_rad, 4)
    be = MujocoBackend(rw, start=StartPose((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), tuple(q)))
    forces = ContactForces(rw, kin)
    for tick in range(30):
        s = be.read_state()
        _, jac, _ = kin.leg_state_base(s.q_joint_rad)
        rot = quat_wxyz_to_matrix(s.imu_quat_wxyz)
        cmd = Command.zero(be.n_wheels)
        cmd.tau_joint_nm = np.concatenate([-jac[i].T @ (rot.T @ [0.0, 0.0, 40.0]) for i in range(4)])
        est = forces.vertical_n(s)
        if tick >= 2:  # the torque read is the one applied over the last period
            assert be.data.ncon == 0
            np.testing.assert_allclose(vertical_forces_n(jac, -s.tau_joint_nm, rot), 40.0, rtol=0.02)
            np.testing.assert_allclose(est, 0.0, atol=2.0)
        be.write_command(cmd)
        be.advance()


def test_torque_estimate_inverts_joint_torques_of_a_known_world_force(kin):
    """A pitched and rolled base, bent legs: the torques τ_i = −J_iᵀ Rᵀ F of a known world force F on each foot
    give back F_z, to the damped inverse's relative error (λ/σ_min)² ≈ 6e-5."""
    q = np.tile([0.1, 0.7, -1.5], 4)
    quat = rpy_to_quat_wxyz(0.2, -0.3, 0.5)
    rot = quat_wxyz_to_matrix(quat)
    force_world_n = np.array([[5.0, -3.0, 60.0], [0.0, 2.0, 35.0], [-4.0, 0.0, 80.0], [1.0, 1.0, -10.0]])
    _, jac, _ = kin.leg_state_base(q)
    tau = np.concatenate([-jac[i].T @ (rot.T @ force_world_n[i]) for i in range(4)])
    est = vertical_forces_n(jac, -tau, rot)
    np.testing.assert_allclose(est, force_world_n[:, 2], rtol=1e-4, atol=1e-6)


def test_straight_leg_returns_a_finite_bounded_force(kin):
    """Thigh and calf straight: J is singular (the force along the leg has no torque). The estimate stays finite
    and within |τ|/(2λ) per leg, the damped inverse's largest gain; the bent legs beside it are unaffected."""
    q = np.tile([0.0, 0.9, -1.8], 4)
    q[0:3] = [0.0, 0.0, 0.0]
    _, jac, _ = kin.leg_state_base(q)
    assert np.linalg.svd(jac[0], compute_uv=False).min() < 1e-9
    rng = np.random.default_rng(3)
    for _ in range(20):
        tau = rng.uniform(-33.5, 33.5, 12)
        est = vertical_forces_n(jac, -tau, np.eye(3))
        assert np.isfinite(est).all()
        assert abs(est[0]) <= np.linalg.norm(tau[0:3]) / (2.0 * LEG_DAMPING_M)
        bent = np.array([np.linalg.solve(jac[i].T, -tau[3 * i:3 * i + 3])[2] for i in range(1, 4)])
        np.testing.assert_allclose(est[1:], bent, rtol=1e-3, atol=1e-3)


def test_calibration_maps_raw_readings_by_the_profiles_affine_map(rw):
    """F = (raw − offset)/scale per foot, by hand: (90 − (−10))/2 = 50, (45 − 5)/4 = 10, (−8 − 0)/0.5 = −16,
    (20 − 20)/1.25 = 0; the joints and torques play no part."""
    cal = FootForceCalibration(scale_raw_per_n=(2.0, 4.0, 0.5, 1.25), offset_raw=(-10.0, 5.0, 0.0, 20.0))
    profile = dataclasses.replace(rw, sensors=dataclasses.replace(rw.sensors, foot_force=cal))
    forces = ContactForces(profile)
    assert forces.source is ContactForceSource.CALIBRATION
    state = _state(np.zeros(12), np.full(12, 7.0), raw=(90.0, 45.0, -8.0, 20.0))
    assert forces.vertical_n(state).tolist() == [50.0, 10.0, -16.0, 0.0]
