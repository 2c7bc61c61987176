"""Kinematics and mass properties of the belief robot on Pinocchio, in A1 conventions.

Leg order FR, FL, RR, RL; each leg's joints hip, thigh, calf are 3 consecutive entries of q_joint (12,).
Base-frame quantities are computed with the base at the identity pose, so they depend on joints only.
Pinocchio's free-flyer configuration is [p_world, quat (x, y, z, w), joints, wheels] and its velocity is
[v_base, ω_base, dq]; MuJoCo's quaternion is (w, x, y, z). `q_pin` is the one place that converts.
"""

from __future__ import annotations

import numpy as np

from quadcal.backends.base import LEG_NAMES, N_JOINTS
from quadcal.model.builder import load_pinocchio
from quadcal.profile import Profile


class RobotKinematics:
    """Foot kinematics, Jacobians, CoM and composite inertia of the profile's belief robot."""

    def __init__(self, profile: Profile):
        import pinocchio as pin

        self._pin = pin
        self.model = load_pinocchio(profile)
        self.data = self.model.createData()
        self.n_wheels = len(profile.wheels)
        self.foot_frame_ids = [self.model.getFrameId(f"{leg}_foot") for leg in LEG_NAMES]
        self.mass_kg = float(pin.computeTotalMass(self.model))
        self._q = pin.neutral(self.model)
        self._inertia_override = profile.mass_properties.inertia_kgm2

    def q_pin(self, base_pos_world_m: np.ndarray, base_quat_wxyz: np.ndarray, q_joint_rad: np.ndarray,
              wheel_angle_rad: np.ndarray | None = None) -> np.ndarray:
        """Pinocchio configuration from MuJoCo-convention pieces."""
        q = self._pin.neutral(self.model)
        q[0:3] = base_pos_world_m
        q[3:6] = base_quat_wxyz[1:4]
        q[6] = base_quat_wxyz[0]
        q[7:7 + N_JOINTS] = q_joint_rad
        if self.n_wheels and wheel_angle_rad is not None:
            q[7 + N_JOINTS:] = wheel_angle_rad
        return q

    def _at_identity(self, q_joint_rad: np.ndarray) -> np.ndarray:
        q = self._q
        q[:] = self._pin.neutral(self.model)
        q[7:7 + N_JOINTS] = q_joint_rad
        return q

    def foot_positions_base(self, q_joint_rad: np.ndarray) -> np.ndarray:
        """(4, 3) foot-centre positions in the base frame."""
        pin = self._pin
        pin.framesForwardKinematics(self.model, self.data, self._at_identity(q_joint_rad))
        return np.array([self.data.oMf[f].translation for f in self.foot_frame_ids])

    def leg_jacobians_base(self, q_joint_rad: np.ndarray) -> np.ndarray:
        """(4, 3, 3): J[i] = ∂p_foot_i(base frame)/∂q_leg_i, the leg's own 3 joints."""
        pin = self._pin
        q = self._at_identity(q_joint_rad)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        out = np.empty((4, 3, 3))
        for i, f in enumerate(self.foot_frame_ids):
            j = pin.getFrameJacobian(self.model, self.data, f, pin.LOCAL_WORLD_ALIGNED)
            out[i] = j[0:3, 6 + 3 * i:9 + 3 * i]
        return out

    def leg_state_base(self, q_joint_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One kinematics pass: foot positions (4, 3), leg Jacobians (4, 3, 3) and whole-robot CoM (3,), base frame."""
        pin = self._pin
        q = self._at_identity(q_joint_rad)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        feet = np.empty((4, 3))
        jac = np.empty((4, 3, 3))
        for i, f in enumerate(self.foot_frame_ids):
            feet[i] = self.data.oMf[f].translation
            jac[i] = pin.getFrameJacobian(self.model, self.data, f, pin.LOCAL_WORLD_ALIGNED)[0:3, 6 + 3 * i:9 + 3 * i]
        com = np.array(pin.centerOfMass(self.model, self.data, False))  # from the placements just computed
        return feet, jac, com

    def foot_jacobians_world(self, q_pin: np.ndarray) -> np.ndarray:
        """(4, 3, nv) world-frame translational foot Jacobians w.r.t. Pinocchio's velocity."""
        pin = self._pin
        pin.computeJointJacobians(self.model, self.data, q_pin)
        pin.updateFramePlacements(self.model, self.data)
        return np.array([pin.getFrameJacobian(self.model, self.data, f, pin.LOCAL_WORLD_ALIGNED)[0:3]
                         for f in self.foot_frame_ids])

    def foot_positions_world(self, q_pin: np.ndarray) -> np.ndarray:
        """(4, 3) foot positions in the world frame."""
        self._pin.framesForwardKinematics(self.model, self.data, q_pin)
        return np.array([self.data.oMf[f].translation for f in self.foot_frame_ids])

    def com_base(self, q_joint_rad: np.ndarray) -> np.ndarray:
        """Whole-robot CoM in the base frame."""
        return np.array(self._pin.centerOfMass(self.model, self.data, self._at_identity(q_joint_rad)))

    def composite_inertia_base(self, q_joint_rad: np.ndarray) -> np.ndarray:
        """(3, 3) inertia of the whole robot, joints locked, about its CoM, in base axes.

        The profile's mass_properties.inertia_kgm2 (identified principal values) replaces it when set.
        """
        if self._inertia_override is not None:
            return np.diag(self._inertia_override)
        pin = self._pin
        pin.ccrba(self.model, self.data, self._at_identity(q_joint_rad), np.zeros(self.model.nv))
        # Centroidal inertia: angular block of the centroidal composite rigid-body inertia (world = base here).
        return np.array(self.data.Ig.inertia)

    def leg_ik(self, p_foot_base_m: np.ndarray, q0_joint_rad: np.ndarray, tol_m: float = 1e-6,
               max_iter: int = 50) -> np.ndarray:
        """Joint angles placing each foot at p_foot_base (4, 3), by damped Newton per leg from q0."""
        q = np.array(q0_joint_rad, dtype=float)
        for _ in range(max_iter):
            err = p_foot_base_m - self.foot_positions_base(q)
            if np.max(np.abs(err)) < tol_m:
                return q
            jac = self.leg_jacobians_base(q)
            for i in range(4):
                j = jac[i]
                q[3 * i:3 * i + 3] += j.T @ np.linalg.solve(j @ j.T + 1e-8 * np.eye(3), err[i])
        raise ValueError(f"leg IK did not converge (foot error {np.max(np.abs(err)) * 1e3:.3f} mm)")
