"""Vertical foot contact forces in newtons from a SensorState: the one place that turns what the robot reports
into newtons for every consumer (contact detection, touchdown, the CI-MPC observer, the CoM height, Foxglove).

The source is chosen once per run from the profile's `sensors.foot_force` (FootForceCalibration):

- **foot sensor calibration** (its `scale_raw_per_n` set): per foot F_z = (raw − offset_raw) / scale_raw_per_n,
  raw being SensorState.foot_force_raw (the A1's int16 `footForce` pressure units).
- **joint-torque estimate** (no calibration): per leg i, the leg's joints balance the ground's force f_i on the
  foot, τ_i = −J_iᵀ f_i, so f_i = −J_i⁻ᵀ τ_i in the base frame (J_i = ∂p_foot,i/∂q_i, the 3×3 Jacobian of the
  foot centre w.r.t. the leg's own joints, `RobotKinematics.leg_state_base`), and F_z = [R f_i]_z with R the
  IMU's base-to-world rotation. Left out: the leg's own weight and inertia and joint friction. Standing, the
  leg's weight share makes the estimate read ≈ 2.5 N per foot below the contact force on the A1 (the part of
  the thigh and calf the joints hold, not the ground); a foot in the air reads what its joints exert on the leg
  (≈ 0 in free fall, a few N in swing). A horizontal force at the sole, a foot radius below the centre, adds a
  moment that is read as a few per cent of that force.

  Singular legs: J⁻ᵀ is taken as the damped inverse (J Jᵀ + λ² I)⁻¹ J with λ = LEG_DAMPING_M. Along a
  direction in which the leg has lever σ (a singular value of J, in m/rad), it scales the exact answer by
  σ²/(σ² + λ²): 1 − 6e-5 for the A1's smallest σ ≈ 0.13 m in the stand pose, and → 0 along the axis of a
  straight leg (σ → 0), where joint torques carry no information about the force. So the result is always
  finite (at most |τ|/(2λ) along any direction), and a straight leg reads 0 N along its own axis.

Forces are not clipped: a negative F_z (a foot pulling, or a sensor below its offset) is returned as is;
consumers compare it with their thresholds.
"""

from __future__ import annotations

from enum import Enum

import numpy as np

from quadcal.robot import SensorState
from quadcal.jit import njit
from quadcal.model.kinematics import RobotKinematics
from quadcal.profile import Profile
from quadcal.rotations import quat_wxyz_to_matrix

LEG_DAMPING_M = 1e-3  # λ of the damped inverse: ≪ the A1's leg levers (≥ 0.1 m standing, ≥ 0.014 m folded)


class ContactForceSource(str, Enum):
    """Where a run's contact forces in newtons come from (its metrics' `contact_force_source`)."""

    CALIBRATION = "foot sensor calibration"
    JOINT_TORQUE = "joint-torque estimate"


@njit
def _vertical_from_torques(leg_jacobians_base: np.ndarray, tau_joint_nm: np.ndarray, rot_base_to_world: np.ndarray,
                           damping_m: float, out_n: np.ndarray) -> None:
    """out_n[i] = [R f_i]_z with f_i = −(J_i J_iᵀ + λ² I)⁻¹ J_i τ_i (the damped f = −J_i⁻ᵀ τ_i), i = 0…3."""
    a = np.empty((3, 3))
    b = np.empty(3)
    for i in range(4):
        jac = leg_jacobians_base[i]
        for r in range(3):
            b[r] = 0.0
            for k in range(3):
                b[r] += jac[r, k] * tau_joint_nm[3 * i + k]
                a[r, k] = 0.0
                for m in range(3):
                    a[r, k] += jac[r, m] * jac[k, m]
            a[r, r] += damping_m * damping_m
        f = np.linalg.solve(a, b)
        out_n[i] = -(rot_base_to_world[2, 0] * f[0] + rot_base_to_world[2, 1] * f[1] + rot_base_to_world[2, 2] * f[2])


def vertical_force_from_torques_n(leg_jacobians_base: np.ndarray, tau_joint_nm: np.ndarray,
                                  rot_base_to_world: np.ndarray) -> np.ndarray:
    """(4,) world-z ground forces on the feet, N, from joint torques (12,), leg Jacobians (4, 3, 3, base frame)
    and the base's orientation (3, 3): the module docstring's joint-torque estimate."""
    out = np.empty(4)
    _vertical_from_torques(np.ascontiguousarray(leg_jacobians_base, dtype=float),
                           np.ascontiguousarray(tau_joint_nm, dtype=float),
                           np.ascontiguousarray(rot_base_to_world, dtype=float), LEG_DAMPING_M, out)
    return out


class ContactForces:
    """Per-foot vertical contact force in newtons from a SensorState, from one source fixed at construction
    (the module docstring). `kin` (the belief robot's kinematics) is used by the joint-torque estimate; pass the
    consumer's own to share it, else one is built when needed."""

    def __init__(self, profile: Profile, kin: RobotKinematics | None = None):
        cal = profile.sensors.foot_force
        self._kin: RobotKinematics | None = None
        if cal.scale_raw_per_n is not None:
            self.source = ContactForceSource.CALIBRATION
            self._scale_raw_per_n = np.asarray(cal.scale_raw_per_n, dtype=float)
            self._offset_raw = np.asarray(cal.offset_raw, dtype=float)
        else:
            self.source = ContactForceSource.JOINT_TORQUE
            self._kin = kin or RobotKinematics(profile)
            vertical_force_from_torques_n(np.zeros((4, 3, 3)), np.zeros(12), np.eye(3))  # load the kernel now

    def vertical_n(self, state: SensorState) -> np.ndarray:
        """(4,) F_z per foot (FR, FL, RR, RL), N, world z: positive when the ground pushes the foot up."""
        if self._kin is None:
            return (np.asarray(state.foot_force_raw, dtype=float) - self._offset_raw) / self._scale_raw_per_n
        _, jac, _ = self._kin.leg_state_base(state.q_joint_rad)
        return vertical_force_from_torques_n(jac, state.tau_joint_nm, quat_wxyz_to_matrix(state.imu_quat_wxyz))
