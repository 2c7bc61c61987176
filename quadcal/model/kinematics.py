"""Kinematics and mass properties of the belief robot on Pinocchio, in A1 conventions.

Leg order FR, FL, RR, RL; each leg's joints hip, thigh, calf are 3 consecutive entries of q_joint (12,).
Base-frame quantities are computed with the base at the identity pose, so they depend on joints only.
Pinocchio's free-flyer configuration is [p_world, quat (x, y, z, w), joints, wheels] and its velocity is
[v_base, ω_base, dq]; MuJoCo's quaternion is (w, x, y, z). `q_pin` is the one place that converts.
"""

from __future__ import annotations

import numpy as np

from dataclasses import dataclass
from typing import Any

from quadcal.robot import LEG_NAMES, N_JOINTS
from quadcal.jit import njit
from quadcal.model.builder import load_pinocchio
from quadcal.profile import Profile

_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}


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
        self._tree = _KinematicTree.of(self.model, self.foot_frame_ids)
        self.leg_state_base(np.zeros(N_JOINTS))  # loads the compiled kernel now, not in a control tick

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
        """One kinematics pass: foot positions (4, 3), leg Jacobians (4, 3, 3) and whole-robot CoM (3,), base frame.

        Compiled (`_tree_kinematics`) from the Pinocchio model's joint placements, axes and inertias: it runs
        every control tick, where a dozen Pinocchio calls cost more than the arithmetic.
        """
        feet, jac, com = np.empty((4, 3)), np.empty((4, 3, 3)), np.empty(3)
        t = self._tree
        _tree_kinematics(np.asarray(q_joint_rad, float), t.q_index, t.parent, t.placement_rot, t.placement_pos,
                         t.axis, t.mass_kg, t.lever_m, t.base_mass_kg, t.base_lever_m, t.foot_joint, t.foot_offset_m,
                         feet, jac, com)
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


@dataclass(frozen=True)
class _KinematicTree:
    """The revolute joints below the free-flyer base, in Pinocchio's order (parents first), as arrays.

    Joint k: angle q_joint[q_index[k]] (−1: held at 0, e.g. a wheel), parent joint (−1: the base), placement
    in the parent's frame (R, p), unit axis in its own frame, body mass and CoM lever in its frame.
    """

    q_index: np.ndarray
    parent: np.ndarray
    placement_rot: np.ndarray
    placement_pos: np.ndarray
    axis: np.ndarray
    mass_kg: np.ndarray
    lever_m: np.ndarray
    base_mass_kg: float
    base_lever_m: np.ndarray
    foot_joint: np.ndarray  # (4,) the joint each foot frame hangs from
    foot_offset_m: np.ndarray  # (4, 3) the foot frame's position in that joint's frame

    @staticmethod
    def of(model: Any, foot_frame_ids: list[int]) -> "_KinematicTree":
        first = 2  # 0 is the universe, 1 the free-flyer base
        if model.joints[1].shortname() != "JointModelFreeFlyer":
            raise ValueError("the kinematics model needs a free-flyer base as joint 1")
        joints = range(first, model.njoints)
        names = [model.joints[j].shortname() for j in joints]
        unknown = sorted(set(names) - set(_AXES))
        if unknown:
            raise ValueError(f"compiled kinematics handles revolute X/Y/Z joints only, not {unknown}")
        q0 = 7  # joint angles start after the free flyer's position and quaternion
        return _KinematicTree(
            q_index=np.array([model.joints[j].idx_q - q0 if model.joints[j].idx_q - q0 < N_JOINTS else -1
                              for j in joints], dtype=np.intp),
            parent=np.array([model.parents[j] - first for j in joints], dtype=np.intp),
            placement_rot=np.array([model.jointPlacements[j].rotation for j in joints]),
            placement_pos=np.array([model.jointPlacements[j].translation for j in joints]),
            axis=np.array([_AXES[name] for name in names]),
            mass_kg=np.array([model.inertias[j].mass for j in joints]),
            lever_m=np.array([model.inertias[j].lever for j in joints]),
            base_mass_kg=float(model.inertias[1].mass), base_lever_m=np.array(model.inertias[1].lever),
            foot_joint=np.array([model.frames[f].parentJoint - first for f in foot_frame_ids], dtype=np.intp),
            foot_offset_m=np.array([model.frames[f].placement.translation for f in foot_frame_ids]))


@njit
def _tree_kinematics(q_joint: np.ndarray, q_index: np.ndarray, parent: np.ndarray, placement_rot: np.ndarray,
                     placement_pos: np.ndarray, axis: np.ndarray, mass_kg: np.ndarray, lever_m: np.ndarray,
                     base_mass_kg: float, base_lever_m: np.ndarray, foot_joint: np.ndarray, foot_offset_m: np.ndarray,
                     feet_out: np.ndarray, jac_out: np.ndarray, com_out: np.ndarray) -> None:
    """Forward kinematics with the base at the identity: joint frames R_k = R_parent R_place,k Rot(a_k, q_k),
    p_k = p_parent + R_parent p_place,k; feet p = p_joint + R_joint offset; CoM Σ m (R c + p) / Σ m; leg
    Jacobian columns ∂p_foot/∂q_j = (R_j a_j) × (p_foot − p_j) for the three joints of the foot's chain."""
    n = q_index.shape[0]
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    world_axis = np.empty((n, 3))
    com = base_mass_kg * base_lever_m
    total = base_mass_kg
    for k in range(n):
        angle = q_joint[q_index[k]] if q_index[k] >= 0 else 0.0
        if parent[k] >= 0:
            r_parent, p_parent = rot[parent[k]], pos[parent[k]]
        else:
            r_parent, p_parent = np.eye(3), np.zeros(3)
        r_place = r_parent @ placement_rot[k]
        pos[k] = p_parent + r_parent @ placement_pos[k]
        # Rodrigues: Rot(a, θ) = I + sin θ [a]× + (1 − cos θ) [a]×²
        ax, ay, az = axis[k, 0], axis[k, 1], axis[k, 2]
        c, s = np.cos(angle), np.sin(angle)
        skew = np.array([[0.0, -az, ay], [az, 0.0, -ax], [-ay, ax, 0.0]])
        rot[k] = r_place @ (np.eye(3) + s * skew + (1.0 - c) * (skew @ skew))
        world_axis[k] = r_place @ axis[k]
        com += mass_kg[k] * (rot[k] @ lever_m[k] + pos[k])
        total += mass_kg[k]
    com_out[:] = com / total
    for leg in range(4):
        j = foot_joint[leg]
        feet_out[leg] = pos[j] + rot[j] @ foot_offset_m[leg]
        for col in range(2, -1, -1):  # the foot's joint and its two ancestors: calf, thigh, hip
            d = feet_out[leg] - pos[j]
            a = world_axis[j]
            jac_out[leg, 0, col] = a[1] * d[2] - a[2] * d[1]
            jac_out[leg, 1, col] = a[2] * d[0] - a[0] * d[2]
            jac_out[leg, 2, col] = a[0] * d[1] - a[1] * d[0]
            j = parent[j]
