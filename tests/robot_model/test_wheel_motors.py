"""WheelMotorModel: the current loop's step response, the back-EMF envelope, bearing friction that brings a wheel
to rest without oscillating, speed feedback held between CAN frames, and the zero model's plain clip."""

import math

import numpy as np
import pytest

from quadcal.robot_model.config import RobotModelConfig, WheelMotorConfig
from quadcal.robot_model.wheel_motors import FRICTION_SMOOTHING_RAD_S, WheelMotorModel

DT_S = 0.0005  # models/a1.xml's physics step
LAG_ONLY = WheelMotorConfig(current_bandwidth_rad_s=1000.0, no_load_speed_rad_s=None, bearing_friction_nm=0.0,
                            feedback_period_s=0.0)
ENVELOPE_ONLY = WheelMotorConfig(current_bandwidth_rad_s=None, no_load_speed_rad_s=400.0, bearing_friction_nm=0.0,
                                 feedback_period_s=0.0)
FRICTION_ONLY = WheelMotorConfig(current_bandwidth_rad_s=None, no_load_speed_rad_s=None, bearing_friction_nm=0.005,
                                 feedback_period_s=0.0)


def test_current_loop_step_response_at_the_physics_steps():
    model = WheelMotorModel(LAG_ONLY, np.array([5.0, 5.0]))
    cmd, still = np.array([1.0, -2.0]), np.zeros(2)
    got = np.array([model.torque_nm(cmd, still, DT_S) for _ in range(40)])
    t = DT_S * np.arange(1, 41)
    np.testing.assert_allclose(got, np.outer(1 - np.exp(-1000.0 * t), cmd), rtol=1e-12, atol=0)
    assert got[0, 0] == pytest.approx(0.3934693402873666, rel=1e-15)  # 1 − e^(−1/2), one step of 0.5 ms


def test_step_response_follows_time_with_uneven_steps():
    model = WheelMotorModel(LAG_ONLY, np.array([5.0]))
    dts = [0.0005, 0.002, 0.0001, 0.001]
    got = [model.torque_nm(np.array([1.0]), np.zeros(1), dt)[0] for dt in dts]
    np.testing.assert_allclose(got, 1 - np.exp(-1000.0 * np.cumsum(dts)), rtol=1e-12)


def test_command_clipped_to_the_torque_limit_before_the_lag():
    model = WheelMotorModel(LAG_ONLY, np.array([5.0, 3.0]))
    got = np.array([model.torque_nm(np.array([10.0, -10.0]), np.zeros(2), DT_S) for _ in range(100)])
    assert np.all(np.abs(got) <= [5.0, 3.0])
    np.testing.assert_allclose(got[:, 0], 5.0 * (1 - np.exp(-1000.0 * DT_S * np.arange(1, 101))), rtol=1e-12)
    np.testing.assert_allclose(got[-1], [5.0, -3.0], rtol=1e-9)


@pytest.mark.parametrize(("cmd", "omega", "want"), [
    (5.0, 200.0, 2.5),      # driving at half the no-load speed: half the torque
    (-5.0, -200.0, -2.5),
    (5.0, 300.0, 1.25),     # a quarter left at 3/4
    (1.0, 300.0, 1.0),      # under the envelope: as commanded
    (5.0, 450.0, 0.0),      # beyond no-load speed: nothing in the driving direction
    (-5.0, 200.0, -5.0),    # braking: the full limit
    (5.0, -450.0, 5.0),
    (-5.0, 0.0, -5.0),      # at rest: the full limit either way
])
def test_back_emf_envelope(cmd, omega, want):
    model = WheelMotorModel(ENVELOPE_ONLY, np.array([5.0]))
    assert model.torque_nm(np.array([cmd]), np.array([omega]), DT_S)[0] == pytest.approx(want, abs=1e-15)


def test_envelope_caps_the_loop_state_which_then_rises_at_the_loop_rate():
    cfg = WheelMotorConfig(current_bandwidth_rad_s=1000.0, no_load_speed_rad_s=400.0, bearing_friction_nm=0.0,
                           feedback_period_s=0.0)
    model = WheelMotorModel(cfg, np.array([5.0]))
    for _ in range(200):  # 0.1 s: the loop has long settled on the cap
        capped = model.torque_nm(np.array([5.0]), np.array([200.0]), DT_S)[0]
    assert capped == pytest.approx(2.5, abs=1e-15)
    a = 1 - math.exp(-1000.0 * DT_S)
    released = model.torque_nm(np.array([5.0]), np.zeros(1), DT_S)[0]
    assert released == pytest.approx(2.5 + a * (5.0 - 2.5), rel=1e-14)  # from the cap, not a jump to 5


