"""FootSensorModel: the affine raw map is recovered by a fit, readings are whole numbers that saturate and stay in
int16, the drift is a random walk whose variance grows as σ² t, and the zero model is round(F)."""

from dataclasses import replace

import numpy as np
import pytest

from quadcal.robot_model.config import FootSensorConfig, RobotModelConfig
from quadcal.robot_model.foot_sensors import FootSensorModel

QUIET = FootSensorConfig(drift_walk_raw_per_sqrt_s=0.0, noise_std_raw=0.0)
SCALE = np.array([4.0, 5.0, 6.0, 4.5])
OFFSET = np.array([-1.0, -8.3, -15.0, -22.0])


def _model(cfg: FootSensorConfig, scale=SCALE, offset=OFFSET, seed: int = 0) -> FootSensorModel:
    return FootSensorModel(cfg, np.asarray(scale, float), np.asarray(offset, float), np.random.default_rng(seed))


def test_affine_map_recovered_by_least_squares_with_noise():
    sigma = 2.0
    model = _model(replace(FootSensorConfig(), drift_walk_raw_per_sqrt_s=0.0, noise_std_raw=sigma), seed=1)
    sweep = np.linspace(0.0, 200.0, 2001)  # 6 raw/N · 200 N = 1200 raw, below the 1500 saturation
    raw = np.array([model.measure(np.full(4, f), 0.001) for f in sweep])
    assert np.array_equal(raw, np.round(raw))
    design = np.column_stack([sweep, np.ones_like(sweep)])
    (scale, offset), *_ = np.linalg.lstsq(design, raw, rcond=None)
    # standard errors with σ_eff = √(σ² + 1/12) ≈ 2.0: scale 7.8e-4 raw/N, offset 0.09 raw
    np.testing.assert_allclose(scale, SCALE, atol=5e-3)
    np.testing.assert_allclose(offset, OFFSET, atol=0.5)
    residual = raw - (np.outer(sweep, SCALE) + OFFSET)
    assert residual.std() == pytest.approx(np.sqrt(sigma ** 2 + 1 / 12), rel=0.03)


def test_readings_by_hand():
    model = _model(QUIET, scale=[5.0, 5.0, 1.0, 1.0], offset=[-10.4, -10.4, 0.0, 0.0])
    raw = model.measure(np.array([20.0, -3.0, 2.5, 3.5]), 0.001)
    # 100 − 10.4 = 89.6 → 90; −15 − 10.4 = −25.4 → −25; halves round to even
    assert raw.dtype == np.float64
    assert raw.tolist() == [90.0, -25.0, 2.0, 4.0]


def test_saturation_and_int16_limits():
    model = _model(replace(QUIET, saturation_raw=1500.7), scale=np.ones(4), offset=np.zeros(4))
    assert model.measure(np.array([1e4, -1e4, 1500.4, -1499.6]), 0.001).tolist() == [1500.0, -1500.0, 1500.0, -1500.0]
    wide = _model(replace(QUIET, saturation_raw=1e6), scale=np.ones(4), offset=np.zeros(4))
    assert wide.measure(np.array([1e5, -1e5, 32767.4, -32768.4]), 0.001).tolist() == [32767.0, -32768.0, 32767.0,
                                                                                     -32768.0]


def test_drift_is_a_random_walk_with_variance_proportional_to_time():
    walk = 1000.0  # raw/√s, large beside the reading's 1/12 raw² rounding variance
    model = _model(replace(FootSensorConfig(), drift_walk_raw_per_sqrt_s=walk, noise_std_raw=0.0,
                           saturation_raw=32767.0), scale=np.ones(4), offset=np.zeros(4), seed=2)
    dts = np.tile([0.001, 0.003], 25)  # uneven steps: the variance follows elapsed time, not the call count
    runs = []
    for _ in range(2000):
        model.reset()
        runs.append([model.measure(np.zeros(4), dt) for dt in dts])
    drift = np.array(runs).transpose(0, 2, 1).reshape(-1, dts.size)  # (8000 walks, 50 readings)
    t = np.cumsum(dts)
    for k in (0, 9, 49):
        # 8000 walks: the sample variance's standard error is √(2/8000) ≈ 1.6 %
        assert drift[:, k].var() == pytest.approx(walk ** 2 * t[k], rel=0.07), k
    increments = np.diff(drift, axis=1) / (walk * np.sqrt(dts[1:]))
    assert increments.var() == pytest.approx(1.0, rel=0.02)  # 392 000 increments: standard error 0.2 %
    assert abs(np.corrcoef(increments[:, :-1].ravel(), increments[:, 1:].ravel())[0, 1]) < 0.01


def test_reset_returns_the_drift_to_zero():
    model = _model(replace(QUIET, drift_walk_raw_per_sqrt_s=50.0), seed=3)
    for _ in range(100):
        model.measure(np.zeros(4), 0.01)
    assert np.abs(model.measure(np.zeros(4), 1e-12) - np.round(OFFSET)).max() > 5  # it had walked off
    model.reset()
    np.testing.assert_array_equal(model.measure(np.zeros(4), 1e-12), np.round(OFFSET))  # a 5e-5 raw step


def test_zero_model_is_rounded_force():
    rng = np.random.default_rng(4)
    model = FootSensorModel(RobotModelConfig.zero().foot_sensors, np.ones(4), np.zeros(4), rng)
    state = rng.bit_generator.state
    forces = np.array([[-0.0, 0.4, -0.4, 2.5], [120.6, -3.5, 1e6, -1e6]])
    want = [[0.0, 0.0, 0.0, 2.0], [121.0, -4.0, 32767.0, -32767.0]]
    for f, w in zip(forces, want):
        raw = model.measure(f, 0.001)
        assert raw.tolist() == w
        assert not np.signbit(raw[raw == 0]).any()  # no −0.0: an int16 has none
    assert rng.bit_generator.state == state  # nothing drawn


def test_wrong_shapes_are_refused():
    with pytest.raises(ValueError, match=r"offset_raw: expected shape \(4,\)"):
        FootSensorModel(FootSensorConfig(), np.ones(4), np.zeros(3), np.random.default_rng(0))
