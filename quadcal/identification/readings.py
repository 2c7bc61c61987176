"""Statistics of a sensor held still: white-noise level of quantized readings, the reading's quantum, a bias at
the start of a record, and a drift rate.

White noise of readings x_k = c(t_k) + σ e_k (c slow, e ~ N(0, 1)) from first differences, which a slow c
barely touches: σ̂² = mean((x_{k+1} − x_k)²)/2. The differences are an MA(1) process, so σ̂² has
ν = 2n/3 degrees of freedom (var σ̂² = 3σ⁴/n). Readings on a grid of step h carry its rounding error too
(variance h²/12, Sheppard's correction, valid while σ ≳ h/2), which is subtracted when h is given.

Bias at the start: the mean of the first w seconds of a rate y = b(t) + white noise (density N) whose bias
walks (K/√s) estimates b at the record's start with variance N²/w + K²w/3 (the walk's mean over the window
against its start); w* = √3 N/K minimizes it. A window starting t₀ after the time the bias is wanted adds K²t₀.
"""

from __future__ import annotations

import math

import numpy as np

from quadcal.identification.estimate import Estimate, std_estimate, t_estimate


def difference_noise_std(x: np.ndarray, quantum: float = 0.0) -> Estimate:
    """σ of the white noise in readings x (1-D, ≥ 3), less a grid step's rounding variance quantum²/12."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 3:
        raise ValueError(f"difference_noise_std: expected a 1-D signal of 3 or more samples, got {x.shape}")
    d = np.diff(x)
    variance = float(np.mean(d * d) / 2.0 - quantum ** 2 / 12.0)
    return std_estimate(variance, 2.0 * d.size / 3.0)


def reading_quantum(x: np.ndarray, relative_tolerance: float = 1e-6) -> float | None:
    """The grid step of quantized readings: the smallest gap between distinct values (gaps within
    relative_tolerance of it are float rounding of the same step); None with fewer than two distinct values."""
    values = np.unique(np.asarray(x, dtype=float))
    if values.size < 2:
        return None
    gaps = np.diff(values)
    smallest = float(gaps.min())
    return float(np.median(gaps[gaps <= smallest * (1.0 + relative_tolerance) + 1e-300]))


def optimal_bias_window_s(white_density: float, bias_walk: float, record_s: float) -> float:
    """w* = √3 N/K of the module docstring, at most the record (the whole record without a walk)."""
    if bias_walk <= 0.0:
        return record_s
    return min(record_s, math.sqrt(3.0) * white_density / bias_walk)


def start_bias(rate: np.ndarray, dt_s: float, white_density: float, bias_walk: float,
               start_offset_s: float = 0.0) -> Estimate:
    """The bias at `start_offset_s` before the first sample, from the mean of the first w* (module docstring),
    with a normal 95 % interval of variance N²/w + K²(w/3 + t₀). Units: the rate's; N in unit·√s, K in unit/√s."""
    y = np.asarray(rate, dtype=float)
    window_s = optimal_bias_window_s(white_density, bias_walk, y.size * dt_s)
    n = max(1, int(round(window_s / dt_s)))
    w = n * dt_s
    variance = white_density ** 2 / w + bias_walk ** 2 * (w / 3.0 + start_offset_s)
    return t_estimate(float(y[:n].mean()), math.sqrt(variance), float("inf"))


def drift_rate(angle: np.ndarray, dt_s: float, white_density: float, bias_walk: float) -> Estimate:
    """Mean rate (end − start)/T of an angle integrating a rate with white noise N and a walking bias K, as an
    estimate of the bias at the start: variance N²/T (the integrated white noise) + K²T/3 (the walk's mean)."""
    a = np.asarray(angle, dtype=float)
    duration_s = (a.size - 1) * dt_s
    if duration_s <= 0.0:
        raise ValueError("drift_rate: expected two or more samples")
    variance = white_density ** 2 / duration_s + bias_walk ** 2 * duration_s / 3.0
    return t_estimate(float((a[-1] - a[0]) / duration_s), math.sqrt(variance), float("inf"))