@pytest.mark.parametrize(("omega", "want"), [
    (100.0, -0.005), (-100.0, 0.005), (0.0, 0.0),
    (FRICTION_SMOOTHING_RAD_S, -0.005 * 0.7615941559557649),  # tanh(1)
])
def test_bearing_friction_opposes_the_speed(omega, want):
    model = WheelMotorModel(FRICTION_ONLY, np.array([5.0]))
    assert model.torque_nm(np.zeros(1), np.array([omega]), DT_S)[0] == pytest.approx(want, rel=1e-14, abs=1e-18)


@pytest.mark.parametrize("friction_nm", [0.005, 0.3])  # the default, and close to the stated 0.38 N·m bound
def test_friction_spins_a_wheel_down_without_oscillating(friction_nm):
    inertia_kgm2 = 1.89e-3  # the lighter a1_rw wheel (FACTS §2)
    model = WheelMotorModel(WheelMotorConfig(None, None, friction_nm, 0.0), np.array([5.0]))
    omega = np.array([1.0])
    history = []
    for _ in range(4000):  # 2 s, far beyond the ≤ 0.38 s the wheel takes to reach rest
        omega = omega + DT_S * model.torque_nm(np.zeros(1), omega, DT_S) / inertia_kgm2
        history.append(omega[0])
    history = np.array(history)
    # monotone decay with no reversal: ω shrinks by at most the factor 1 − dt f/(I ω_ε) per step near rest, down to
    # subnormal numbers, where a rounding of a few 1e-322 rad/s either way is zero
    assert np.all(history > -1e-300) and np.all(np.diff(history) <= 0)
    assert history[-1] < 1e-3
    if friction_nm == 0.005:
        # Coulomb deceleration f/I while ω ≫ ω_ε: ω(0.1 s) = 1 − 0.1·0.005/1.89e-3 (tanh ≥ tanh(7) on the way)
        assert history[199] == pytest.approx(1 - 0.1 * friction_nm / inertia_kgm2, abs=1e-5)


def test_feedback_held_between_frames():
    model = WheelMotorModel(replace_period(0.01), np.array([5.0, 5.0]))
    t = 0.0
    for step in range(200):  # 0.1 s of physics steps, t summed as a backend does
        omega = np.array([step, -2.0 * step], dtype=float)
        got = model.feedback_rad_s(omega, t)
        frame_step = 20 * (step // 20)  # 10 ms = 20 steps of 0.5 ms
        assert got.tolist() == [frame_step, -2.0 * frame_step], step
        t += DT_S


def test_feedback_resampled_after_reset_and_live_without_a_period():
    model = WheelMotorModel(replace_period(0.01), np.array([5.0]))
    model.feedback_rad_s(np.array([3.0]), 0.0)
    assert model.feedback_rad_s(np.array([4.0]), 0.005).tolist() == [3.0]
    model.reset()
    assert model.feedback_rad_s(np.array([4.0]), 0.005).tolist() == [4.0]
    live = WheelMotorModel(replace_period(0.0), np.array([5.0]))
    omega = np.array([7.25])
    got = live.feedback_rad_s(omega, 0.0123)
    assert got.tolist() == [7.25] and got is not omega


def test_zero_model_is_the_clipped_command():
    cfg = RobotModelConfig.zero().wheel_motors
    model = WheelMotorModel(cfg, np.array([5.0, 2.0]))
    rng = np.random.default_rng(0)
    cmds = [np.array([-0.0, 0.0]), np.array([7.0, -3.0]), np.array([-5.0, 2.0]), rng.normal(size=2) * 4]
    for cmd in cmds:
        omega = rng.normal(size=2) * 300
        got = model.torque_nm(cmd, omega, DT_S)
        assert got.tobytes() == np.clip(cmd, [-5.0, -2.0], [5.0, 2.0]).tobytes()  # bit for bit, −0.0 included
        fb = model.feedback_rad_s(omega, 0.001)
        assert fb.tobytes() == omega.tobytes()


def test_wrong_torque_limit_shape_is_refused():
    with pytest.raises(ValueError, match=r"torque_max_nm: expected shape \(n,\)"):
        WheelMotorModel(WheelMotorConfig(), np.zeros((2, 2)))


def replace_period(period_s: float) -> WheelMotorConfig:
    return WheelMotorConfig(current_bandwidth_rad_s=None, no_load_speed_rad_s=None, bearing_friction_nm=0.0,
                            feedback_period_s=period_s)
