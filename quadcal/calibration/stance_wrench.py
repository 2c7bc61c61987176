"""Ground reaction forces from joint torques, and the torque they exert about the CoM (thesis eq. 4.1).

All four feet on the ground, base frame. Per leg i the joint rows of the floating-base dynamics read
    τ_i − b q̇_i + J_iᵀ f_i = [M(q) a + h(q, v)]_i    →    f_i = J_i⁻ᵀ ([M a + h]_i + b q̇_i − τ_i),
i.e. f = −J⁻ᵀ τ plus the leg's own weight and inertia and the joints' viscous damping b (the model's, from the
MJCF). Those rows involve only the leg's links, so an unknown payload on the trunk does not enter them.
Gravity is folded into the base acceleration: the base's linear acceleration is the accelerometer's specific
force (gravity itself set to zero), so no orientation or differentiation is needed for it; ω̇ and q̈ come from
sinusoids fitted to the gyro and encoders. The ground pushes at the contact point p_i (foot centre + foot
radius toward the ground), so J_i is that point's Jacobian. The torque about the CoM c (the profile's belief,
calibrated) is τ_c = Σ (p_i − c) × f_i, linear in the joint-row residual (`com_torque_map`), so the inertia
identification can redo it under other beliefs about friction and torque scale (quadcal.calibration
.joint_belief) with a matrix product. The part of the angular momentum about c that is not a rigid rotation
of the whole robot, L_legs = A_g,legs(q) q̇ (centroidal momentum matrix), is returned separately.

Not seen: moments the ground applies at the feet (a foot twisting or rolling against the ground) — a 3-joint
leg cannot tell them from a force, and a twist about the vertical causes no joint torque at all.
"""

from __future__ import annotations

import numpy as np

from quadcal.robot import N_JOINTS, SensorState
from quadcal.model.standing import FOOT_RADIUS_M
from quadcal.model.kinematics import RobotKinematics
from quadcal.rotations import quat_wxyz_to_matrix


