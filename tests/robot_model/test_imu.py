"""The IMU model against statistics of its configuration and hand-derived attitude trajectories.

References: sample statistics with windows sized from their standard errors; Rodrigues' formula for a constant
rotation; closed forms of the filter's tilt recursion (derived in each test). The true quaternion handed to a
non-ideal model is NaN, so any use of truth would show."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from quadcal.constants import GRAVITY_M_S2
from quadcal.robot_model.config import ImuConfig, RobotModelConfig
from quadcal.robot_model.imu import ImuModel
from quadcal.rotations import quat_wxyz_to_matrix, rpy_to_quat_wxyz

DT_S = 1e-3
LEVEL = np.array([1.0, 0.0, 0.0, 0.0])
STILL_ACC = np.array([0.0, 0.0, GRAVITY_M_S2])
FREE_FALL_ACC = np.zeros(3)
NO_RATE = np.zeros(3)
UNKNOWN_TRUTH = np.full(4, np.nan)
# no noise, no walk; gain and window as each test sets them
NOISELESS = replace(RobotModelConfig.zero().imu, filter_gain_per_s=2.0, filter_acc_window_m_s2=1.0)


def _model(cfg: ImuConfig, gyro_bias=(0.0, 0.0, 0.0), acc_bias=(0.0, 0.0, 0.0), seed: int = 0,
           start=LEVEL) -> ImuModel:
    imu = ImuModel(cfg, np.array(gyro_bias, float), np.array(acc_bias, float), np.random.default_rng(seed))
    imu.reset(np.asarray(start, float))
    return imu


def _up_in_base(roll: float, pitch: float) -> np.ndarray:
    """Rᵀ e_z of R = R_z(ψ) R_y(ϑ) R_x(φ), by hand: (−sin ϑ, cos ϑ sin φ, cos ϑ cos φ), whatever the yaw."""
    return np.array([-math.sin(pitch), math.cos(pitch) * math.sin(roll), math.cos(pitch) * math.cos(roll)])


def _tilt_rad(quat_wxyz: np.ndarray, true_up_in_base: np.ndarray = STILL_ACC / GRAVITY_M_S2) -> float:
    """Angle between the estimate's up direction and the true one, both in base coordinates."""
    up_in_base = quat_wxyz_to_matrix(quat_wxyz)[2]  # Rᵀ e_z
    return math.atan2(np.linalg.norm(np.cross(up_in_base, true_up_in_base)), up_in_base @ true_up_in_base)


@pytest.mark.parametrize("gyro_std, acc_std", [(0.01, 0.1), (0.05, 0.9)])
def test_still_imu_noise_std_matches_the_config(gyro_std: float, acc_std: float) -> None:
    # sample std of N normals has relative standard error 1/√(2N) = 1.6 % at N = 2000: the 10 % target is 6 SE.
    # The default bias walk adds variance ~w²T/6 over T = 2 s: below 0.02 % of σ² for both sensors.
    cfg = replace(ImuConfig(), gyro_noise_std_rad_s=gyro_std, acc_noise_std_m_s2=acc_std)
    imu = _model(cfg, gyro_bias=(0.004, -0.003, 0.002), acc_bias=(0.05, -0.04, 0.03))
    readings = [imu.measure(NO_RATE, STILL_ACC, DT_S, UNKNOWN_TRUTH) for _ in range(2000)]
    gyro = np.array([r[1] for r in readings])
    acc = np.array([r[2] for r in readings])
    for axis in range(3):
        assert gyro[:, axis].std(ddof=1) == pytest.approx(gyro_std, rel=0.10)
        assert acc[:, axis].std(ddof=1) == pytest.approx(acc_std, rel=0.10)


