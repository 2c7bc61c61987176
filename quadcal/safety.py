"""The one place where limits are enforced, for every backend.

Every command passes `SafetyLayer.filter` before it reaches a backend:
- non-finite values in the state or the command stop the run (SafetyStop);
- joint positions beyond the profile's ranges by more than the margin, or joint speeds beyond the
  velocity limit, stop the run;
- feed-forward joint torque is clamped to ±torque limit, and so is the torque the servo law
  tau_ff + kp (q_des − q) + kd (dq_des − dq) would produce now (by scaling the feed-forward part);
- wheel torque is clamped to ±torque_max, and zeroed in the direction that would spin a wheel past its speed limit.
`safe_command()` is what every stop sends: leg motors in damping mode, wheels at zero torque.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quadcal.backends.base import JOINT_NAMES, Command, SensorState
from quadcal.errors import SafetyStop
from quadcal.profile import Profile


@dataclass
class SafetyCounters:
    torque_clamped_ticks: int = 0
    wheel_torque_clamped_ticks: int = 0
    wheel_speed_limited_ticks: int = 0


@dataclass
class SafetyLayer:
    profile: Profile
    counters: SafetyCounters = field(default_factory=SafetyCounters)

    def __post_init__(self) -> None:
        lim = self.profile.limits
        lo = np.array([lim.hip_rad[0], lim.thigh_rad[0], lim.calf_rad[0]] * 4)
        hi = np.array([lim.hip_rad[1], lim.thigh_rad[1], lim.calf_rad[1]] * 4)
        self.q_min_rad = lo - lim.position_margin_rad
        self.q_max_rad = hi + lim.position_margin_rad
        self.dq_max_rad_s = lim.velocity_rad_s
        self.tau_max_nm = lim.torque_nm
        self.wheel_tau_max_nm = np.array([w.torque_max_nm for w in self.profile.wheels])
        self.wheel_speed_max_rad_s = np.array([w.speed_max_rad_s for w in self.profile.wheels])

    def check_state(self, state: SensorState) -> None:
        """Raise SafetyStop on non-finite sensors or joints beyond their position/velocity limits."""
        for name in ("q_joint_rad", "dq_joint_rad_s", "imu_quat_wxyz", "imu_gyro_rad_s", "wheel_speed_rad_s"):
            if not np.all(np.isfinite(getattr(state, name))):
                raise SafetyStop(f"non-finite sensor value in {name} at t={state.t_s:.3f} s")
        q = state.q_joint_rad
        bad = np.flatnonzero((q < self.q_min_rad) | (q > self.q_max_rad))
        if bad.size:
            i = int(bad[0])
            raise SafetyStop(f"joint {JOINT_NAMES[i]} at {q[i]:.3f} rad is outside its range "
                             f"[{self.q_min_rad[i]:.3f}, {self.q_max_rad[i]:.3f}] at t={state.t_s:.3f} s")
        fast = np.flatnonzero(np.abs(state.dq_joint_rad_s) > self.dq_max_rad_s)
        if fast.size:
            i = int(fast[0])
            raise SafetyStop(f"joint {JOINT_NAMES[i]} speed {state.dq_joint_rad_s[i]:.1f} rad/s exceeds "
                             f"{self.dq_max_rad_s:g} rad/s at t={state.t_s:.3f} s")

    def filter(self, cmd: Command, state: SensorState) -> Command:
        """Check the state, then return a copy of the command within every limit."""
        self.check_state(state)
        for name in ("tau_joint_nm", "q_des_rad", "dq_des_rad_s", "kp_nm_per_rad", "kd_nm_s_per_rad", "tau_wheel_nm"):
            if not np.all(np.isfinite(getattr(cmd, name))):
                raise SafetyStop(f"non-finite command value in {name} at t={state.t_s:.3f} s")
        if cmd.damping_only:
            return cmd
        tau_max = self.tau_max_nm
        tau_ff = np.clip(cmd.tau_joint_nm, -tau_max, tau_max)
        feedback = cmd.kp_nm_per_rad * (cmd.q_des_rad - state.q_joint_rad) + \
            cmd.kd_nm_s_per_rad * (cmd.dq_des_rad_s - state.dq_joint_rad_s)
        total = np.clip(tau_ff + feedback, -tau_max, tau_max)
        tau_ff = total - feedback  # the feed-forward that makes the total land within the limit now
        if np.any(tau_ff != cmd.tau_joint_nm):
            self.counters.torque_clamped_ticks += 1
        tau_w = cmd.tau_wheel_nm
        if tau_w.size:
            clamped = np.clip(tau_w, -self.wheel_tau_max_nm, self.wheel_tau_max_nm)
            if np.any(clamped != tau_w):
                self.counters.wheel_torque_clamped_ticks += 1
            speed = state.wheel_speed_rad_s
            over = (np.abs(speed) >= self.wheel_speed_max_rad_s) & (np.sign(clamped) == np.sign(speed))
            if np.any(over):
                self.counters.wheel_speed_limited_ticks += 1
                clamped = np.where(over, 0.0, clamped)
            tau_w = clamped
        return Command(tau_ff, cmd.q_des_rad, cmd.dq_des_rad_s, cmd.kp_nm_per_rad, cmd.kd_nm_s_per_rad, tau_w)

    def safe_command(self) -> Command:
        """Legs in damping mode, wheels at zero torque."""
        cmd = Command.zero(len(self.profile.wheels))
        cmd.damping_only = True
        return cmd
