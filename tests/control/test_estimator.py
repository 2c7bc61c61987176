"""Leg-IMU state estimator: the compiled 2×2-covariance filter against the plain 6×6 Kalman filter, and
leg odometry on a robot moving at a known velocity."""

import numpy as np
import pytest

from quadcal.robot import SensorState
from quadcal.control.estimator import GRAVITY_WORLD_M_S2, LegImuEstimator
from quadcal.model.kinematics import RobotKinematics
from quadcal.profile import load_profile
from quadcal.rotations import quat_wxyz_to_matrix, rpy_to_quat_wxyz

DT_S = 0.001


@pytest.fixture(scope="module")
def kin() -> RobotKinematics:
    return RobotKinematics(load_profile("a1_rw").profile)


def _state(rng: np.random.Generator, q: np.ndarray) -> SensorState:
    return SensorState(t_s=0.0, q_joint_rad=q, dq_joint_rad_s=rng.normal(0, 1.0, 12), tau_joint_nm=np.zeros(12),
                       imu_quat_wxyz=rpy_to_quat_wxyz(*rng.normal(0, 0.1, 3)), imu_gyro_rad_s=rng.normal(0, 0.5, 3),
                       imu_acc_m_s2=np.array([0.0, 0.0, 9.81]) + rng.normal(0, 1.0, 3),
                       wheel_speed_rad_s=np.zeros(2), foot_force_raw=np.zeros(4))


class _Reference6x6:
    """The filter as the module docstring states it, written out with the full 6×6 covariance."""

    def __init__(self, est: LegImuEstimator, kin: RobotKinematics):
        self.kin, self.x, self.p = kin, est.x.copy(), np.kron(est.p_cov, np.eye(3))
        self.f = np.eye(6)
        self.f[0:3, 3:6] = DT_S * np.eye(3)
        g = np.repeat([0.5 * DT_S ** 2, DT_S], 3)
        self.q = np.diag(g * g * est.q_acc)
        self.r = np.repeat([est.r_pos, est.r_vel], 3)
        self.anchor, self.was = est.foot_anchor_world.copy(), est.was_stance.copy()

    def update(self, s: SensorState, stance: np.ndarray) -> None:
        rot = quat_wxyz_to_matrix(s.imu_quat_wxyz)
        feet_b, jac, _ = self.kin.leg_state_base(s.q_joint_rad)
        acc = rot @ s.imu_acc_m_s2 + GRAVITY_WORLD_M_S2
        self.x[0:3] += DT_S * self.x[3:6] + 0.5 * DT_S ** 2 * acc
        self.x[3:6] += DT_S * acc
        self.p = self.f @ self.p @ self.f.T + self.q
        new = stance & ~self.was
        self.anchor[new] = self.x[0:3] + feet_b[new] @ rot.T
        self.was = stance.copy()
        legs = np.flatnonzero(stance)
        if legs.size:
            v_b = np.einsum("lij,lj->li", jac, s.dq_joint_rad_s.reshape(4, 3))[legs]
            vel = -(v_b + np.cross(s.imu_gyro_rad_s, feet_b[legs])) @ rot.T
            pos = self.anchor[legs] - feet_b[legs] @ rot.T
            z = np.r_[pos.mean(axis=0), vel.mean(axis=0)]
            k = np.linalg.solve(self.p + np.diag(self.r / legs.size), self.p).T
            self.x = self.x + k @ (z - self.x)
            self.p = self.p - k @ self.p


def test_compiled_filter_equals_the_full_kalman_filter(kin: RobotKinematics) -> None:
    rng = np.random.default_rng(7)
    q0 = np.tile([0.0, 0.85, -1.7], 4)
    est = LegImuEstimator(kin, DT_S)
    est.reset(_state(rng, q0), np.array([0.1, -0.2, 0.3]))
    ref = _Reference6x6(est, kin)
    for tick in range(300):
        stance = np.array([True, False, False, True]) if (tick // 50) % 2 else np.array([False, True, True, False])
        if tick % 97 == 0:
            stance = np.zeros(4, bool)  # a flight phase: predict only
        s = _state(rng, q0 + rng.normal(0, 0.05, 12))
        out = est.update(s, stance)
        ref.update(s, stance)
        np.testing.assert_allclose(out.pos_world_m, ref.x[0:3], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(out.vel_world_m_s, ref.x[3:6], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.kron(est.p_cov, np.eye(3)), ref.p, rtol=1e-9, atol=1e-18)


def test_leg_odometry_recovers_a_known_base_velocity(kin: RobotKinematics) -> None:
    """Base moving at v over feet fixed on the ground (the encoders see the legs sweep back): the estimate
    converges to v with a zero-mean accelerometer."""
    v_true = np.array([0.3, -0.1, 0.0])
    q = np.tile([0.0, 0.85, -1.7], 4)
    est = LegImuEstimator(kin, DT_S)
    still = SensorState(t_s=0.0, q_joint_rad=q, dq_joint_rad_s=np.zeros(12), tau_joint_nm=np.zeros(12),
                        imu_quat_wxyz=np.array([1.0, 0.0, 0.0, 0.0]), imu_gyro_rad_s=np.zeros(3),
                        imu_acc_m_s2=np.array([0.0, 0.0, 9.81]), wheel_speed_rad_s=np.zeros(2),
                        foot_force_raw=np.zeros(4))
    est.reset(still, np.zeros(3))
    for _ in range(300):
        # feet fixed in the world while the base moves at v: J dq = −v per leg (base frame = world frame here)
        jac = kin.leg_jacobians_base(q)
        dq = np.concatenate([np.linalg.solve(jac[i], -v_true) for i in range(4)])
        out = est.update(SensorState(**{**still.__dict__, "q_joint_rad": q.copy(), "dq_joint_rad_s": dq}),
                         np.ones(4, bool))
        q = q + dq * DT_S
    np.testing.assert_allclose(out.vel_world_m_s, v_true, atol=0.01)  # Euler steps of q: ~1 % drift
    np.testing.assert_allclose(out.pos_world_m, 0.3 * v_true, atol=2e-3)
