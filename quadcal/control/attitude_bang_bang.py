"""Mid-air attitude control with the reaction wheels alone: the time-optimal bang-bang law per wheel axis,
re-planned every tick from the estimated attitude, rate and wheel momentum.

Plant (joints locked, free fall: no external torque about the CoM). Wheel k spins about unit axis a_k (base
frame) with spin inertia J_k and relative momentum ρ_k = J_k ω_rel,k; its motor torque τ_k acts on the wheel and,
reversed, on the body. With I the locked robot's inertia (wheels included as rigid bodies) and A = [a_1 … a_n]:
    L = I ω + A ρ  is conserved,         I' ω̇ = −A τ,   I' = I − Σ J_k a_k a_kᵀ.
So the momentum limit |ρ_k| ≤ h_k is a limit on the body rate, and ρ can be read from the gyro:
ρ = A⁺ (L₀ − I ω), with L₀ taken at release from the gyro and the wheel encoders. That estimate is fresh every
tick, where the wheel drivers' speed feedback may be many ticks old.

Per axis k (roll for the x wheel, pitch for the y wheel), a double integrator in the Euler error e and its rate
ė with |ë| ≤ a_k = τ_max,k |(I'⁻¹)_kk| and the rate kept where the wheel's momentum stays within ±h_k. Cross-axis
coupling (products of inertia, Euler kinematics) is left to the next tick's re-plan. With t the time to the
predicted touchdown, the law picks, in the frame where e ≥ 0 and c = −ė is the speed toward zero:
  - reach:  zero cannot be reached by t even at full torque (accelerate to the rate limit, coast): full torque
            toward zero, coasting at the rate limit; this is what removes the free-end bound's worth of error;
  - land:   zero can be reached by t but not at rest: full torque toward, then full braking once braking from now
            to t would reach zero (bang-coast-bang, e(t) = 0 with the least rate left);
  - settle: rest at zero can be reached by t: the proximate time-optimal servo, speed command
            c_ref = min(√(2 α a e), k_e e) tracked with gain k_c, saturated at ±a (bang-bang far from zero,
            linear near it, so the wheels do not chatter at rest).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from quadcal.robot import Command, SensorState
from quadcal.rotations import quat_wxyz_to_rpy

MIN_TIME_TO_GO_S = 0.02  # past the predicted touchdown the plan still looks this far ahead
BRAKE_MARGIN = 0.95      # α: settle brakes on a curve needing 95 % of the available deceleration
SETTLE_GAIN_PER_S = 20.0   # k_e: the settle law's approach speed per rad of error near zero
SPEED_GAIN_PER_S = 200.0   # k_c: speed-error gain (rad/s² per rad/s); k_c·dt < 1 at 1 kHz
# A command takes this long to act fully: command latency and the drivers' current loop (REALISM §5: 0.5 ms
# and a 1 ms time constant), and state latency; the torque in flight still adds momentum after a stop.
ACTUATION_LAG_S = 0.002

REACH, LAND, SETTLE = "reach", "land", "settle"


def reach_rad(speed_rad_s: float, speed_max_rad_s: float, accel_rad_s2: float, time_s: float) -> float:
    """Distance covered toward zero in `time_s` starting at speed c (toward zero positive): accelerate at a up to
    the speed limit w, then coast."""
    c, w, a, t = speed_rad_s, max(speed_max_rad_s, speed_rad_s), accel_rad_s2, time_s
    t_up = (w - c) / a
    if t <= t_up:
        return c * t + 0.5 * a * t * t
    return c * t_up + 0.5 * a * t_up * t_up + w * (t - t_up)


def time_to_rest_s(error_rad: float, speed_rad_s: float, speed_max_rad_s: float, away_max_rad_s: float,
                   accel_rad_s2: float) -> float:
    """Least time to e = 0 at rest, from error e ≥ 0 closing at speed c, speed toward zero at most w and away from
    it at most w_away (what the overshoot side's return is limited to), deceleration at most a."""
    e, c, w, a = error_rad, speed_rad_s, max(speed_max_rad_s, 1e-9), accel_rad_s2
    if c < 0.0:  # moving away: stop first, further out
        return -c / a + time_to_rest_s(e + c * c / (2 * a), 0.0, w, away_max_rad_s, a)
    if c * c / (2 * a) > e:  # overshoots even braking at once: stop beyond zero, come back
        return c / a + time_to_rest_s(c * c / (2 * a) - e, 0.0, away_max_rad_s, w, a)
    c_peak = math.sqrt(a * e + 0.5 * c * c)  # accelerate to c_peak, brake to rest exactly at zero
    if c_peak <= w:
        return (2 * c_peak - c) / a
    w = max(w, c)
    coast_rad = e - (w * w - c * c) / (2 * a) - w * w / (2 * a)
    return (w - c) / a + max(coast_rad, 0.0) / w + w / a


def axis_acceleration(error_rad: float, rate_rad_s: float, rate_min_rad_s: float, rate_max_rad_s: float,
                      accel_max_rad_s2: float, time_to_go_s: float) -> tuple[float, str]:
    """(ë to command, phase) for one axis: error e, rate ė, the rate interval the momentum limit allows, |ë| ≤ a,
    time to touchdown t (see the module notes). The result is not yet clipped to the rate interval."""
    a, t = accel_max_rad_s2, time_to_go_s
    sign = 1.0 if error_rad >= 0.0 else -1.0
    e, c = sign * error_rad, -sign * rate_rad_s  # e ≥ 0, c > 0 closing
    w = max(-(rate_min_rad_s if sign > 0 else -rate_max_rad_s), 0.0)  # fastest closing rate allowed
    w_away = max(rate_max_rad_s if sign > 0 else -rate_min_rad_s, 0.0)
    if reach_rad(c, w, a, t) <= e:
        push, phase = a, REACH
    elif time_to_rest_s(e, c, w, w_away, a) > t:
        brake_s = min(t, c / a) if c > 0.0 else 0.0
        brakes_to_zero = c > 0.0 and e - (c * brake_s - 0.5 * a * brake_s * brake_s) <= 0.0
        push, phase = (-a if brakes_to_zero else a), LAND
    else:
        speed_ref = min(math.sqrt(2 * BRAKE_MARGIN * a * e), SETTLE_GAIN_PER_S * e, w)
        push, phase = min(max(SPEED_GAIN_PER_S * (speed_ref - c), -a), a), SETTLE
    return -sign * push, phase


def euler_rates_rp(roll_rad: float, pitch_rad: float, gyro_rad_s: np.ndarray) -> tuple[float, float]:
    """(roll rate, pitch rate) of ZYX Euler angles from the body rate ω (base frame)."""
    sr, cr = math.sin(roll_rad), math.cos(roll_rad)
    wx, wy, wz = float(gyro_rad_s[0]), float(gyro_rad_s[1]), float(gyro_rad_s[2])
    return wx + (sr * wy + cr * wz) * math.tan(pitch_rad), cr * wy - sr * wz


@dataclass(frozen=True)
class AttitudeInfo:
    wheel_torque_nm: np.ndarray
    wheel_momentum_nms: np.ndarray  # the gyro estimate ρ the plan used
    phases: tuple[str, ...]         # per wheel: reach | land | settle (none for a wheel on neither axis)
    compute_ms: float               # wall clock (what a deadline sees, preemption included)
    compute_cpu_ms: float           # this thread's CPU time (the law's own work)


class BangBangAttitude:
    """A Controller (quadcal.control.controller) for the fall: the joints held by a fixed command, each wheel by
    the bang-bang law on its axis (x: roll, y: pitch) over the time left to the predicted touchdown, `fall_time_s`
    after `reset` (free fall detected). A wheel whose axis is neither x nor y is held at zero torque."""

    def __init__(self, inertia_base_kgm2: np.ndarray, wheel_axes_in_base: np.ndarray,
                 wheel_spin_inertia_kgm2: np.ndarray, torque_max_nm: np.ndarray, momentum_max_nms: np.ndarray,
                 hold: Command, fall_time_s: float, control_dt_s: float):
        self.inertia = np.asarray(inertia_base_kgm2, dtype=float)
        self.axes = np.asarray(wheel_axes_in_base, dtype=float).T  # (3, n)
        self.spin = np.asarray(wheel_spin_inertia_kgm2, dtype=float)
        self.torque_max_nm = np.asarray(torque_max_nm, dtype=float)
        self.momentum_max_nms = np.asarray(momentum_max_nms, dtype=float)
        self.hold = hold
        self.fall_time_s = fall_time_s
        self.dt_s = control_dt_s
        inertia_free = self.inertia - (self.axes * self.spin) @ self.axes.T
        body_accel_per_nm = -np.linalg.solve(inertia_free, self.axes)  # ω̇ = G τ (3, n)
        rate_per_nms = -np.linalg.solve(self.inertia, self.axes)  # ∂ω/∂ρ at fixed L (3, n)
        self._axis = [int(np.argmax(np.abs(self.axes[:, k]))) for k in range(self.spin.size)]
        self._controlled = [ax in (0, 1) and abs(self.axes[ax, k]) > 0.99 for k, ax in enumerate(self._axis)]
        self._accel_per_nm = np.array([body_accel_per_nm[ax, k] for k, ax in enumerate(self._axis)])
        self._rate_per_nms = np.array([rate_per_nms[ax, k] for k, ax in enumerate(self._axis)])
        self._momentum_of = np.linalg.pinv(self.axes)  # ρ = A⁺ (L − I ω)
        # ρ̇_k per N·m of τ_k (the wheel's share of the reaction: ρ̇ = τ − J aᵀω̇)
        self._momentum_per_nm_s = 1.0 - self.spin * np.array(
            [self.axes[:, k] @ body_accel_per_nm[:, k] for k in range(self.spin.size)])
        self.t_release_s = 0.0
        self._tau_prev_nm = np.zeros(self.spin.size)
        self.momentum_total_nms = np.zeros(3)

    def reset(self, state: SensorState) -> None:
        """Release: the clock to touchdown starts, and the total angular momentum L₀ = I ω + A ρ is latched."""
        self.t_release_s = state.t_s
        self._tau_prev_nm = np.zeros(self.spin.size)
        rho = self.spin * np.asarray(state.wheel_speed_rad_s, dtype=float)
        self.momentum_total_nms = self.inertia @ np.asarray(state.imu_gyro_rad_s, dtype=float) + self.axes @ rho

    def compute(self, state: SensorState, t_s: float) -> tuple[Command, AttitudeInfo]:
        t0, cpu0 = time.perf_counter(), time.thread_time()
        roll, pitch, _ = quat_wxyz_to_rpy(state.imu_quat_wxyz)
        gyro = np.asarray(state.imu_gyro_rad_s, dtype=float)
        errors = (roll, pitch)
        rates = euler_rates_rp(roll, pitch, gyro)
        rho = self._momentum_of @ (self.momentum_total_nms - self.inertia @ gyro)
        rho_ahead = rho + self._momentum_per_nm_s * self._tau_prev_nm * ACTUATION_LAG_S  # once in flight lands
        time_to_go_s = max(self.fall_time_s - (t_s - self.t_release_s), MIN_TIME_TO_GO_S)
        tau = np.zeros(self.spin.size)
        phases = []
        for k, ax in enumerate(self._axis):
            if not self._controlled[k]:
                phases.append("none")
                continue
            g, m, h = self._accel_per_nm[k], self._rate_per_nms[k], self.momentum_max_nms[k]
            # the rate interval in which ρ_k stays within ±h (ω_k moves by m per N·m·s of ρ_k), from where the
            # torque already commanded takes it
            bounds = (rates[ax] + m * (h - rho_ahead[k]), rates[ax] + m * (-h - rho_ahead[k]))
            accel_max = abs(g) * self.torque_max_nm[k]
            accel, phase = axis_acceleration(errors[ax], rates[ax], min(bounds), max(bounds), accel_max,
                                             time_to_go_s)
            # no more than takes the rate to its limit within this tick (the wheel to its momentum limit)
            accel = min(max(accel, (min(bounds) - rates[ax]) / self.dt_s), (max(bounds) - rates[ax]) / self.dt_s)
            tau[k] = float(np.clip(accel / g, -self.torque_max_nm[k], self.torque_max_nm[k]))
            phases.append(phase)
        self._tau_prev_nm = tau
        h = self.hold
        cmd = Command(h.tau_joint_nm.copy(), h.q_des_rad, h.dq_des_rad_s, h.kp_nm_per_rad, h.kd_nm_s_per_rad, tau)
        return cmd, AttitudeInfo(tau, rho, tuple(phases), (time.perf_counter() - t0) * 1e3,
                                 (time.thread_time() - cpu0) * 1e3)
