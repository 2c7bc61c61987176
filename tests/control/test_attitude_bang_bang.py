"""The drop test's bounds and its bang-bang attitude law, against a brute-force simulation of a one-axis gyrostat
(a body and a wheel, integrated in small steps, sharing nothing with the formulas), hand values and a linear
program that finds the optimal torque shape on its own."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadcal.control.attitude_bang_bang import BangBangAttitude, axis_acceleration, time_to_rest_s
from quadcal.experiments.drop_test import free_end_limit_rad, rest_to_rest_limit_rad
from quadcal.robot import Command, SensorState

# a1_rw-like pitch and roll axes: (τ_max N·m, h N·m·s, locked inertia kg·m², wheel spin inertia kg·m²)
PITCH = (5.0, 5.28e-3 * 1900 * 2 * math.pi / 60, 0.473, 5.28e-3)
ROLL = (5.0, 1.89e-3 * 1900 * 2 * math.pi / 60, 0.230, 1.89e-3)


class Gyrostat:
    """One axis: a body of inertia I − J and a wheel of spin inertia J, the motor torque τ on the wheel and −τ
    on the body: (I − J) ω̇ = −τ, J (ω̇ + ω̇_r) = τ. The wheel's relative momentum J ω_r stays within ±h (the
    motor gives no more torque that way at its speed limit). With a no-load speed ω₀ the motor's back-EMF leaves
    at most τ_max (1 − |ω_r|/ω₀) of the torque that drives the wheel faster, τ_max when it brakes. Explicit steps
    of dt."""

    def __init__(self, inertia: float, spin: float, momentum_max: float, angle: float = 0.0,
                 torque_max: float = math.inf, no_load_speed: float | None = None):
        self.body, self.spin, self.h = inertia - spin, spin, momentum_max
        self.torque_max, self.no_load_speed = torque_max, no_load_speed
        self.angle, self.rate, self.wheel_rate = angle, 0.0, 0.0

    def step(self, tau: float, dt: float) -> None:
        if self.no_load_speed is not None and tau * self.wheel_rate > 0:
            envelope = self.torque_max * max(1.0 - abs(self.wheel_rate) / self.no_load_speed, 0.0)
            tau = math.copysign(min(abs(tau), envelope), tau)
        body_acc = -tau / self.body
        wheel_acc = tau / self.spin - body_acc  # ω̇_r = τ/J − ω̇
        new_wheel_rate = self.wheel_rate + wheel_acc * dt
        limit = self.h / self.spin
        if abs(new_wheel_rate) > limit:  # only the part of the step's torque that the speed limit allows
            body_acc *= (math.copysign(limit, new_wheel_rate) - self.wheel_rate) / (wheel_acc * dt)
            new_wheel_rate = math.copysign(limit, new_wheel_rate)
        self.angle += self.rate * dt + 0.5 * body_acc * dt * dt
        self.rate += body_acc * dt
        self.wheel_rate = new_wheel_rate


def bang_coast_angle(torque: float, momentum_max: float, inertia: float, spin: float, duration: float,
                     dt: float = 2e-6, no_load_speed: float | None = None) -> float:
    """The angle a gyrostat at rest turns in `duration` under full torque (the wheel coasting once at its limit)."""
    plant = Gyrostat(inertia, spin, momentum_max, torque_max=torque, no_load_speed=no_load_speed)
    for _ in range(round(duration / dt)):
        plant.step(-torque, dt)
    return plant.angle


# --- the bounds ---------------------------------------------------------------------------------------
def test_free_end_limit_by_hand():
    # the pitch case with J = 0: h = 1.05 < τT = 1.53, so (hT − h²/(2τ))/I
    # = (1.05·0.306 − 1.1025/10)/0.473 = (0.3213 − 0.11025)/0.473 = 0.21105/0.473
    assert free_end_limit_rad(5.0, 1.05, 0.473, 0.0, 0.306) == pytest.approx(0.4461945031712474, rel=1e-12)
    # unsaturated, J = 0: τT²/(2I) = 5·0.09/0.946
    assert free_end_limit_rad(5.0, 2.0, 0.473, 0.0, 0.3) == pytest.approx(0.47568710359408034, rel=1e-12)
    for bad in ((0.0, 1.0, 0.5, 0.0, 0.3), (5.0, 0.0, 0.5, 0.0, 0.3), (5.0, 1.0, 0.5, 0.0, 0.0)):
        assert free_end_limit_rad(*bad) == 0.0 and rest_to_rest_limit_rad(*bad) == 0.0


@pytest.mark.parametrize("axis, duration", [(PITCH, 0.306), (PITCH, 0.15), (ROLL, 0.31), (ROLL, 0.05),
                                            ((3.0, 0.2, 0.3, 0.01), 0.4)])
def test_free_end_limit_against_a_simulated_gyrostat(axis, duration):
    """Saturating (pitch and roll at 0.3 s, the last case) and not (pitch at 0.15 s, roll at 0.05 s)."""
    assert free_end_limit_rad(*axis, duration) == pytest.approx(bang_coast_angle(*axis, duration), rel=2e-5)


@pytest.mark.parametrize("axis, duration", [(PITCH, 0.31), (PITCH, 0.12), (ROLL, 0.31), (ROLL, 0.05),
                                            ((3.0, 0.2, 0.3, 0.01), 0.4)])
def test_free_end_limit_under_the_back_emf_envelope_against_a_simulated_gyrostat(axis, duration):
    """The a1_rw motors' 3800 RPM no-load speed: saturating (pitch and roll at 0.31 s, the last case) and not."""
    no_load = 3800 * 2 * math.pi / 60
    bound = free_end_limit_rad(*axis, duration, no_load)
    assert bound == pytest.approx(bang_coast_angle(*axis, duration, no_load_speed=no_load), rel=2e-5)
    assert bound < free_end_limit_rad(*axis, duration)


