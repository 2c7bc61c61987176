"""The identification estimators on generated signals whose parameters are known; each generator is written here,
independently of the estimator it checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadcal.identification.current_loop import StepEvent, fit_current_loop
from quadcal.identification.allan import dof_white, fit_noise_terms, overlapping_allan_variance
from quadcal.identification.estimate import Estimate, with_systematic
from quadcal.identification.friction import fit_coulomb_viscous, fit_spin_down, jackknife_least_squares, least_squares
from quadcal.identification.momentum import held_mean, local_state
from quadcal.identification.readings import difference_noise_std, drift_rate, reading_quantum, start_bias
from quadcal.identification.timing import cross_correlation_delay_s, fit_first_order_step, quadratic_onset_s

DT_S = 0.001


def _imu_like(seed: int, n: int, sigma: float, walk: float, bias0: float = 0.0) -> np.ndarray:
    """Rate samples b_k + σ e_k with b_0 = bias0 and b_{k+1} = b_k + K √dt ν_k (the IMU model's recurrence)."""
    rng = np.random.default_rng(seed)
    steps = walk * np.sqrt(DT_S) * rng.standard_normal(n)
    bias = bias0 + np.concatenate(([0.0], np.cumsum(steps[:-1])))
    return bias + sigma * rng.standard_normal(n)


def test_allan_variance_matches_cluster_means_by_hand() -> None:
    """σ²(τ) = ½ mean over overlapping clusters of (ȳ_{j+m} − ȳ_j)², ȳ_j the mean of y_j … y_{j+m−1}."""
    y = np.random.default_rng(1).standard_normal(200)
    curve = overlapping_allan_variance(y, 0.01, np.array([1, 3, 7]))
    for m, avar in zip((1, 3, 7), curve.avar):
        means = np.array([y[j:j + m].mean() for j in range(200 - m + 1)])
        diffs = [(means[j + m] - means[j]) ** 2 for j in range(200 - 2 * m + 1)]
        assert avar == pytest.approx(0.5 * np.mean(diffs), rel=1e-10)


def test_white_noise_allan_deviation_falls_as_one_over_root_tau() -> None:
    """White noise σ per sample: σ²(τ) = σ² τ₀/τ, within the chi-square spread of each point (4σ of its dof)."""
    sigma = 0.02
    curve = overlapping_allan_variance(_imu_like(2, 100_000, sigma, 0.0), DT_S)
    expected = sigma ** 2 * DT_S / curve.tau_s
    spread = 4.0 * np.sqrt(2.0 / dof_white(curve.n, curve.m))
    assert np.all(np.abs(curve.avar / expected - 1.0) < spread)


def test_noise_density_and_walk_recovered_with_intervals() -> None:
    """N = σ√τ₀ within 2 % and K within 30 % on one record; N's interval covers the truth in ≥ 90 % of records."""
    sigma, walk = 0.01, 2e-4
    density = sigma * np.sqrt(DT_S)
    terms = fit_noise_terms(overlapping_allan_variance(_imu_like(3, 120_000, sigma, walk), DT_S))
    assert terms.white_density.value == pytest.approx(density, rel=0.02)
    assert terms.bias_walk.value == pytest.approx(walk, rel=0.3)
    covered_n, walks = 0, []
    for seed in range(100, 160):
        t = fit_noise_terms(overlapping_allan_variance(_imu_like(seed, 40_000, sigma, walk), DT_S))
        covered_n += t.white_density.contains(density)
        walks.append(t.bias_walk.value)
    assert covered_n / 60 >= 0.9
    assert np.median(walks) == pytest.approx(walk, rel=0.15)


def test_start_bias_and_drift_within_their_intervals() -> None:
    """The bias at the start and the integrated drift rate recover b_0 inside their 95 % intervals in ≥ 90 %."""
    sigma, walk, bias0 = 0.01, 2e-4, 0.004
    density = sigma * np.sqrt(DT_S)
    hits_bias = hits_drift = 0
    for seed in range(40):
        y = _imu_like(seed, 30_000, sigma, walk, bias0)
        hits_bias += start_bias(y, DT_S, density, walk).contains(bias0)
        angle = np.concatenate(([0.0], np.cumsum(y) * DT_S))
        hits_drift += drift_rate(angle, DT_S, density, walk).contains(bias0)
    assert hits_bias / 40 >= 0.9 and hits_drift / 40 >= 0.9


def test_difference_noise_on_a_slow_trend_with_quantization() -> None:
    """σ of white noise on a slow sine, read on a grid h < σ: within 2 %, and the grid step found exactly."""
    rng = np.random.default_rng(5)
    t = np.arange(50_000) * DT_S
    h, sigma = 0.036, 0.05
    x = h * np.rint((0.3 * np.sin(0.5 * t) + sigma * rng.standard_normal(t.size)) / h)
    q = reading_quantum(x)
    assert q is not None and q == pytest.approx(h, rel=1e-9)
    est = difference_noise_std(x, q)
    assert est.value == pytest.approx(sigma, rel=0.02)
    assert est.contains(sigma)
    assert reading_quantum(np.full(10, 0.25)) is None


def test_coulomb_viscous_fit_on_plateaus() -> None:
    """τ = 0.2 sign v + 0.01 v + 0.3 with 5 mN·m noise on 16 plateaus: all three inside their intervals, close."""
    rng = np.random.default_rng(6)
    v = np.concatenate((np.linspace(0.2, 3.0, 8), -np.linspace(0.2, 3.0, 8)))
    tau = 0.2 * np.sign(v) + 0.01 * v + 0.3 + 0.005 * rng.standard_normal(v.size)
    fit = fit_coulomb_viscous(v, tau)
    assert fit.coulomb_nm.contains(0.2) and fit.viscous_nm_s_per_rad.contains(0.01) and fit.offset_nm.contains(0.3)
    assert fit.coulomb_nm.value == pytest.approx(0.2, rel=0.03)
    with pytest.raises(ValueError, match="each way"):
        fit_coulomb_viscous(np.abs(v), tau)


def test_spin_down_on_an_integrated_coast() -> None:
    """I ω̇ = −f − b ω integrated finely from 30 rad/s to near rest, read at 10 ms with noise: f and b within
    5 %, f inside its interval in ≥ 90 % of noise draws."""
    inertia, f, b = 2e-3, 0.005, 1e-4
    dt = 1e-4
    omega, t, w = [], [], 30.0
    for k in range(int(9.0 / dt)):
        if k % 100 == 0:
            t.append(k * dt)
            omega.append(w)
        w += dt * (-f - b * w) / inertia
    covered = 0
    for seed in range(20):
        noisy = np.array(omega) + 0.01 * np.random.default_rng(seed).standard_normal(len(omega))
        fit = fit_spin_down(np.array(t), noisy, inertia, 0.2)
        assert fit.coulomb_nm.value == pytest.approx(f, rel=0.05)
        assert fit.viscous_nm_s_per_rad.value == pytest.approx(b, rel=0.05)
        covered += fit.coulomb_nm.contains(f)
    assert covered >= 18


def test_cross_correlation_delay_between_samples() -> None:
    """A smooth random signal delayed by 2.4 samples (exact band-limited shift): recovered within 0.1 sample."""
    rng = np.random.default_rng(8)
    n = 4096
    spectrum = np.fft.rfft(rng.standard_normal(n))
    freq = np.fft.rfftfreq(n)
    spectrum[freq > 0.1] = 0.0
    u = np.fft.irfft(spectrum, n)
    y = np.fft.irfft(spectrum * np.exp(-2j * np.pi * freq * 2.4), n)
    assert cross_correlation_delay_s(u, y, DT_S, 20) == pytest.approx(2.4 * DT_S, abs=0.1 * DT_S)


def test_quadratic_onset_finer_than_a_sample() -> None:
    """y = y₀ + ½ a (t − 3.3 ms)² after the onset, a = 72 rad/s², quantized to 4.2e-5 rad (the A1 encoder):
    the onset from the 1 kHz samples of the first 6 ms within 0.25 ms (half the issue's 0.5 ms latency target;
    exact without the quantization)."""
    t = np.arange(4, 10) * DT_S
    y = 0.2 + 0.5 * 72.0 * (t - 3.3e-3) ** 2
    quantized = 4.2e-5 * np.rint(y / 4.2e-5)
    assert quadratic_onset_s(t, quantized) == pytest.approx(3.3e-3, abs=2.5e-4)
    assert quadratic_onset_s(t, y) == pytest.approx(3.3e-3, abs=1e-9)


def test_first_order_lag_bandwidth() -> None:
    """y = 2 (1 − exp(−800 (t − 1 ms))) sampled at 0.1 ms with noise: b within 3 %, inside its interval."""
    t = np.arange(11, 60) * 1e-4
    y = 2.0 * (1.0 - np.exp(-800.0 * (t - 1e-3))) + 1e-3 * np.random.default_rng(9).standard_normal(t.size)
    fit = fit_first_order_step(t, y, 2.0)
    assert fit.bandwidth_rad_s.value == pytest.approx(800.0, rel=0.03)
    assert fit.bandwidth_rad_s.contains(800.0)
    assert fit.start_s == pytest.approx(1e-3, abs=2e-5)


def test_held_mean_of_a_zero_order_hold_by_hand() -> None:
    """Commands 1, 2, 3, 4 sent at 0, 1, 2, 3 ms, each acting 1 ms from 0.5 ms after it was sent: over [1, 3] ms
    half a period of 1, a whole one of 2 and half of 3, (0.5 + 2 + 1.5) / 2 = 2."""
    t_sent = np.array([0.0, 1e-3, 2e-3, 3e-3])
    assert held_mean(t_sent, np.array([1.0, 2.0, 3.0, 4.0]), 1e-3, 0.5e-3, 1e-3, 3e-3) == pytest.approx(2.0)
    # a window across the last command's period: [3.2, 4.4] ms holds 3 for 0.3 ms and 4 for 0.9 ms
    assert held_mean(t_sent, np.array([1.0, 2.0, 3.0, 4.0]), 1e-3, 0.5e-3, 3.2e-3, 4.4e-3) == pytest.approx(
        (0.3 * 3 + 0.9 * 4) / 1.2)
    with pytest.raises(ValueError, match="outside"):
        held_mean(t_sent, np.ones(4), 1e-3, 0.5e-3, 0.0, 2e-3)


def test_local_state_of_a_parabola_is_exact() -> None:
    """q = 0.3 + 2 t − 5 t² read every ms: the parabola through [0.10, 0.12] s gives q and q̇ at 0.11 s."""
    t = np.arange(0.0, 0.2, 1e-3)
    q = np.column_stack((0.3 + 2.0 * t - 5.0 * t ** 2, -t))
    state = local_state(t, q, 0.10, 0.12)
    assert state.t_s == pytest.approx(0.11)
    assert state.q_rad[0] == pytest.approx(0.3 + 0.22 - 5.0 * 0.0121) and state.q_rad[1] == pytest.approx(-0.11)
    assert state.dq_rad_s[0] == pytest.approx(2.0 - 10.0 * 0.11) and state.dq_rad_s[1] == pytest.approx(-1.0)


def _ringing_sweep(speed_rad_s: float, delay_s: float) -> tuple[np.ndarray, ...]:
    """A pendulum I q̈ = s τ − F sign q̇ − b q̇ − m g l sin q (I 0.04, s 1.05, F 0.2, b 0.01, m g l 0.5) tracking a ramp
    at `speed` under a stiff PD (kp 60, kd 0.5: it rings at 6 Hz), torque held 1 ms from `delay` after it is
    computed from the reading; Euler at 0.05 ms, read every ms. Returns reading times, q, sent times, torques."""
    inertia, strength, coulomb, viscous, mgl = 0.04, 1.05, 0.2, 0.01, 0.5
    h, n_sub = 5e-5, 20
    q, dq = -0.3 * math.copysign(1.0, speed_rad_s), 0.0
    t_read, q_read, t_sent, tau_sent = [], [], [], []
    pending: list[tuple[float, float]] = []
    tau_now = 0.0
    for k in range(400):
        t = k * 1e-3
        t_read.append(t)
        q_read.append(q)
        ref = -0.3 * math.copysign(1.0, speed_rad_s) + speed_rad_s * t
        tau = 60.0 * (ref - q) + 0.5 * (speed_rad_s - dq) + mgl * math.sin(q) / strength
        t_sent.append(t)
        tau_sent.append(tau)
        pending.append((t + delay_s, tau))
        for i in range(n_sub):
            now = t + i * h
            while pending and pending[0][0] <= now + 1e-12:
                tau_now = pending.pop(0)[1]
            friction = coulomb * math.copysign(1.0, dq) if dq != 0.0 else 0.0
            dq += h * (strength * tau_now - friction - viscous * dq - mgl * math.sin(q)) / inertia
            q += h * dq
    return np.array(t_read), np.array(q_read), np.array(t_sent), np.array(tau_sent)


def test_momentum_balance_reads_viscous_friction_through_a_ringing_transient() -> None:
    """Windows from 0.12 s (the PD still rings) to the end of each sweep: the balance rows of the module docstring
    give s, F and b within 1 %, 1 % and 5 %, where a quadratic fit of the whole window (its mean acceleration)
    reads b more than 20 % off."""
    rows, rhs, rows_quadratic, rhs_quadratic = [], [], [], []
    inertia, mgl = 0.04, 0.5
    for speed in (0.5, -0.5, 1.0, -1.0, 2.0, -2.0, 3.0, -3.0, 4.0, -4.0):
        t, q, t_sent, tau_sent = _ringing_sweep(speed, 1e-3)
        end = min(0.12 + 0.5 / abs(speed), 0.39)
        first, last = local_state(t, q, 0.12, 0.13), local_state(t, q, end - 0.01, end)
        span = last.t_s - first.t_s
        v = float((last.q_rad - first.q_rad) / span)
        inside = (t >= first.t_s) & (t <= last.t_s)
        tau = held_mean(t_sent, tau_sent, 1e-3, 1e-3, first.t_s, last.t_s)
        gravity = mgl * np.mean(np.sin(q[inside]))
        rows.append((tau, -math.copysign(1.0, v), -v))
        rhs.append(gravity + inertia * float(last.dq_rad_s - first.dq_rad_s) / span)
        coef = np.polyfit(t[inside] - t[inside].mean(), q[inside], 2)
        rows_quadratic.append((float(np.mean(np.interp(t[inside] - 1e-3, t_sent, tau_sent))), -np.sign(coef[1]),
                               -coef[1]))
        rhs_quadratic.append(gravity + inertia * 2.0 * coef[0])
    s, f, b = (c.value for c in least_squares(np.array(rows), np.array(rhs)).coefficients)
    assert s == pytest.approx(1.05, rel=0.01) and f == pytest.approx(0.2, rel=0.01)
    assert b == pytest.approx(0.01, rel=0.05)
    b_quadratic = least_squares(np.array(rows_quadratic), np.array(rhs_quadratic)).coefficients[2].value
    assert abs(b_quadratic / 0.01 - 1.0) > 0.2


def test_jackknife_of_a_mean_is_the_standard_error() -> None:
    """For y = β + ε (a column of ones) the delete-one means are (n ȳ − y_i)/(n − 1), whose jackknife variance
    (n − 1)/n Σ (ȳ₍ᵢ₎ − ȳ)² is exactly s²/n: the interval ȳ ± t_{0.975}(n − 1) s/√n."""
    y = np.array([0.3, -1.2, 0.8, 2.0, 0.1, -0.4, 1.1])
    fit = jackknife_least_squares(np.ones((y.size, 1)), y)
    half = 2.4469118511449692 * y.std(ddof=1) / math.sqrt(y.size)  # t_{0.975}(6)
    (mean,) = fit.coefficients
    assert mean.value == pytest.approx(y.mean()) and mean.hi - mean.value == pytest.approx(half)


def test_jackknife_covers_where_pooled_residuals_do_not() -> None:
    """y = 1 + 0.5 x, 8 rows near x = 0 with 1 % noise and 4 rows at x = ±3 with 20 %: the slope rests on the noisy
    rows, so the pooled s² understates its error (coverage well under 95 %); the jackknife's ≥ 90 %."""
    x = np.concatenate((np.linspace(-0.2, 0.2, 8), [-3.0, -3.0, 3.0, 3.0]))
    noise = np.concatenate((np.full(8, 0.01), np.full(4, 0.2)))
    design = np.column_stack((np.ones_like(x), x))
    pooled = jack = 0
    trials = 400
    for seed in range(trials):
        y = 1.0 + 0.5 * x + noise * np.random.default_rng(seed).standard_normal(x.size)
        pooled += least_squares(design, y).coefficients[1].contains(0.5)
        jack += jackknife_least_squares(design, y).coefficients[1].contains(0.5)
    assert pooled / trials < 0.85 and jack / trials >= 0.90


def test_systematic_shifts_add_in_quadrature_to_each_side() -> None:
    """An interval 1.0 (0.7, 1.4) with shifts 0.4 and −0.3 (0.5 together): half-widths √(0.09 + 0.25) below and
    √(0.16 + 0.25) above."""
    widened = with_systematic(Estimate(1.0, 0.7, 1.4), 0.4, -0.3)
    assert widened.value == 1.0
    assert widened.lo == pytest.approx(1.0 - math.sqrt(0.34)) and widened.hi == pytest.approx(1.0 + math.sqrt(0.41))


def _wheel_step_events(bandwidth_rad_s: float, hold_s: float, frame_period_s: float, noise_rad_s: float,
                       seed: int = 0) -> list[StepEvent]:
    """Torque triangles (+u 60 ms, −u 120 ms, +u 60 ms, 61 ms rest) on a wheel of I = 2e-3 kg·m², each repetition
    one 1 ms tick later on the frame grid than the last, three at each phase. Integrated by steps of hold_s: the command
    sent at a tick acts from the next step, the lag advances x ← x + (1 − e^{−b h})(u − x) once per step
    and ω ← ω + h x / I. The reading at a tick is ω at the newest frame time (every frame_period_s) plus noise; each
    change's window: the readings that changed within 30 ms before and 42 ms after it."""
    rng = np.random.default_rng(seed)
    u_nm, inertia, tick_s = 2.5, 2e-3, 1e-3
    per_tick = round(tick_s / hold_s)
    phases = round(frame_period_s / tick_s)
    step, rest = 60, 60 + (1 - 300) % phases  # 4 steps + rest ≡ 1 (mod phases); the rest outlasts a window
    pattern = ([1.0] * step + [-1.0] * 2 * step + [1.0] * step + [0.0] * rest) * (3 * phases)
    a = -math.expm1(-bandwidth_rad_s * hold_s)
    x = omega = 0.0
    sent, t_read, readings = [], [], []
    held = 0.0
    current = 0.0
    for k, sign in enumerate(pattern):
        if k % phases == 0:
            held = omega + noise_rad_s * rng.standard_normal()
        t_read.append(k * tick_s)
        readings.append(held)
        sent.append(sign)
        for j in range(per_tick):
            if j == 1 or per_tick == 1:
                current = sign * u_nm  # the command of this tick arrives one step after it is sent
            x += a * (current - x)
            omega += hold_s * x / inertia
    t, w, u = np.array(t_read), np.array(readings), np.array(sent)
    new = np.r_[False, w[1:] != w[:-1]]
    events = []
    for k in np.flatnonzero(np.r_[False, u[1:] != u[:-1]]):
        use = new & (t >= t[k] - 0.03) & (t <= t[k] + 0.042)
        if (use & (t < t[k])).sum() >= 2 and (use & (t >= t[k])).sum() >= 3:
            events.append(StepEvent(float(t[k]), t[use], w[use]))
    return events


def test_current_loop_from_10_ms_frames_by_equivalent_time_sampling() -> None:
    """Frames ten lag time constants apart: the ten phases together give b and the latency (one 0.5 ms step: the
    command's arrival) exactly, the lag held per step as generated; a continuous lag reads it faster."""
    events = _wheel_step_events(1000.0, 0.5e-3, 0.01, 0.0)
    fit = fit_current_loop(events, 0.5e-3)
    assert fit.bandwidth_rad_s.value == pytest.approx(1000.0, rel=1e-6)
    assert fit.latency_s.value == pytest.approx(0.5e-3, abs=1e-9)
    assert fit_current_loop(events, 0.0).bandwidth_rad_s.value > 1000.0 * 1.03


def test_current_loop_interval_holds_the_bandwidth_under_reading_noise() -> None:
    """0.02 rad/s of reading noise (about 1 % of the speed a 1 ms lag displaces): the truth inside the interval in
    at least 8 of 10 seeds, the interval within ±3 %."""
    inside = 0
    for seed in range(10):
        est = fit_current_loop(_wheel_step_events(1000.0, 0.5e-3, 0.01, 0.02, seed), 0.5e-3).bandwidth_rad_s
        inside += est.contains(1000.0)
        assert est.hi - est.lo < 0.06 * 1000.0
    assert inside >= 8
