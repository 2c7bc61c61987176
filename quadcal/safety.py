"""The one place where limits are enforced, for every backend.

Every command passes `SafetyLayer.filter` before it reaches a backend:
- non-finite values in the state or the command stop the run (SafetyStop);
- joint positions beyond the profile's ranges by more than the margin, or joint speeds beyond the
  velocity limit, stop the run;
- the torque the servo law tau_ff + kp (q_des − q) + kd (dq_des − dq) would produce now is clamped to
  ±torque limit: by adjusting the feed-forward part, and where the feedback part alone is beyond the
  limit, by scaling that joint's gains down first (so the feed-forward stays within ±limit too);
- wheel torque is clamped to ±torque_max, and zeroed in the direction that would spin a wheel past its speed limit;
- with a soft start (hardware), the joint gains kp, kd are ramped from zero over `soft_start_s` from the
  first tick; feed-forward torques (legs and wheels) pass within their limits from the start. The ramp is
  for a gain switched onto a position error; a stance leg's −Jᵀf is all feed-forward, and ramping it would
  let a standing robot sag for the first second (the wheels then spin up to catch the body).
`check_link` is the watchdog for backends that talk to hardware (see there).
`safe_command()` is what every stop sends: leg motors in damping mode, wheels at zero torque.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadcal.backends.base import JOINT_NAMES, Command, SensorState
from quadcal.errors import SafetyStop
from quadcal.profile import Profile

SOFT_START_S = 1.0  # the ramp a hardware run starts with
CRC_ERROR_STREAK_MAX = 10  # state packets in a row failing their checksum: 10 ms of garbage at 1 kHz

_STATE_FIELDS = ("q_joint_rad", "dq_joint_rad_s", "tau_joint_nm", "imu_quat_wxyz", "imu_gyro_rad_s",
                 "imu_acc_m_s2", "wheel_speed_rad_s", "foot_force_n")
_COMMAND_FIELDS = ("tau_joint_nm", "q_des_rad", "dq_des_rad_s", "kp_nm_per_rad", "kd_nm_s_per_rad", "tau_wheel_nm")


def _first_non_finite(obj: Any, names: tuple[str, ...]) -> str | None:
    """The first of the named array fields holding a NaN or an infinity (one vectorised check when none does)."""
    if np.isfinite(np.concatenate([np.ravel(getattr(obj, name)) for name in names])).all():
        return None
    return next(name for name in names if not np.isfinite(getattr(obj, name)).all())


def _clip(x: np.ndarray, limit: float | np.ndarray) -> np.ndarray:
    """x clamped to ±limit (np.clip, without its overhead at 12 elements)."""
    return np.minimum(np.maximum(x, -limit), limit)


@dataclass
class SafetyCounters:
    torque_clamped_ticks: int = 0
    wheel_torque_clamped_ticks: int = 0
    wheel_speed_limited_ticks: int = 0


@dataclass
class SafetyLayer:
    profile: Profile
    soft_start_s: float = 0.0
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
        self.watchdog_ms = self.profile.hardware.watchdog_ms
        self._t_first_s: float | None = None

    def check_state(self, state: SensorState) -> None:
        """Raise SafetyStop on non-finite sensors or joints beyond their position/velocity limits."""
        name = _first_non_finite(state, _STATE_FIELDS)
        if name is not None:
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

    def check_link(self, status: Mapping[str, Any]) -> None:
        """The watchdog, on a hardware backend's `link_status()`: raise SafetyStop when the newest robot state
        (`state_age_ms`) or the newest wheel feedback (`wheel_feedback_age_ms`, absent without wheels) is older
        than hardware.watchdog_ms, when `crc_error_streak` reaches CRC_ERROR_STREAK_MAX, or when a wheel driver
        reports a fault (`wheel_fault`, empty when all is well)."""
        age_ms = float(status["state_age_ms"])
        if age_ms > self.watchdog_ms:
            raise SafetyStop(f"watchdog: newest robot state is {age_ms:.1f} ms old "
                             f"(hardware.watchdog_ms {self.watchdog_ms:g})")
        streak = int(status["crc_error_streak"])
        if streak >= CRC_ERROR_STREAK_MAX:
            raise SafetyStop(f"watchdog: {streak} state packets in a row failed their CRC")
        wheel_age_ms = status.get("wheel_feedback_age_ms")
        if wheel_age_ms is not None and float(wheel_age_ms) > self.watchdog_ms:
            raise SafetyStop(f"watchdog: newest wheel feedback is {float(wheel_age_ms):.1f} ms old "
                             f"(hardware.watchdog_ms {self.watchdog_ms:g})")
        if status.get("wheel_fault"):
            raise SafetyStop(f"wheel driver fault: {status['wheel_fault']}")

    def soft_start_fraction(self, t_s: float) -> float:
        """How much of the commanded joint gains passes at t_s: 0 at the first tick, 1 after soft_start_s."""
        if self._t_first_s is None:
            self._t_first_s = t_s
        if self.soft_start_s <= 0:
            return 1.0
        return min(max((t_s - self._t_first_s) / self.soft_start_s, 0.0), 1.0)

    def filter(self, cmd: Command, state: SensorState) -> Command:
        """Check the state, then return a copy of the command within every limit."""
        self.check_state(state)
        name = _first_non_finite(cmd, _COMMAND_FIELDS)
        if name is not None:
            raise SafetyStop(f"non-finite command value in {name} at t={state.t_s:.3f} s")
        if cmd.damping_only:
            return cmd
        ramp = self.soft_start_fraction(state.t_s)
        kp, kd, tau_ff = ramp * cmd.kp_nm_per_rad, ramp * cmd.kd_nm_s_per_rad, cmd.tau_joint_nm
        tau_max = self.tau_max_nm
        feedback = kp * (cmd.q_des_rad - state.q_joint_rad) + kd * (cmd.dq_des_rad_s - state.dq_joint_rad_s)
        gain_scale = np.minimum(1.0, tau_max / np.maximum(np.abs(feedback), 1e-300))
        kp, kd, feedback = gain_scale * kp, gain_scale * kd, gain_scale * feedback
        tau_ff_clamped = _clip(tau_ff, tau_max)
        total = tau_ff_clamped + feedback
        over = np.abs(total) > tau_max
        # the feed-forward that makes the total land within the limit now
        tau_ff_out = np.where(over, _clip(total, tau_max) - feedback, tau_ff_clamped)
        if (over | (tau_ff_clamped != tau_ff) | (gain_scale < 1.0)).any():
            self.counters.torque_clamped_ticks += 1
        return Command(tau_ff_out, cmd.q_des_rad, cmd.dq_des_rad_s, kp, kd,
                       self._wheel_torque(cmd.tau_wheel_nm, state))

    def _wheel_torque(self, tau_nm: np.ndarray, state: SensorState) -> np.ndarray:
        """Wheel torques clamped to their limit and zeroed where they would spin a wheel past its speed limit."""
        if not tau_nm.size:
            return tau_nm
        clamped = _clip(tau_nm, self.wheel_tau_max_nm)
        if (clamped != tau_nm).any():
            self.counters.wheel_torque_clamped_ticks += 1
        speed = state.wheel_speed_rad_s
        over = (np.abs(speed) >= self.wheel_speed_max_rad_s) & (np.sign(clamped) == np.sign(speed))
        if over.any():
            self.counters.wheel_speed_limited_ticks += 1
            clamped = np.where(over, 0.0, clamped)
        return clamped

    def safe_command(self) -> Command:
        """Legs in damping mode, wheels at zero torque."""
        cmd = Command.zero(len(self.profile.wheels))
        cmd.damping_only = True
        return cmd