class StanceWrench:
    def __init__(self, kin: RobotKinematics):
        import pinocchio as pin

        self._pin = pin
        self.kin = kin
        self._model = pin.Model(kin.model)
        self._model.gravity.linear = np.zeros(3)
        self._data = self._model.createData()
        self._nv = self._model.nv
        self._damping = np.array(self._model.damping[6:6 + N_JOINTS])

    def _q_identity(self, q_joint_rad: np.ndarray) -> np.ndarray:
        q = self._pin.neutral(self._model)
        q[7:7 + N_JOINTS] = q_joint_rad
        return q

    def contact_jacobians(self, q_joint_rad: np.ndarray, quat_wxyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """((4, 3, 3) Jacobians of the contact points w.r.t. each leg's joints, (4, 3) contact points), base frame.

        The ground pushes at the bottom of the foot sphere, o = r·down below its centre, on the calf:
        J_c = J_v − [o]× J_ω. At the centre instead, a sideways force would be read ~5 % too large.
        """
        pin = self._pin
        q = self._q_identity(q_joint_rad)
        pin.computeJointJacobians(self._model, self._data, q)
        pin.updateFramePlacements(self._model, self._data)
        offset = FOOT_RADIUS_M * (quat_wxyz_to_matrix(quat_wxyz).T @ np.array([0.0, 0.0, -1.0]))
        skew = np.array([[0, -offset[2], offset[1]], [offset[2], 0, -offset[0]], [-offset[1], offset[0], 0]])
        jacs, points = np.empty((4, 3, 3)), np.empty((4, 3))
        for i, frame in enumerate(self.kin.foot_frame_ids):
            j6 = pin.getFrameJacobian(self._model, self._data, frame, pin.LOCAL_WORLD_ALIGNED)[:, 6 + 3 * i:9 + 3 * i]
            jacs[i] = j6[0:3] - skew @ j6[3:6]
            points[i] = self._data.oMf[frame].translation + offset
        return jacs, points

    @property
    def damping_nms_per_rad(self) -> np.ndarray:
        """(12,) the model's joint viscous damping b (the MJCF's)."""
        return self._damping.copy()

    def joint_rows_nm(self, q_joint_rad: np.ndarray, dq_joint_rad_s: np.ndarray, acc_specific_m_s2: np.ndarray,
                      omega_rad_s: np.ndarray, omega_dot_rad_s2: np.ndarray, ddq_joint_rad_s2: np.ndarray
                      ) -> np.ndarray:
        """(12,) the joint rows [M(q) a + h(q, v)] of the floating-base dynamics (no damping, gravity folded into
        the base acceleration)."""
        v = np.zeros(self._nv)
        a = np.zeros(self._nv)
        v[3:6], v[6:6 + N_JOINTS] = omega_rad_s, dq_joint_rad_s
        a[0:3], a[3:6], a[6:6 + N_JOINTS] = acc_specific_m_s2, omega_dot_rad_s2, ddq_joint_rad_s2
        return self._pin.rnea(self._model, self._data, self._q_identity(q_joint_rad), v, a)[6:6 + N_JOINTS]

    def foot_forces_base(self, q_joint_rad: np.ndarray, dq_joint_rad_s: np.ndarray, tau_joint_nm: np.ndarray,
                         quat_wxyz: np.ndarray, acc_specific_m_s2: np.ndarray, omega_rad_s: np.ndarray,
                         omega_dot_rad_s2: np.ndarray, ddq_joint_rad_s2: np.ndarray) -> np.ndarray:
        """(4, 3) forces of the ground on the feet (at their contact points), base frame."""
        tau_dyn = self.joint_rows_nm(q_joint_rad, dq_joint_rad_s, acc_specific_m_s2, omega_rad_s, omega_dot_rad_s2,
                                     ddq_joint_rad_s2)
        jac, _ = self.contact_jacobians(q_joint_rad, quat_wxyz)
        rhs = tau_dyn + self._damping * dq_joint_rad_s - tau_joint_nm
        return np.array([np.linalg.solve(jac[i].T, rhs[3 * i:3 * i + 3]) for i in range(4)])

    def vertical_forces_at_rest_n(self, state: SensorState) -> np.ndarray:
        """(4,) world-z ground forces on the feet (N) of a robot at rest: `foot_forces_base` with ω̇ = q̈ = 0, rotated
        by the IMU's orientation (its tilt error of a few mrad changes F_z by a part in 10⁵)."""
        f = self.foot_forces_base(state.q_joint_rad, state.dq_joint_rad_s, state.tau_joint_nm, state.imu_quat_wxyz,
                                  state.imu_acc_m_s2, state.imu_gyro_rad_s, np.zeros(3), np.zeros(N_JOINTS))
        return f @ quat_wxyz_to_matrix(state.imu_quat_wxyz)[2]

    def com_torque_map(self, q_joint_rad: np.ndarray, quat_wxyz: np.ndarray, com_base_m: np.ndarray) -> np.ndarray:
        """(3, 12) G with τ_c = G u for the joint-row residual u = [M a + h] + friction − τ: block i of G is
        [p_i − c]× J_i⁻ᵀ (f_i = J_i⁻ᵀ u_i, τ_c = Σ (p_i − c) × f_i). The torque about the CoM is linear in the
        joint torques and the friction model, so other beliefs about them cost a matrix product, not a re-solve."""
        jac, p = self.contact_jacobians(q_joint_rad, quat_wxyz)
        out = np.empty((3, N_JOINTS))
        for i in range(4):
            r = p[i] - com_base_m
            skew = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
            out[:, 3 * i:3 * i + 3] = skew @ np.linalg.inv(jac[i].T)
        return out

    def leg_momentum(self, q_joint_rad: np.ndarray, dq_joint_rad_s: np.ndarray) -> np.ndarray:
        """Angular momentum (3,) about the CoM due to joint motion alone, A_g[ω, legs] q̇, base frame."""
        v = np.zeros(self._nv)
        v[6:6 + N_JOINTS] = dq_joint_rad_s
        self._pin.ccrba(self._model, self._data, self._q_identity(q_joint_rad), v)
        return np.array(self._data.hg.angular)
