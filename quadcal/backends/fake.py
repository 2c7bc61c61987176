"""A deterministic robot for tests and the Backend contract suite: a trunk held level at rest, each joint a rotor.

Each joint is a rotor of inertia JOINT_INERTIA_KGM2 under the servo law the motors run,
τ = τ_ff + kp (q_des − q) + kd (dq_des − dq), clamped to ±limits.torque_nm (damping mode: τ = −DAMPING_KD dq),
integrated by semi-implicit Euler over one control period: dq ← dq + τ/I dt, q ← q + dq dt. Each wheel
spins the same way under its torque and its spin inertia. The IMU reads the level trunk at rest (+g up), the
foot sensors read zero. No ground truth, no pushes, no link: a plain Backend.
"""

from __future__ import annotations

import numpy as np

from quadcal.backends.base import ClosingContext
from quadcal.constants import GRAVITY_M_S2
from quadcal.profile import Profile
from quadcal.robot import N_JOINTS, Command, SensorState, StartPose

JOINT_INERTIA_KGM2 = 0.01
DAMPING_KD_NM_S_PER_RAD = 3.0


class FakeBackend(ClosingContext):
    """The robot of a profile reduced to rotors (see the module notes); starts at `start.q_joint_rad`
    (default: the profile's stand pose)."""

    name = "fake"

    def __init__(self, profile: Profile, *, start: StartPose = StartPose()) -> None:
        self.control_dt_s = profile.control.control_dt_s
        self.n_wheels = len(profile.wheels)
        q0 = start.q_joint_rad if start.q_joint_rad is not None else np.tile(profile.gains.stand_q_rad, 4)
        self.q_joint_rad = np.array(q0, dtype=float)
        self.dq_joint_rad_s = np.zeros(N_JOINTS)
        self.tau_joint_nm = np.zeros(N_JOINTS)
        self.wheel_speed_rad_s = np.zeros(self.n_wheels)
        self._wheel_inertia_kgm2 = np.array([w.spin_inertia_kgm2 for w in profile.wheels], dtype=float)
        self._tau_max_nm = float(profile.limits.torque_nm)
        self._cmd = Command.zero(self.n_wheels)
        self._ticks = 0
        self.closed = False

    def read_state(self) -> SensorState:
        return SensorState(
            t_s=self._ticks * self.control_dt_s, q_joint_rad=self.q_joint_rad.copy(),
            dq_joint_rad_s=self.dq_joint_rad_s.copy(), tau_joint_nm=self.tau_joint_nm.copy(),
            imu_quat_wxyz=np.array([1.0, 0.0, 0.0, 0.0]), imu_gyro_rad_s=np.zeros(3),
            imu_acc_m_s2=np.array([0.0, 0.0, GRAVITY_M_S2]), wheel_speed_rad_s=self.wheel_speed_rad_s.copy(),
            foot_force_raw=np.zeros(4))

    def write_command(self, cmd: Command) -> None:
        self._cmd = cmd

    def advance(self) -> None:
        """One control period of the rotors under the last command."""
        c, dt = self._cmd, self.control_dt_s
        if c.damping_only:
            tau, tau_wheel = -DAMPING_KD_NM_S_PER_RAD * self.dq_joint_rad_s, np.zeros(self.n_wheels)
        else:
            tau = (c.tau_joint_nm + c.kp_nm_per_rad * (c.q_des_rad - self.q_joint_rad)
                   + c.kd_nm_s_per_rad * (c.dq_des_rad_s - self.dq_joint_rad_s))
            tau_wheel = c.tau_wheel_nm
        self.tau_joint_nm = np.clip(tau, -self._tau_max_nm, self._tau_max_nm)
        self.dq_joint_rad_s = self.dq_joint_rad_s + self.tau_joint_nm / JOINT_INERTIA_KGM2 * dt
        self.q_joint_rad = self.q_joint_rad + self.dq_joint_rad_s * dt
        if self.n_wheels:
            self.wheel_speed_rad_s = self.wheel_speed_rad_s + tau_wheel / self._wheel_inertia_kgm2 * dt
        self._ticks += 1

    def close(self) -> None:
        self.closed = True
