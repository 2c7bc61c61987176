"""Eq. 4.2–4.5 on synthetic signals: both the FFT variant and the known-frequency fit recover I and C from a
noisy sinusoidal excitation; the legs' momentum term and a stiffness across two frequencies are handled."""

from __future__ import annotations

import numpy as np
import pytest

from quadcal.calibration.inertia_fit import METHODS, Segment, fit_axis, inertia_interval95
from quadcal.calibration.sinusoid import dominant_sinusoid, sinusoid_at

I_TRUE, C_TRUE = 0.43, 0.8


def _segment(rng, freq_hz, cycles=6.0, rate_hz=200.0, noise=0.02, other=None, stiffness=0.0):
    t = np.arange(0.0, cycles / freq_hz, 1.0 / rate_hz) + 3.0
    w = 2 * np.pi * freq_hz
    omega = 0.5 * np.sin(w * t + 0.4)
    omega_dot = 0.5 * w * np.cos(w * t + 0.4)
    theta = -0.5 / w * np.cos(w * t + 0.4)
    torque = I_TRUE * omega_dot + C_TRUE * omega + stiffness * theta + 0.3
    momentum = None
    if other is not None:  # L_other = other·sin(…): its rate adds to the torque the body feels
        momentum = other * np.sin(w * t - 1.0)
        torque = torque + other * w * np.cos(w * t - 1.0)
    scale = np.abs(torque - torque.mean()).max()
    return Segment(t, omega + noise * 0.5 * rng.standard_normal(t.size),
                   torque + noise * scale * rng.standard_normal(t.size), freq_hz, momentum)


def test_sinusoid_extraction_fft_and_least_squares():
    t = np.arange(0, 3.0, 0.005)
    x = 0.7 * np.sin(2 * np.pi * 2.0 * t - 0.9) + 0.1
    for s in (dominant_sinusoid(t, x), sinusoid_at(t, x, 2.0)):
        assert s.freq_hz == pytest.approx(2.0, rel=1e-3)
        assert s.amplitude == pytest.approx(0.7, rel=1e-3)
        assert s.phase_rad == pytest.approx(-0.9, abs=2e-3)
        assert s.offset == pytest.approx(0.1, abs=1e-3)
        assert np.allclose(s.derivative(t[:5]), 0.7 * 4 * np.pi * np.cos(4 * np.pi * t[:5] - 0.9), rtol=1e-2)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("freq_hz", [1.0, 4.0])
def test_recovers_inertia_and_damping_with_noise(method, freq_hz):
    rng = np.random.default_rng(1)
    fit = fit_axis([_segment(rng, freq_hz)], method)
    assert fit.inertia_kgm2 == pytest.approx(I_TRUE, rel=0.02)
    assert fit.damping_nms_per_rad == pytest.approx(C_TRUE, rel=0.05)
    assert fit.stiffness_nm_per_rad is None
    assert fit.r2 > 0.99


@pytest.mark.parametrize("method", METHODS)
def test_other_momentum_rate_is_removed(method):
    rng = np.random.default_rng(2)
    fit = fit_axis([_segment(rng, 2.0, other=0.05)], method)
    assert fit.inertia_kgm2 == pytest.approx(I_TRUE, rel=0.02)
    assert fit.damping_nms_per_rad == pytest.approx(C_TRUE, rel=0.05)


def test_two_frequencies_separate_stiffness_from_inertia():
    rng = np.random.default_rng(3)
    segments = [_segment(rng, 1.5, stiffness=5.0), _segment(rng, 3.0, stiffness=5.0)]
    fit = fit_axis(segments, "time_domain")
    assert fit.inertia_kgm2 == pytest.approx(I_TRUE, rel=0.03)
    assert fit.stiffness_nm_per_rad == pytest.approx(5.0, rel=0.05)
    assert fit.freqs_hz == (1.5, 3.0)


def test_bootstrap_interval_covers_and_matches_the_least_squares_interval():
    """White torque noise: the period bootstrap's 95 % interval must hold the true I in most of 20 noisy runs and
    be about as wide as ordinary least squares' analytic one (2 · 1.96 · σ / √Σ ω̇_c² for the ω̇ column after the
    other columns are projected out, σ the known torque noise): 0.6 to 1.6 times."""
    rng = np.random.default_rng(11)
    hits, ratios = 0, []
    for _ in range(20):
        seg = _segment(rng, 4.0, cycles=8.0, noise=0.05)
        interval = inertia_interval95([seg], rng)
        lo, hi = interval.low, interval.high
        hits += lo <= I_TRUE <= hi
        w = 2 * np.pi * 4.0
        t = seg.t_s
        torque_scale = np.abs(I_TRUE * 0.5 * w * np.cos(w * t + 0.4) + C_TRUE * 0.5 * np.sin(w * t + 0.4)).max()
        sigma = 0.05 * torque_scale
        omega_dot = 0.5 * w * np.cos(w * t + 0.4)  # orthogonal to the ω and constant columns over whole periods
        ratios.append((hi - lo) / (2 * 1.96 * sigma / np.sqrt(omega_dot @ omega_dot)))
    assert hits >= 17
    assert 0.6 <= np.median(ratios) <= 1.6


def test_model_part_of_the_interval_is_the_spread_of_the_refits():
    """The fit is linear in the torque, so a belief that scales the whole torque by (1 + ε_d) refits I·(1 + ε_d)
    exactly: the model half-width is 1.96 · I · std(ε), and the two halves add in quadrature."""
    rng = np.random.default_rng(5)
    seg = _segment(rng, 4.0, cycles=8.0, noise=0.01)
    eps = np.array([-0.04, -0.01, 0.0, 0.02, 0.05])
    interval = inertia_interval95([seg], np.random.default_rng(6), [[seg.torque_nm * (1 + e)] for e in eps])
    centre = fit_axis([seg], "time_domain").inertia_kgm2
    assert interval.model_half == pytest.approx(1.96 * centre * np.std(eps, ddof=1), rel=1e-9)
    noise_only = inertia_interval95([seg], np.random.default_rng(6))
    assert noise_only.model_half == 0.0 and interval.noise_half == pytest.approx(noise_only.noise_half, rel=1e-12)
    assert interval.high - centre == pytest.approx(np.hypot(interval.noise_half, interval.model_half), rel=1e-12)
    assert centre - interval.low == pytest.approx(interval.high - centre, rel=1e-12)