def test_back_emf_bound_by_hand():
    """Pitch wheel, not saturating: ω_r = ω₀(1 − e^(−t/t_c)), t_c = ω₀ J (I − J)/(I τ), angle (J/I) ω₀ (T − t_c (1 −
    e^(−T/t_c))); with I = 0.473, J = 5.28e-3, τ = 5, ω₀ = 400, T = 0.1: t_c = 400·5.28e-3·0.46772/2.365 = 0.41769 s,
    e^(−0.23941) = 0.78710, angle 0.011163·400·(0.1 − 0.41769·0.21290) = 4.4651·0.011074 = 0.04944 (flat: 0.05345)."""
    tc = 400 * 5.28e-3 * (0.473 - 5.28e-3) / (0.473 * 5.0)
    by_hand = 5.28e-3 / 0.473 * 400 * (0.1 - tc * (1 - math.exp(-0.1 / tc)))
    assert by_hand == pytest.approx(0.04944, rel=1e-3)
    assert free_end_limit_rad(5.0, 10.0, 0.473, 5.28e-3, 0.1, 400.0) == pytest.approx(by_hand, rel=1e-12)


def free_end_angle_lp(torque: float, momentum_max: float, inertia: float, spin: float, duration: float,
                      rest_at_end: bool, steps: int = 600, no_load_speed: float | None = None) -> float:
    """The largest rotation of the gyrostat in `duration`, by a linear program over piecewise-constant torques:
    with k = I/(I − J), the wheel's momentum ρ_(j+1) = ρ_j + k τ_j dt, |ρ| ≤ h, the body rate −ρ/I, and the
    angle the trapezoid sum of it (exact for ρ piecewise linear); rest_at_end adds ρ(T) = 0. With a no-load speed
    the back-EMF envelope at each step's start, −τ_max (1 + ρ_j/(J ω₀)) ≤ τ_j ≤ τ_max (1 − ρ_j/(J ω₀)), linear in τ."""
    from scipy.optimize import linprog

    dt, k = duration / steps, inertia / (inertia - spin)
    lower = np.tril(np.ones((steps, steps))) * dt * k  # ρ_(j+1) from τ_0..τ_j
    weights = (dt / inertia) * (lower.sum(axis=0) - 0.5 * lower[-1])
    a_ub, b_ub = np.vstack([lower, -lower]), np.full(2 * steps, momentum_max)
    if no_load_speed is not None:
        start = np.vstack([np.zeros(steps), lower[:-1]]) / (spin * no_load_speed)  # ρ_j/(J ω₀) from τ
        a_ub = np.vstack([a_ub, np.eye(steps) + torque * start, -np.eye(steps) - torque * start])
        b_ub = np.concatenate([b_ub, np.full(2 * steps, torque)])
    result = linprog(-weights, A_ub=a_ub, b_ub=b_ub,
                     A_eq=lower[-1:] if rest_at_end else None, b_eq=[0.0] if rest_at_end else None,
                     bounds=[(-torque, torque)] * steps, method="highs")
    assert result.status == 0, result.message
    return float(-result.fun)


