"""Vertical foot contact forces in newtons from a SensorState: the one place that turns what the robot reports
into newtons for every consumer (contact detection, touchdown, the CI-MPC observer, the CoM height, Foxglove).

The source is chosen once per run from the profile's `sensors.foot_force` (FootForceCalibration):

- **foot sensor calibration** (its `scale_raw_per_n` set): per foot F_z = (raw − offset_raw) / scale_raw_per_n,
  raw being SensorState.foot_force_raw (the A1's int16 `footForce` pressure units).
- **joint-torque estimate** (no calibration): the joint rows of the floating-base dynamics of leg i,
      τ_i − b q̇_i + J_iᵀ f_i = [M(q) a + h(q, v)]_i    →    f_i = J_i⁻ᵀ ([M a + h]_i + b q̇_i − τ_i),
  i.e. f = −J⁻ᵀ τ plus the leg's own weight, inertia and joint damping b (the belief model's, armature
  included); those rows involve only the leg's links, so the trunk's payload does not enter them. Base frame,
  base at the identity: gravity is folded into the base's acceleration, which is the accelerometer's specific
  force (so a foot in free fall reads 0), ω is the gyro's, and ω̇ and q̈ are backward differences of the gyro
  and encoder rates between consecutive calls (0 at the first call and when `t_s` goes back; call once per
  control tick: their noise is the rates' noise × √2 / dt; 0.02 rad/s on the encoders at 1 kHz gives the
  force ≈ 3 N standard deviation per foot).
  J_i = ∂p_foot,i/∂q_i is the 3×3 Jacobian of the foot centre w.r.t. the leg's own joints
  (`RobotKinematics.leg_state_base`); F_z = [R f_i]_z with R the IMU's base-to-world rotation.
  Why the dynamics: without them (f = −J⁻ᵀ τ alone) a stance leg reads back the force it is commanded to push
  with whether or not its foot touches anything, which no contact test can use; and standing, the leg's weight
  share (≈ 2.5 N per foot on the A1) would be missing. Left out: joint friction beyond b, and the contact point
  a foot radius below the centre (a horizontal force at the sole adds a moment read as a few per cent of it).

  Singular legs: J⁻ᵀ is taken as the damped inverse (J Jᵀ + λ² I)⁻¹ J with λ = LEG_DAMPING_M. Along a
  direction in which the leg has lever σ (a singular value of J, in m/rad), it scales the exact answer by
  σ²/(σ² + λ²): 1 − 6e-5 for the A1's smallest σ ≈ 0.13 m in the stand pose, and → 0 along the axis of a
  straight leg (σ → 0), where joint torques carry no information about the force. So the result is always
  finite (at most |τ_unbalanced|/(2λ) along any direction), and a straight leg reads 0 N along its own axis.

Forces are not clipped: a negative F_z (a foot pulling, or a sensor below its offset) is returned as is;
consumers compare it with their thresholds.
"""

from __future__ import annotations

from enum import Enum

import numpy as np

from quadcal.robot import N_JOINTS, SensorState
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
def _vertical_forces(leg_jacobians_base: np.ndarray, unbalanced_nm: np.ndarray, rot_base_to_world: np.ndarray,
                     damping_m: float, out_n: np.ndarray) -> None:
    """out_n[i] = [R f_i]_z with f_i = (J_i J_iᵀ + λ² I)⁻¹ J_i u_i (the damped f_i = J_i⁻ᵀ u_i), i = 0…3."""
    a = np.empty((3, 3))
    b = np.empty(3)
    for i in range(4):
        jac = leg_jacobians_base[i]
        for r in range(3):
            b[r] = 0.0
            for k in range(3):
                b[r] += jac[r, k] * unbalanced_nm[3 * i + k]
                a[r, k] = 0.0
                for m in range(3):
                    a[r, k] += jac[r, m] * jac[k, m]
            a[r, r] += damping_m * damping_m
        f = np.linalg.solve(a, b)
        out_n[i] = rot_base_to_world[2, 0] * f[0] + rot_base_to_world[2, 1] * f[1] + rot_base_to_world[2, 2] * f[2]


