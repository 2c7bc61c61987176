"""State estimator: orientation from the IMU, base position and velocity from leg kinematics fused with
the IMU's accelerometer in a linear Kalman filter.

Process (world frame, per control tick dt): p⁺ = p + v dt + ½ a dt², v⁺ = v + a dt with
a = R f_imu + g (R from the IMU quaternion, f_imu the specific force). Measurements from each stance foot i:
    velocity  v = u_i − R (J_i dq_i + ω_b × p_i,b)        (the foot does not slip)
    position  p = p_i,world − R p_i,b                     (p_i,world latched at touchdown, then moved by u_i dt)
p_i,b is the centre of the foot's sphere (radius r). A sphere that rolls without slipping on level ground moves
its centre at u_i = ω_calf × (r e_z), ω_calf = R (ω_b + q̇_hip e_x + (q̇_thigh + q̇_calf) R_x(q_hip) e_y) the calf's
(and foot's) angular velocity in the world: over a stance the calf turns by ≈ stride / leg length, and with r = 0
(the foot a point) the odometry misses r × that each step (4–5 % of the distance walked with the A1's 2 cm feet).
The three axes decouple (F, Q and R act on each axis' (p, v) alike), so a single 2×2 covariance over
(p, v) serves all three: the 6×6 filter's covariance is that 2×2 one on each axis, exactly.
Ground truth is never read here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.robot import SensorState
from quadcal.jit import njit
from quadcal.model.kinematics import RobotKinematics
from quadcal.rotations import quat_wxyz_to_matrix, quat_wxyz_to_rpy
from quadcal.constants import GRAVITY_M_S2

GRAVITY_WORLD_M_S2 = np.array([0.0, 0.0, -GRAVITY_M_S2])
ACCEL_NOISE_M_S2 = 0.5  # the accelerometer's process noise by default (walking gaits on ordinary ground)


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

    def __init__(self, kin: RobotKinematics, dt_s: float, accel_noise_m_s2: float = ACCEL_NOISE_M_S2,
                 leg_vel_noise_m_s: float = 0.05, leg_pos_noise_m: float = 0.005, foot_roll_radius_m: float = 0.0):
        """foot_roll_radius_m: r of the rolling-foot terms u_i (module notes); 0 treats each foot as a point."""
        self.kin = kin
        self.dt = dt_s
        self.foot_roll_radius_m = float(foot_roll_radius_m)
        self.q_acc = accel_noise_m_s2 ** 2
        self.r_vel = leg_vel_noise_m_s ** 2
        self.r_pos = leg_pos_noise_m ** 2
        self.x = np.zeros(6)
        self.p_cov = np.eye(2) * 1e-4  # over (p, v) of each axis
        # [dt, q_p, q_v, r_p, r_v]: step, process noise of p and v (the acceleration's ½ a dt², a dt), leg noise
        self._noise = np.array([dt_s, (0.5 * dt_s * dt_s) ** 2 * self.q_acc, dt_s ** 2 * self.q_acc, self.r_pos,
                                self.r_vel])
        self.foot_anchor_world = np.zeros((4, 3))
        self.was_stance = np.zeros(4, dtype=bool)
        self._warm_up()

    def _warm_up(self) -> None:
        """Load the compiled filter step (`quadcal.jit`) on scratch copies, so the first tick costs what every
        tick costs."""
        three, legs = np.zeros(3), np.zeros((4, 3))
        _kalman_step(self.x.copy(), self.p_cov.copy(), self._noise, np.eye(3), three, three, np.zeros(12),
                     np.zeros(12), 0.0, legs, np.zeros((4, 3, 3)), np.ones(4, bool), self.was_stance.copy(),
                     legs.copy(), legs.copy(), legs.copy())

    def reset(self, state: SensorState, base_pos_world_m: np.ndarray) -> None:
        """Start at a known base position, at rest, with all four feet latched where they are."""
        rot = quat_wxyz_to_matrix(state.imu_quat_wxyz)
        feet_b = self.kin.foot_positions_base(state.q_joint_rad)
        self.x[0:3], self.x[3:6] = base_pos_world_m, 0.0
        self.p_cov = np.eye(2) * 1e-6
        self.foot_anchor_world = base_pos_world_m + feet_b @ rot.T
        self.was_stance[:] = True

    def update(self, state: SensorState, stance: np.ndarray) -> BodyEstimate:
        """One predict-correct step with this tick's IMU, encoders and the feet counted as standing."""
        rot = quat_wxyz_to_matrix(state.imu_quat_wxyz)
        omega_b = state.imu_gyro_rad_s
        feet_b, jac, com_b = self.kin.leg_state_base(state.q_joint_rad)
        feet_vel_b, feet_w = np.empty((4, 3)), np.empty((4, 3))
        _kalman_step(self.x, self.p_cov, self._noise, rot, np.asarray(state.imu_acc_m_s2, float),
                     np.asarray(omega_b, float), np.asarray(state.dq_joint_rad_s, float),
                     np.asarray(state.q_joint_rad, float), self.foot_roll_radius_m, feet_b, jac,
                     np.asarray(stance, np.bool_), self.was_stance, self.foot_anchor_world, feet_vel_b, feet_w)
        return BodyEstimate(
            rot_base_to_world=rot, rpy_rad=quat_wxyz_to_rpy(state.imu_quat_wxyz),
            ang_vel_world_rad_s=rot @ omega_b, ang_vel_base_rad_s=omega_b.copy(),
            pos_world_m=self.x[0:3].copy(), vel_world_m_s=self.x[3:6].copy(), feet_base_m=feet_b,
            feet_world_m=feet_w, feet_vel_base_m_s=feet_vel_b, leg_jacobians_base=jac, com_base_m=com_b)