@pytest.mark.parametrize("axis, duration", [(PITCH, 0.306), (ROLL, 0.31), (PITCH, 0.12)])
def test_both_limits_are_the_optimum_a_linear_program_finds(axis, duration):
    """Nothing in the program assumes bang-bang; the grid costs it up to ~1e-4 where a switch falls between
    grid points."""
    assert free_end_limit_rad(*axis, duration) == pytest.approx(
        free_end_angle_lp(*axis, duration, rest_at_end=False), rel=2e-4)
    assert rest_to_rest_limit_rad(*axis, duration) == pytest.approx(
        free_end_angle_lp(*axis, duration, rest_at_end=True), rel=2e-4)
    assert rest_to_rest_limit_rad(*axis, duration) < free_end_limit_rad(*axis, duration)


@pytest.mark.parametrize("axis, duration", [(PITCH, 0.31), (ROLL, 0.31), (PITCH, 0.12)])
def test_both_back_emf_limits_are_the_optimum_a_linear_program_finds(axis, duration):
    """The envelope at each grid step's start lets the program's torque run ahead of the continuous envelope by
    O(dt): it may exceed the bound by up to ~5e-4 at 1200 steps, never fall short of it by more than 1e-4."""
    no_load = 3800 * 2 * math.pi / 60
    for rest in (False, True):
        bound = (rest_to_rest_limit_rad if rest else free_end_limit_rad)(*axis, duration, no_load)
        lp = free_end_angle_lp(*axis, duration, rest_at_end=rest, steps=1200, no_load_speed=no_load)
        assert -1e-4 <= lp / bound - 1 <= 5e-4
    assert rest_to_rest_limit_rad(*axis, duration, no_load) < free_end_limit_rad(*axis, duration, no_load)