def vertical_forces_n(leg_jacobians_base: np.ndarray, unbalanced_joint_torque_nm: np.ndarray,
                      rot_base_to_world: np.ndarray) -> np.ndarray:
    """(4,) world-z ground forces on the feet, N: f_i = J_i⁻ᵀ u_i (damped, module docstring) rotated by R, from
    the joint torques u (12,) the ground has to supply, [M a + h]_i + b q̇_i − τ_i (−τ for a leg at rest
    without weight), the leg Jacobians (4, 3, 3, base frame) and the base's orientation R (3, 3)."""
    out = np.empty(4)
    _vertical_forces(np.ascontiguousarray(leg_jacobians_base, dtype=float),
                     np.ascontiguousarray(unbalanced_joint_torque_nm, dtype=float),
                     np.ascontiguousarray(rot_base_to_world, dtype=float), LEG_DAMPING_M, out)
    return out


class _LegDynamics:
    """[M(q) a + h(q, v)] + b q̇ on the leg joints (12,) from one SensorState and the previous one (module
    docstring): Pinocchio's RNEA on the belief model with gravity zero, the base at the identity."""

    def __init__(self, kin: RobotKinematics):
        import pinocchio as pin

        self._pin = pin
        self._model = pin.Model(kin.model)
        self._model.gravity.linear = np.zeros(3)
        self._data = self._model.createData()
        self._q = pin.neutral(self._model)
        self._v = np.zeros(self._model.nv)
        self._a = np.zeros(self._model.nv)
        self._damping = np.array(self._model.damping[6:6 + N_JOINTS])
        self._last: SensorState | None = None

    def bias_nm(self, state: SensorState) -> np.ndarray:
        """(12,) the leg joints' [M a + h] + b q̇ at this state, accelerations differenced from the previous."""
        joints = slice(6, 6 + N_JOINTS)
        self._q[7:7 + N_JOINTS] = state.q_joint_rad
        self._v[3:6], self._v[joints] = state.imu_gyro_rad_s, state.dq_joint_rad_s
        self._a[0:3] = state.imu_acc_m_s2
        last = self._last
        if last is None or state.t_s <= last.t_s:  # a first (or restarted) run: no earlier rates to difference
            self._a[3:6], self._a[joints] = 0.0, 0.0
        else:
            dt_s = state.t_s - last.t_s
            self._a[3:6] = (state.imu_gyro_rad_s - last.imu_gyro_rad_s) / dt_s
            self._a[joints] = (state.dq_joint_rad_s - last.dq_joint_rad_s) / dt_s
        self._last = state
        tau = self._pin.rnea(self._model, self._data, self._q, self._v, self._a)[joints]
        return tau + self._damping * state.dq_joint_rad_s


class ContactForces:
    """Per-foot vertical contact force in newtons from a SensorState, from one source fixed at construction
    (the module docstring). `kin` (the belief robot's kinematics) is used by the joint-torque estimate; pass the
    consumer's own to share it, else one is built when needed. The estimate differentiates rates between calls:
    one instance per consumer, called once per control tick (a second call for the same tick returns the first's
    forces)."""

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
            self._dynamics = _LegDynamics(self._kin)
            self._newest: tuple[float, np.ndarray] | None = None  # (t_s, forces) of the newest tick
            vertical_forces_n(np.zeros((4, 3, 3)), np.zeros(N_JOINTS), np.eye(3))  # load the kernel now

    def vertical_n(self, state: SensorState) -> np.ndarray:
        """(4,) F_z per foot (FR, FL, RR, RL), N, world z: positive when the ground pushes the foot up."""
        if self._kin is None:
            return (np.asarray(state.foot_force_raw, dtype=float) - self._offset_raw) / self._scale_raw_per_n
        if self._newest is not None and self._newest[0] == state.t_s:
            return self._newest[1].copy()
        _, jac, _ = self._kin.leg_state_base(state.q_joint_rad)
        unbalanced = self._dynamics.bias_nm(state) - state.tau_joint_nm
        forces = vertical_forces_n(jac, unbalanced, quat_wxyz_to_matrix(state.imu_quat_wxyz))
        self._newest = (state.t_s, forces)
        return forces.copy()