def test_bias_walk_starts_at_the_drawn_bias_and_its_variance_grows_linearly() -> None:
    # noiseless readings in free fall are true + bias exactly. After each reset the bias restarts at the drawn
    # value; reading k carries b_0 + k walk increments, variance w²·k·dt. 2000 resets × 3 axes = 6000 samples per
    # sensor: the sample variance's relative standard error is √(2/6000) = 1.8 %, the 10 % window is 5.5 SE.
    gyro_walk, acc_walk = 2e-4, 4e-4
    cfg = replace(RobotModelConfig.zero().imu, gyro_bias_walk_rad_s_per_sqrt_s=gyro_walk,
                  acc_bias_walk_m_s2_per_sqrt_s=acc_walk)
    gyro_bias, acc_bias = np.array([0.004, -0.003, 0.002]), np.array([0.05, -0.04, 0.03])
    imu = _model(cfg, gyro_bias, acc_bias)
    steps = (10, 50, 100)
    gyro_after = {k: [] for k in steps}
    acc_after = {k: [] for k in steps}
    for _ in range(2000):
        imu.reset(LEVEL)
        for k in range(max(steps) + 1):
            _, gyro, acc = imu.measure(NO_RATE, FREE_FALL_ACC, DT_S, UNKNOWN_TRUTH)
            if k == 0:
                assert np.array_equal(gyro, gyro_bias) and np.array_equal(acc, acc_bias)
            elif k in gyro_after:
                gyro_after[k].append(gyro - gyro_bias)
                acc_after[k].append(acc - acc_bias)
    for k in steps:
        # mean square about the known zero mean of the walk
        assert np.mean(np.square(gyro_after[k])) == pytest.approx(gyro_walk**2 * k * DT_S, rel=0.10)
        assert np.mean(np.square(acc_after[k])) == pytest.approx(acc_walk**2 * k * DT_S, rel=0.10)


def test_constant_rate_integrates_to_the_closed_form_rotation() -> None:
    # free fall: the accelerometer reads 0, so the filter runs on the gyro alone. Body rate ω constant:
    # R(t) = R0 · exp([ω]× t), by Rodrigues R0 (I + sin θ K + (1 − cos θ) K²), θ = |ω| t, K = [ω/|ω|]×.
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    rate_rad_s = 0.9
    r0 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # 90° about x
    k_mat = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    imu = _model(NOISELESS, start=[math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0])
    for n in range(1, 2001):
        quat, _, _ = imu.measure(rate_rad_s * axis, FREE_FALL_ACC, DT_S, UNKNOWN_TRUTH)
        if n % 500 == 0:
            theta = rate_rad_s * n * DT_S
            expected = r0 @ (np.eye(3) + math.sin(theta) * k_mat + (1 - math.cos(theta)) * k_mat @ k_mat)
            np.testing.assert_allclose(quat_wxyz_to_matrix(quat), expected, rtol=0, atol=1e-11)
            assert np.linalg.norm(quat) == pytest.approx(1.0, abs=1e-15)


def test_yaw_drifts_by_gyro_bias_times_time_and_is_never_corrected() -> None:
    # still and level: the accelerometer's up is exactly the estimate's up, so the tilt correction is nil and the
    # estimate is a pure yaw ψ(t) = b_z t: q = (cos(ψ/2), 0, 0, sin(ψ/2)).
    bias_z = 0.01
    imu = _model(NOISELESS, gyro_bias=(0.0, 0.0, bias_z))
    for n in range(1, 5001):
        quat, _, _ = imu.measure(NO_RATE, STILL_ACC, DT_S, UNKNOWN_TRUTH)
        yaw = bias_z * n * DT_S
        np.testing.assert_allclose(quat, [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)], rtol=0, atol=1e-13)


def test_roll_bias_tilts_the_estimate_in_free_fall_and_is_held_on_the_ground() -> None:
    # bias b on x of a level, still body: every step first rolls the estimate by b·dt (gyro), then, only when
    # |acc| is near g, removes the fraction f = 1 − exp(−gain·dt) of the tilt, about the same axis. Free fall:
    # α_n = b n dt. On the ground: α_{n+1} = (1 − f)(α_n + b dt), α_n = α*(1 − (1 − f)^n), α* = (1 − f) b dt / f.
    bias_x, gain = 0.02, NOISELESS.filter_gain_per_s
    falling = _model(NOISELESS, gyro_bias=(bias_x, 0.0, 0.0))
    standing = _model(NOISELESS, gyro_bias=(bias_x, 0.0, 0.0))
    f = 1.0 - math.exp(-gain * DT_S)
    held = (1.0 - f) * bias_x * DT_S / f
    for n in range(1, 3001):
        quat_falling, _, _ = falling.measure(NO_RATE, FREE_FALL_ACC, DT_S, UNKNOWN_TRUTH)
        quat_standing, _, _ = standing.measure(NO_RATE, STILL_ACC, DT_S, UNKNOWN_TRUTH)
        assert _tilt_rad(quat_falling) == pytest.approx(bias_x * n * DT_S, rel=1e-9)
        assert _tilt_rad(quat_standing) == pytest.approx(held * (1.0 - (1.0 - f) ** n), rel=1e-9)


