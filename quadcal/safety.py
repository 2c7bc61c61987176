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
`check_link` is the watchdog for backends that talk to hardware (see there); `check_link_trust` its part on
states the link refused as untrustworthy, which the hardware backend also applies while it opens.
`safe_command()` is what every stop sends: leg motors in damping mode, wheels at zero torque.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadcal.robot import JOINT_NAMES, N_JOINTS, Command, SensorState
from quadcal.errors import SafetyStop
from quadcal.jit import njit
from quadcal.profile import Profile

SOFT_START_S = 1.0  # the ramp a hardware run starts with
CRC_ERROR_STREAK_MAX = 10  # state packets in a row failing their checksum: 10 ms of garbage at 1 kHz

_STATE_FIELDS = ("q_joint_rad", "dq_joint_rad_s", "tau_joint_nm", "imu_quat_wxyz", "imu_gyro_rad_s",
                 "imu_acc_m_s2", "wheel_speed_rad_s", "foot_force_raw")
_COMMAND_FIELDS = ("tau_joint_nm", "q_des_rad", "dq_des_rad_s", "kp_nm_per_rad", "kd_nm_s_per_rad", "tau_wheel_nm")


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
        self.dq_max_rad_s = float(lim.velocity_rad_s)
        self.tau_max_nm = float(lim.torque_nm)
        self.wheel_tau_max_nm = np.array([w.torque_max_nm for w in self.profile.wheels], float)
        self.wheel_speed_max_rad_s = np.array([w.speed_max_rad_s for w in self.profile.wheels], float)
        self.watchdog_ms = self.profile.hardware.watchdog_ms
        self._t_first_s: float | None = None
        self._warm_up()

    def _warm_up(self) -> None:
        """Load the compiled checks (`quadcal.jit`) so the first tick costs what every tick costs."""
        joints, wheels, three = np.zeros(N_JOINTS), np.zeros(len(self.wheel_tau_max_nm)), np.zeros(3)
        _state_violation(joints, joints, joints, np.zeros(4), three, three, wheels, np.zeros(4), self.q_min_rad,
                         self.q_max_rad, float(self.dq_max_rad_s))
        _clamp_command(joints, joints, joints, joints, joints, wheels, joints, joints, wheels, False, 1.0,
                       float(self.tau_max_nm), self.wheel_tau_max_nm, self.wheel_speed_max_rad_s, joints.copy(),
                       joints.copy(), joints.copy(), wheels.copy())

    def check_state(self, state: SensorState) -> None:
        """Raise SafetyStop on non-finite sensors or joints beyond their position/velocity limits."""
        code = _state_violation(state.q_joint_rad, state.dq_joint_rad_s, state.tau_joint_nm, state.imu_quat_wxyz,
                                state.imu_gyro_rad_s, state.imu_acc_m_s2, state.wheel_speed_rad_s,
                                state.foot_force_raw, self.q_min_rad, self.q_max_rad, self.dq_max_rad_s)
        if code == _OK:
            return
        kind, i = divmod(code, _CODE_BASE)
        q, dq = state.q_joint_rad, state.dq_joint_rad_s
        if kind == _NON_FINITE:
            raise SafetyStop(f"non-finite sensor value in {_STATE_FIELDS[i]} at t={state.t_s:.3f} s")
        if kind == _OUT_OF_RANGE:
            raise SafetyStop(f"joint {JOINT_NAMES[i]} at {q[i]:.3f} rad is outside its range "
                             f"[{self.q_min_rad[i]:.3f}, {self.q_max_rad[i]:.3f}] at t={state.t_s:.3f} s")
        raise SafetyStop(f"joint {JOINT_NAMES[i]} speed {dq[i]:.1f} rad/s exceeds "
                         f"{self.dq_max_rad_s:g} rad/s at t={state.t_s:.3f} s")

    def check_link(self, status: Mapping[str, Any]) -> None:
        """The watchdog, on a hardware backend's `link_status()`: raise SafetyStop when the newest robot state
        (`state_age_ms`) or the newest wheel feedback (`wheel_feedback_age_ms`, absent without wheels) is older
        than hardware.watchdog_ms, when `crc_error_streak` reaches CRC_ERROR_STREAK_MAX, when a wheel driver
        reports a fault (`wheel_fault`, empty when all is well), or on a link fault (`check_link_trust`)."""
        check_link_trust(status)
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
        ramp = 1.0 if cmd.damping_only else self.soft_start_fraction(state.t_s)
        out = Command(np.empty(N_JOINTS), cmd.q_des_rad, cmd.dq_des_rad_s, np.empty(N_JOINTS), np.empty(N_JOINTS),
                      np.empty(len(cmd.tau_wheel_nm)))
        code = _clamp_command(cmd.tau_joint_nm, cmd.q_des_rad, cmd.dq_des_rad_s, cmd.kp_nm_per_rad,
                              cmd.kd_nm_s_per_rad, cmd.tau_wheel_nm, state.q_joint_rad, state.dq_joint_rad_s,
                              state.wheel_speed_rad_s, cmd.damping_only, ramp, self.tau_max_nm,
                              self.wheel_tau_max_nm, self.wheel_speed_max_rad_s, out.tau_joint_nm,
                              out.kp_nm_per_rad, out.kd_nm_s_per_rad, out.tau_wheel_nm)
        if code < 0:
            raise SafetyStop(f"non-finite command value in {_COMMAND_FIELDS[-1 - code]} at t={state.t_s:.3f} s")
        if cmd.damping_only:
            return cmd
        c = self.counters
        c.torque_clamped_ticks += bool(code & _TORQUE_CLAMPED)
        c.wheel_torque_clamped_ticks += bool(code & _WHEEL_TORQUE_CLAMPED)
        c.wheel_speed_limited_ticks += bool(code & _WHEEL_SPEED_LIMITED)
        return out

    def safe_command(self) -> Command:
        """Legs in damping mode, wheels at zero torque."""
        cmd = Command.zero(len(self.profile.wheels))
        cmd.damping_only = True
        return cmd


