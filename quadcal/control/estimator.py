"""State estimator: orientation from the IMU, base position and velocity from leg kinematics fused with
the IMU's accelerometer in a linear Kalman filter.

Process (world frame, per control tick dt): p⁺ = p + v dt + ½ a dt², v⁺ = v + a dt with
a = R f_imu + g (R from the IMU quaternion, f_imu the specific force). Measurements from each stance foot i:
    velocity  v = −(R (J_i dq_i + ω_b × p_i,b))          (the foot does not slip)
    position  p = p_i,world − R p_i,b                     (p_i,world latched at touchdown)
Ground truth is never read here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.backends.base import SensorState
from quadcal.model.kinematics import RobotKinematics
from quadcal.rotations import quat_wxyz_to_matrix, quat_wxyz_to_rpy, skew

GRAVITY_WORLD_M_S2 = np.array([0.0, 0.0, -9.81])


@dataclass(frozen=True)
class BodyEstimate:
    """What the controllers use. Positions and velocities of the base (trunk origin), world frame."""

    rot_base_to_world: np.ndarray     # (3, 3)
    rpy_rad: np.ndarray               # (3,)
    ang_vel_world_rad_s: np.ndarray   # (3,)
    ang_vel_base_rad_s: np.ndarray    # (3,)
    pos_world_m: np.ndarray           # (3,)
    vel_world_m_s: np.ndarray         # (3,)
    feet_base_m: np.ndarray           # (4, 3)
    feet_world_m: np.ndarray          # (4, 3)
    feet_vel_base_m_s: np.ndarray     # (4, 3) foot velocity relative to the base, base frame (J dq)
    leg_jacobians_base: np.ndarray    # (4, 3, 3)
    com_base_m: np.ndarray            # (3,) whole-robot CoM in the base frame (belief model)


class LegImuEstimator:
    """Kalman filter over x = (p, v) ∈ R⁶ with leg-odometry measurements."""

    def __init__(self, kin: RobotKinematics, dt_s: float, accel_noise_m_s2: float = 0.5,
                 leg_vel_noise_m_s: float = 0.05, leg_pos_noise_m: float = 0.005):
        self.kin = kin
        self.dt = dt_s
        self.q_acc = accel_noise_m_s2 ** 2
        self.r_vel = leg_vel_noise_m_s ** 2
        self.r_pos = leg_pos_noise_m ** 2
        self.x = np.zeros(6)
        self.p_cov = np.eye(6) * 1e-4
        self._f = np.eye(6)
        self._f[0:3, 3:6] = dt_s * np.eye(3)
        g = np.repeat([0.5 * dt_s * dt_s, dt_s], 3)
        self._q_process = np.diag(g * g * self.q_acc)
        self._r_meas = np.repeat([self.r_pos, self.r_vel], 3)
        self.foot_anchor_world = np.zeros((4, 3))
        self.was_stance = np.zeros(4, dtype=bool)

    def reset(self, state: SensorState, base_pos_world_m: np.ndarray) -> None:
        """Start at a known base position, at rest, with all four feet latched where they are."""
        rot = quat_wxyz_to_matrix(state.imu_quat_wxyz)
        feet_b = self.kin.foot_positions_base(state.q_joint_rad)
        self.x[0:3], self.x[3:6] = base_pos_world_m, 0.0
        self.p_cov = np.eye(6) * 1e-6
        self.foot_anchor_world = base_pos_world_m + feet_b @ rot.T
        self.was_stance[:] = True

    def update(self, state: SensorState, stance: np.ndarray) -> BodyEstimate:
        kin, dt = self.kin, self.dt
        rot = quat_wxyz_to_matrix(state.imu_quat_wxyz)
        omega_b = state.imu_gyro_rad_s
        q, dq = state.q_joint_rad, state.dq_joint_rad_s
        feet_b, jac, com_b = kin.leg_state_base(q)
        feet_vel_b = np.einsum("lij,lj->li", jac, dq.reshape(4, 3))
        # Predict.
        acc = rot @ state.imu_acc_m_s2 + GRAVITY_WORLD_M_S2
        self.x[0:3] += dt * self.x[3:6] + 0.5 * dt * dt * acc
        self.x[3:6] += dt * acc
        self.p_cov = self._f @ self.p_cov @ self._f.T + self._q_process
        # Latch feet that just touched down, at their current estimated world position.
        feet_w_now = self.x[0:3] + feet_b @ rot.T
        touchdown = stance & ~self.was_stance
        self.foot_anchor_world[touchdown] = feet_w_now[touchdown]
        self.was_stance = stance.copy()
        # Correct with every stance foot.
        legs = np.flatnonzero(stance)
        if legs.size:
            vel_meas = -(feet_vel_b[legs] + feet_b[legs] @ skew(omega_b).T) @ rot.T
            pos_meas = self.foot_anchor_world[legs] - feet_b[legs] @ rot.T
            z = np.concatenate([pos_meas.mean(axis=0), vel_meas.mean(axis=0)])
            # The measurement is the state itself (H = I): S = P + R/n, K = P S⁻¹.
            s_cov = self.p_cov + np.diag(self._r_meas / legs.size)
            k = np.linalg.solve(s_cov, self.p_cov).T
            self.x = self.x + k @ (z - self.x)
            self.p_cov = self.p_cov - k @ self.p_cov
        pos = self.x[0:3].copy()
        return BodyEstimate(
            rot_base_to_world=rot, rpy_rad=quat_wxyz_to_rpy(state.imu_quat_wxyz),
            ang_vel_world_rad_s=rot @ omega_b, ang_vel_base_rad_s=omega_b.copy(),
            pos_world_m=pos, vel_world_m_s=self.x[3:6].copy(), feet_base_m=feet_b,
            feet_world_m=pos + feet_b @ rot.T, feet_vel_base_m_s=feet_vel_b, leg_jacobians_base=jac,
            com_base_m=com_b)