# --- the one-axis law ---------------------------------------------------------------------------------
def test_time_to_rest_by_hand():
    a = 10.0
    assert time_to_rest_s(0.1, 0.0, 100.0, 100.0, a) == pytest.approx(2 * math.sqrt(0.1 / a), rel=1e-12)
    # capped at w = 0.5 rad/s: 0.05 s up (0.0125 rad), coast 0.275 rad at 0.5 (0.55 s), 0.05 s down
    assert time_to_rest_s(0.3, 0.0, 0.5, 0.5, a) == pytest.approx(0.65, rel=1e-12)
    # moving away at 1 rad/s: 0.1 s to stop, 0.05 rad further out, then from rest at 0.15 rad
    assert time_to_rest_s(0.1, -1.0, 100.0, 100.0, a) == pytest.approx(0.1 + 2 * math.sqrt(0.15 / a), rel=1e-12)
    # closing too fast to stop: 0.2 s braking to 0.2 rad past zero, then back
    assert time_to_rest_s(0.0, 2.0, 100.0, 100.0, a) == pytest.approx(0.2 + 2 * math.sqrt(0.2 / a), rel=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_axis_law_phases_and_signs(sign):
    a = 10.0
    # 0.6 rad with 0.3 s to go: at most 0.45 rad reachable: full acceleration toward zero
    assert axis_acceleration(sign * 0.6, 0.0, -5.0, 5.0, a, 0.3) == (-sign * a, "reach")
    # 0.3 rad from rest: rest to rest takes 2√(0.03) = 0.346 s > 0.3 s: land, accelerating
    assert axis_acceleration(sign * 0.3, 0.0, -5.0, 5.0, a, 0.3) == (-sign * a, "land")
    # closing at 2 rad/s with 0.2 s to go: rest at zero takes (2√(10·0.3 + 2) − 2)/10 = 0.247 s > 0.2 s;
    # braking from now until it stops (0.2 s) covers 0.2 rad < 0.3: not yet
    assert axis_acceleration(sign * 0.3, -sign * 2.0, -5.0, 5.0, a, 0.2) == (-sign * a, "land")
    # closing at 2.6 rad/s: braking for the 0.2 s covers 0.52 − 0.2 = 0.32 rad ≥ 0.3: brake now
    assert axis_acceleration(sign * 0.3, -sign * 2.6, -5.0, 5.0, a, 0.2) == (sign * a, "land")
    # 0.05 rad, 1 s to go: settle; the speed command min(√(2·0.95·10·0.05), 20·0.05) = √0.95 rad/s
    accel, phase = axis_acceleration(sign * 0.05, -sign * 0.97, -5.0, 5.0, a, 1.0)
    assert phase == "settle" and accel == pytest.approx(-sign * 200.0 * (math.sqrt(0.95) - 0.97), rel=1e-9)
    # the rate limit: closing already at the limit (5 rad/s), too far to reach: still "reach" (the caller clips
    # the acceleration to the rate limit: the wheel coasts)
    assert axis_acceleration(sign * 3.0, -sign * 5.0, -5.0, 5.0, a, 0.3) == (-sign * a, "reach")


def _pitch_state(t_s: float, pitch: float, rate: float, wheel_rate: float) -> SensorState:
    return SensorState(t_s=t_s, q_joint_rad=np.zeros(12), dq_joint_rad_s=np.zeros(12), tau_joint_nm=np.zeros(12),
                       imu_quat_wxyz=np.array([math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0]),
                       imu_gyro_rad_s=np.array([0.0, rate, 0.0]), imu_acc_m_s2=np.zeros(3),
                       wheel_speed_rad_s=np.array([0.0, wheel_rate]))


def closed_loop_pitch(pitch0: float, fall_s: float, dt: float = 1e-3, substeps: int = 20
                      ) -> tuple[Gyrostat, float]:
    """The controller at 1 kHz on the simulated pitch gyrostat (wheel encoder read once every 10 ms, as the
    drivers report it); returns the plant at the end and the largest wheel momentum reached."""
    tau_max, h, inertia, spin = PITCH
    hold = Command.joint_pd(np.zeros(12), 0.0, 0.0, 2)
    ctrl = BangBangAttitude(np.diag([0.23, inertia, 0.5]), np.eye(3)[:2], np.array([1.89e-3, spin]),
                            np.array([5.0, tau_max]), np.array([0.37, h]), hold, fall_s, dt)
    plant = Gyrostat(inertia, spin, h * 2.0, pitch0)  # the plant lets the wheel past h: the law must not
    ctrl.reset(_pitch_state(0.0, pitch0, 0.0, 0.0))
    encoder, peak = 0.0, 0.0
    for i in range(round(fall_s / dt)):
        if i % 10 == 0:
            encoder = plant.wheel_rate
        cmd, _ = ctrl.compute(_pitch_state(i * dt, plant.angle, plant.rate, encoder), i * dt)
        for _ in range(substeps):
            plant.step(float(cmd.tau_wheel_nm[1]), dt / substeps)
            peak = max(peak, abs(plant.spin * plant.wheel_rate))
    return plant, peak


def test_closed_loop_removes_the_free_end_limit_within_the_momentum_limit():
    fall_s = 0.31
    plant, peak = closed_loop_pitch(0.6, fall_s)
    limit = free_end_limit_rad(*PITCH, fall_s)
    assert (0.6 - plant.angle) / limit >= 0.99
    assert peak <= PITCH[1] * 1.001


def test_closed_loop_lands_at_zero_when_it_can():
    fall_s = 0.31
    between = 0.5 * (rest_to_rest_limit_rad(*PITCH, fall_s) + free_end_limit_rad(*PITCH, fall_s))
    plant, _ = closed_loop_pitch(between, fall_s)
    assert abs(plant.angle) < 0.01 * between  # at zero at touchdown, still turning
    plant, _ = closed_loop_pitch(0.15, fall_s)  # within the rest-to-rest limit: at rest at zero
    assert abs(plant.angle) < 1e-3 and abs(plant.rate) < 0.02