def check_link_trust(status: Mapping[str, Any]) -> None:
    """Raise SafetyStop when the link refused a state from the robot as a fault (`link_fault`, the first in words;
    `tick_jumps`, `bad_quaternion`, `bad_mode` count them): a tick jump, an IMU quaternion off unit norm, or joint
    motors in a mode not commanded (quadcal.backends.hardware.udp_link). One is enough: each means the robot, or
    what speaks for it, no longer reports what the controller can act on."""
    if status.get("link_fault"):
        raise SafetyStop(f"link fault: {status['link_fault']}")


_OK, _CODE_BASE = -1, 1000
_NON_FINITE, _OUT_OF_RANGE, _TOO_FAST = 0, 1, 2
_TORQUE_CLAMPED, _WHEEL_TORQUE_CLAMPED, _WHEEL_SPEED_LIMITED = 1, 2, 4


@njit
def _first_non_finite(arrays: tuple) -> int:
    """Index of the first array holding a NaN or an infinity, −1 if none does."""
    for k, a in enumerate(arrays):
        for x in a:
            if not math.isfinite(x):
                return k
    return -1


@njit
def _state_violation(q: np.ndarray, dq: np.ndarray, tau: np.ndarray, quat: np.ndarray, gyro: np.ndarray,
                     acc: np.ndarray, wheel_speed: np.ndarray, foot_force: np.ndarray, q_min: np.ndarray,
                     q_max: np.ndarray, dq_max: float) -> int:
    """_OK, or kind × _CODE_BASE + index: the first non-finite field (in _STATE_FIELDS order), else the first
    joint outside [q_min, q_max], else the first joint faster than dq_max."""
    field = _first_non_finite((q, dq, tau, quat, gyro, acc, wheel_speed, foot_force))
    if field >= 0:
        return _NON_FINITE * _CODE_BASE + field
    for i in range(q.shape[0]):
        if q[i] < q_min[i] or q[i] > q_max[i]:
            return _OUT_OF_RANGE * _CODE_BASE + i
    for i in range(dq.shape[0]):
        if abs(dq[i]) > dq_max:
            return _TOO_FAST * _CODE_BASE + i
    return _OK


@njit
def _clamp_command(tau_ff: np.ndarray, q_des: np.ndarray, dq_des: np.ndarray, kp: np.ndarray, kd: np.ndarray,
                   tau_wheel: np.ndarray, q: np.ndarray, dq: np.ndarray, wheel_speed: np.ndarray, damping_only: bool,
                   ramp: float, tau_max: float, wheel_tau_max: np.ndarray, wheel_speed_max: np.ndarray,
                   tau_ff_out: np.ndarray, kp_out: np.ndarray, kd_out: np.ndarray, tau_wheel_out: np.ndarray) -> int:
    """The command within every limit (see the module docstring), into the *_out arrays.

    Returns −1 − k when command field k (_COMMAND_FIELDS order) is not finite, else the flags of what was
    limited (_TORQUE_CLAMPED, _WHEEL_TORQUE_CLAMPED, _WHEEL_SPEED_LIMITED); a damping-only command is only
    checked. Per joint, with the gains ramped: feedback b = kp (q_des − q) + kd (dq_des − dq); gains and b
    scaled by min(1, τ_max/|b|); feed-forward clamped to ±τ_max, then set so |ff + b| ≤ τ_max.
    """
    field = _first_non_finite((tau_ff, q_des, dq_des, kp, kd, tau_wheel))
    if field >= 0:
        return -1 - field
    if damping_only:
        return 0
    flags = 0
    for j in range(tau_ff.shape[0]):
        kp_j, kd_j = ramp * kp[j], ramp * kd[j]
        feedback = kp_j * (q_des[j] - q[j]) + kd_j * (dq_des[j] - dq[j])
        scale = min(1.0, tau_max / max(abs(feedback), 1e-300))
        kp_out[j], kd_out[j], feedback = scale * kp_j, scale * kd_j, scale * feedback
        ff = min(max(tau_ff[j], -tau_max), tau_max)
        total = ff + feedback
        over = abs(total) > tau_max
        tau_ff_out[j] = min(max(total, -tau_max), tau_max) - feedback if over else ff
        if over or ff != tau_ff[j] or scale < 1.0:
            flags |= _TORQUE_CLAMPED
    for w in range(tau_wheel.shape[0]):
        t = min(max(tau_wheel[w], -wheel_tau_max[w]), wheel_tau_max[w])
        if t != tau_wheel[w]:
            flags |= _WHEEL_TORQUE_CLAMPED
        if abs(wheel_speed[w]) >= wheel_speed_max[w] and np.sign(t) == np.sign(wheel_speed[w]):
            flags |= _WHEEL_SPEED_LIMITED
            t = 0.0
        tau_wheel_out[w] = t
    return flags