@njit
def _kalman_step(x: np.ndarray, p_cov: np.ndarray, noise: np.ndarray, rot: np.ndarray, imu_acc_m_s2: np.ndarray,
                 omega_base_rad_s: np.ndarray, dq_joint_rad_s: np.ndarray, q_joint_rad: np.ndarray,
                 foot_roll_radius_m: float, feet_base_m: np.ndarray, jac_base: np.ndarray, stance: np.ndarray,
                 was_stance: np.ndarray, anchor_world_m: np.ndarray,
                 feet_vel_base_out: np.ndarray, feet_world_out: np.ndarray) -> None:
    """The filter in place (x, the 2×2 P, anchors, was_stance); fills the feet's base-frame velocity J dq and
    the feet's world positions after the correction. noise = [dt, q_p, q_v, r_p, r_v].

    Predict: a = R f_imu + g, p += v dt + ½ a dt², v += a dt, P = F P Fᵀ + diag(q_p, q_v), F = [[1, dt], [0, 1]].
    Touchdown latches a foot at p + R p_i,b; a foot already standing moves its latch by u_i dt (rolling; 0 with
    foot_roll_radius_m 0). Correct (H = I) with the mean over the n stance feet of p_i,world − R p_i,b and
    u_i − R (J_i dq_i + ω_b × p_i,b): S = P + diag(r_p, r_v)/n, K = P S⁻¹, x += K (z − x),
    P −= K P.
    """
    dt, q_p, q_v, r_p, r_v = noise[0], noise[1], noise[2], noise[3], noise[4]
    for a in range(3):
        acc = (rot[a, 0] * imu_acc_m_s2[0] + rot[a, 1] * imu_acc_m_s2[1] + rot[a, 2] * imu_acc_m_s2[2]
               + GRAVITY_WORLD_M_S2[a])
        x[a] += dt * x[3 + a] + 0.5 * dt * dt * acc
        x[3 + a] += dt * acc
    p_pp, p_pv, p_vv = p_cov[0, 0], p_cov[0, 1], p_cov[1, 1]
    p_pp, p_pv, p_vv = p_pp + 2 * dt * p_pv + dt * dt * p_vv + q_p, p_pv + dt * p_vv, p_vv + q_v
    wx, wy, wz = omega_base_rad_s[0], omega_base_rad_s[1], omega_base_rad_s[2]
    z = np.zeros(6)
    n_stance = 0
    rel_world = np.empty(3)
    for leg in range(4):
        p = feet_base_m[leg]
        v = feet_vel_base_out[leg]
        for a in range(3):
            v[a] = (jac_base[leg, a, 0] * dq_joint_rad_s[3 * leg] + jac_base[leg, a, 1] * dq_joint_rad_s[3 * leg + 1]
                    + jac_base[leg, a, 2] * dq_joint_rad_s[3 * leg + 2])
            rel_world[a] = rot[a, 0] * p[0] + rot[a, 1] * p[1] + rot[a, 2] * p[2]
        # u = ω_calf,world × (r e_z) = r (ω_y, −ω_x, 0): the rolling foot's centre velocity
        q_hip, dq_pitch = q_joint_rad[3 * leg], dq_joint_rad_s[3 * leg + 1] + dq_joint_rad_s[3 * leg + 2]
        calf = (wx + dq_joint_rad_s[3 * leg], wy + dq_pitch * np.cos(q_hip), wz + dq_pitch * np.sin(q_hip))
        calf_wx = rot[0, 0] * calf[0] + rot[0, 1] * calf[1] + rot[0, 2] * calf[2]
        calf_wy = rot[1, 0] * calf[0] + rot[1, 1] * calf[1] + rot[1, 2] * calf[2]
        roll_vel = (foot_roll_radius_m * calf_wy, -foot_roll_radius_m * calf_wx, 0.0)
        if stance[leg] and not was_stance[leg]:
            for a in range(3):
                anchor_world_m[leg, a] = x[a] + rel_world[a]
        elif stance[leg]:
            for a in range(3):
                anchor_world_m[leg, a] += roll_vel[a] * dt
        was_stance[leg] = stance[leg]
        if stance[leg]:
            n_stance += 1
            v_rel = (v[0] + wy * p[2] - wz * p[1], v[1] + wz * p[0] - wx * p[2], v[2] + wx * p[1] - wy * p[0])
            for a in range(3):
                z[a] += anchor_world_m[leg, a] - rel_world[a]
                z[3 + a] += roll_vel[a] - (rot[a, 0] * v_rel[0] + rot[a, 1] * v_rel[1] + rot[a, 2] * v_rel[2])
    if n_stance:
        s_pp, s_vv = p_pp + r_p / n_stance, p_vv + r_v / n_stance
        det = s_pp * s_vv - p_pv * p_pv
        # K = P S⁻¹, S⁻¹ = [[s_vv, −p_pv], [−p_pv, s_pp]] / det (S and P share the off-diagonal p_pv)
        k_pp, k_pv = (p_pp * s_vv - p_pv * p_pv) / det, (p_pv * s_pp - p_pp * p_pv) / det
        k_vp, k_vv = (p_pv * s_vv - p_vv * p_pv) / det, (p_vv * s_pp - p_pv * p_pv) / det
        for a in range(3):
            e_p, e_v = z[a] / n_stance - x[a], z[3 + a] / n_stance - x[3 + a]
            x[a] += k_pp * e_p + k_pv * e_v
            x[3 + a] += k_vp * e_p + k_vv * e_v
        p_pp, p_pv, p_vv = (p_pp - (k_pp * p_pp + k_pv * p_pv), p_pv - (k_pp * p_pv + k_pv * p_vv),
                            p_vv - (k_vp * p_pv + k_vv * p_vv))
    p_cov[0, 0], p_cov[0, 1], p_cov[1, 0], p_cov[1, 1] = p_pp, p_pv, p_pv, p_vv
    for leg in range(4):
        for a in range(3):
            feet_world_out[leg, a] = x[a] + (rot[a, 0] * feet_base_m[leg, 0] + rot[a, 1] * feet_base_m[leg, 1]
                                             + rot[a, 2] * feet_base_m[leg, 2])