@pytest.mark.parametrize("gain_per_s, true_roll, true_pitch", [(2.0, 0.0, 0.0), (20.0, 0.0, 0.0), (5.0, 0.1, 0.25)])
def test_tilt_error_decays_at_the_filter_gain_while_acc_is_near_g(gain_per_s: float, true_roll: float,
                                                                   true_pitch: float) -> None:
    # still body at (true_roll, true_pitch): the accelerometer reads g·(true up in base). The filter resets at
    # roll 0.3, pitch −0.2 (any yaw): α0 = ∠(true up, estimated up), and each step removes the fraction
    # 1 − exp(−gain·dt) of the tilt about one fixed axis: α(t) = α0 exp(−gain·t).
    roll, pitch = 0.3, -0.2
    true_up = _up_in_base(true_roll, true_pitch)
    alpha0 = math.acos(float(_up_in_base(roll, pitch) @ true_up))
    cfg = replace(NOISELESS, filter_gain_per_s=gain_per_s)
    imu = _model(cfg, start=rpy_to_quat_wxyz(roll, pitch, 0.5))
    for n in range(1, 1001):
        quat, _, _ = imu.measure(NO_RATE, GRAVITY_M_S2 * true_up, DT_S, UNKNOWN_TRUTH)
        assert _tilt_rad(quat, true_up) == pytest.approx(alpha0 * math.exp(-gain_per_s * n * DT_S), rel=1e-9)


def test_no_tilt_correction_outside_the_acc_window() -> None:
    # |acc| = g + 1.5 with a window of 1: the accelerometer is not trusted and the tilt stays at its start.
    roll = 0.3
    imu = _model(NOISELESS, start=rpy_to_quat_wxyz(roll, 0.0, 0.0))
    for _ in range(500):
        quat, _, _ = imu.measure(NO_RATE, np.array([0.0, 0.0, GRAVITY_M_S2 + 1.5]), DT_S, UNKNOWN_TRUTH)
    assert _tilt_rad(quat) == pytest.approx(roll, rel=1e-12)


def test_zero_model_passes_the_truth_through_exactly() -> None:
    inputs = np.random.default_rng(3)
    imu = _model(RobotModelConfig.zero().imu)
    for _ in range(50):
        quat_true = inputs.normal(size=4)
        quat_true /= np.linalg.norm(quat_true)
        gyro_true, acc_true = inputs.normal(size=3), inputs.normal(scale=10.0, size=3)
        quat, gyro, acc = imu.measure(gyro_true, acc_true, DT_S, quat_true)
        assert np.array_equal(quat, quat_true) and np.array_equal(gyro, gyro_true) and np.array_equal(acc, acc_true)
        assert quat is not quat_true and gyro is not gyro_true and acc is not acc_true


def test_zero_config_with_a_drawn_bias_is_not_ideal() -> None:
    # a bias alone makes the model real: readings carry it and the quaternion comes from the filter
    # (here gain 0: pure gyro integration about z, ψ = b t), never from the truth.
    bias_z = 0.1
    imu = _model(RobotModelConfig.zero().imu, gyro_bias=(0.0, 0.0, bias_z))
    for n in range(1, 11):
        quat, gyro, acc = imu.measure(NO_RATE, STILL_ACC, DT_S, UNKNOWN_TRUTH)
    assert np.array_equal(gyro, [0.0, 0.0, bias_z]) and np.array_equal(acc, STILL_ACC)
    yaw = bias_z * 10 * DT_S
    np.testing.assert_allclose(quat, [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)], rtol=0, atol=1e-15)


def test_readings_are_determined_by_the_seed() -> None:
    def run(seed: int) -> np.ndarray:
        imu = _model(ImuConfig(), gyro_bias=(0.004, -0.003, 0.002), acc_bias=(0.05, -0.04, 0.03), seed=seed)
        return np.array([np.concatenate(imu.measure(NO_RATE, STILL_ACC, DT_S, UNKNOWN_TRUTH)) for _ in range(600)])

    assert np.array_equal(run(11), run(11))
    assert not np.array_equal(run(11), run(12))


def test_bias_of_the_wrong_shape_is_refused() -> None:
    with pytest.raises(ValueError, match="gyro_bias_rad_s and acc_bias_m_s2"):
        ImuModel(ImuConfig(), np.zeros(2), np.zeros(3), np.random.default_rng(0))
