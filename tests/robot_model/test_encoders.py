"""EncoderModel: the grids are exact, the noise and the torque-constant error have the configured size, and the
zero model passes its inputs through bit for bit."""

from dataclasses import replace

import numpy as np
import pytest

from quadcal.robot_model.config import EncoderConfig, RobotModelConfig
from quadcal.robot_model.encoders import EncoderModel

NOISELESS = EncoderConfig(velocity_noise_std_rad_s=0.0, torque_noise_std_nm=0.0)


def _model(cfg: EncoderConfig, error: np.ndarray | None = None, seed: int = 0) -> EncoderModel:
    return EncoderModel(cfg, np.zeros(12) if error is None else error, np.random.default_rng(seed))


def test_zero_model_returns_inputs_bit_for_bit():
    rng = np.random.default_rng(7)
    model = EncoderModel(RobotModelConfig.zero().encoders, np.zeros(12), rng)
    state = rng.bit_generator.state
    inputs = np.random.default_rng(8)
    special = np.array([-0.0, 0.0, 5e-324, -1e300, np.inf, np.nan])
    for _ in range(3):
        q, dq, tau = (np.concatenate([special, inputs.normal(size=6) * 10]) for _ in range(3))
        q_out, dq_out, tau_out = model.measure(q, dq, tau)
        for got, want in ((q_out, q), (dq_out, dq), (tau_out, tau)):
            assert got.tobytes() == want.tobytes()  # bit for bit: −0.0 stays −0.0, NaN stays NaN
            assert got is not want
    assert rng.bit_generator.state == state  # nothing drawn


def test_outputs_lie_on_the_grids_within_half_a_quantum():
    cfg = replace(NOISELESS, position_quantum_rad=4.2e-5, velocity_quantum_rad_s=8.6e-4, torque_quantum_nm=0.036)
    model = _model(cfg)
    rng = np.random.default_rng(1)
    err = {"q": [], "dq": [], "tau": []}
    for _ in range(500):
        q, dq, tau = rng.uniform(-3, 3, 12), rng.uniform(-20, 20, 12), rng.uniform(-33.5, 33.5, 12)
        for name, got, true, h in zip(err, model.measure(q, dq, tau), (q, dq, tau), (4.2e-5, 8.6e-4, 0.036)):
            steps = got / h
            assert np.all(np.abs(steps - np.round(steps)) < 1e-9)
            err[name].append(np.abs(got - true) / h)
    for name, e in err.items():
        e = np.concatenate(e)
        assert e.max() <= 0.5 + 1e-9, name
        assert e.max() > 0.49, name  # the nearest point of a grid of step h, not a finer one


def test_rounds_to_the_nearest_multiple():
    model = _model(replace(NOISELESS, position_quantum_rad=0.1, velocity_quantum_rad_s=0.25, torque_quantum_nm=2.0))
    x = np.array([0.26, 0.24, -0.26, 0.04, -0.04, 1.0, 0.13, -0.13, 0.38, 3.1, -2.9, 7.0])
    q, dq, tau = model.measure(x, x, 10 * x)
    np.testing.assert_allclose(q, [0.3, 0.2, -0.3, 0.0, 0.0, 1.0, 0.1, -0.1, 0.4, 3.1, -2.9, 7.0], atol=1e-15)
    np.testing.assert_allclose(dq, [0.25, 0.25, -0.25, 0.0, 0.0, 1.0, 0.25, -0.25, 0.5, 3.0, -3.0, 7.0], atol=1e-15)
    np.testing.assert_allclose(tau, [2.0, 2.0, -2.0, 0.0, 0.0, 10.0, 2.0, -2.0, 4.0, 32.0, -28.0, 70.0], atol=1e-15)


def test_velocity_noise_has_the_configured_sigma_and_no_bias():
    sigma = 0.02
    model = _model(replace(EncoderConfig(), velocity_noise_std_rad_s=sigma, torque_noise_std_nm=0.0), seed=3)
    dq_true = np.linspace(-5, 5, 12)
    dq = np.array([model.measure(np.zeros(12), dq_true, np.zeros(12))[1] for _ in range(4000)])
    dev = dq - dq_true
    n = dev.size  # 48 000: the sample σ has a standard error of σ/√(2n) ≈ 0.3 %, so 2 % is ~6 standard errors
    assert dev.std() == pytest.approx(sigma, rel=0.02)
    assert abs(dev.mean()) < 5 * sigma / np.sqrt(n)
    steps = dq / 8.6e-4
    assert np.all(np.abs(steps - np.round(steps)) < 1e-9)


def test_tau_est_reads_the_torque_constant_error_and_noise():
    error = np.linspace(-0.05, 0.05, 12)
    sigma = 0.05
    model = _model(replace(EncoderConfig(), velocity_noise_std_rad_s=0.0, torque_noise_std_nm=sigma), error, seed=4)
    sweep = np.linspace(-30, 30, 3001)
    tau_est = np.array([model.measure(np.zeros(12), np.zeros(12), np.full(12, t))[2] for t in sweep])
    design = np.column_stack([sweep, np.ones_like(sweep)])
    (slope, intercept), *_ = np.linalg.lstsq(design, tau_est, rcond=None)
    # slope standard error: √(σ² + h²/12)/(√n·std(τ)) ≈ 5.5e-5
    np.testing.assert_allclose(slope, 1 + error, atol=5e-4)
    np.testing.assert_allclose(intercept, 0.0, atol=0.01)
    residual = tau_est - np.outer(sweep, 1 + error)
    # noise then the 0.036 grid: variance σ² + h²/12
    assert residual.std() == pytest.approx(np.sqrt(sigma ** 2 + 0.036 ** 2 / 12), rel=0.02)


def test_torque_constant_error_by_hand():
    model = _model(EncoderConfig(0.0, 0.0, 0.0, 0.0, 0.0), np.array([0.05, -0.1] + [0.0] * 10))
    tau = np.array([10.0, 10.0, -3.0] + [0.0] * 9)
    np.testing.assert_allclose(model.measure(np.zeros(12), np.zeros(12), tau)[2][:3], [10.5, 9.0, -3.0],
                               rtol=1e-15)


def test_same_seed_same_readings():
    a, b, c = _model(EncoderConfig(), seed=5), _model(EncoderConfig(), seed=5), _model(EncoderConfig(), seed=6)
    x = np.linspace(-1, 1, 12)
    ra, rb, rc = a.measure(x, x, x), b.measure(x, x, x), c.measure(x, x, x)
    assert all(np.array_equal(u, v) for u, v in zip(ra, rb))
    assert not np.array_equal(ra[1], rc[1])


def test_wrong_error_shape_is_refused():
    with pytest.raises(ValueError, match=r"torque_constant_error: expected shape \(12,\)"):
        EncoderModel(EncoderConfig(), np.zeros(4), np.random.default_rng(0))
