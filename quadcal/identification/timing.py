"""Delays and first-order lags between a command and the response it causes.

Cross-correlation delay: for an input u and a response y ≈ g u(t − d) + noise, both sampled every dt, the lag
k* maximizing the normalized cross-correlation r(k) = Σ ũ_j ỹ_{j+k} (tildes: mean removed) gives d to a
sample; a parabola through r(k*−1), r(k*), r(k*+1) places the peak between samples:
    d = (k* + (r₋ − r₊) / (2 (r₋ − 2 r₀ + r₊))) dt.

Step onset of a second-order response: after a step in force at t_d, a mass at rest moves as
y(t) = y₀ + ½ a (t − t_d)² for small t − t_d: a parabola whose vertex (zero velocity) is the onset. A
least-squares parabola y = A t² + B t + C through the early samples after the onset gives t_d = −B/(2A), a
resolution finer than the sample period; fitting y itself, not √(y − y₀), keeps a quantized reading's rounding
from weighing most where the motion is smallest.

First-order lag: y(t) = u (1 − exp(−b (t − t₀))) for a step of size u at t₀, so ln(1 − y/u) = −b (t − t₀):
b and t₀ from a least-squares line over the samples where 1 − y/u is above `floor` (below it, noise dominates
the logarithm), with the line's t interval for b.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.identification.estimate import Estimate
from quadcal.identification.friction import least_squares


def cross_correlation_delay_s(u: np.ndarray, y: np.ndarray, dt_s: float, max_lag: int) -> float:
    """d of the module docstring for lags 0 … max_lag samples (y lagging u)."""
    a = np.asarray(u, dtype=float) - np.mean(u)
    b = np.asarray(y, dtype=float) - np.mean(y)
    n = a.size
    if b.size != n or not 2 <= max_lag < n // 2:
        raise ValueError(f"cross_correlation_delay_s: u and y must have one length n > 2 max_lag, got {n}, "
                         f"{b.size}, max_lag {max_lag}")
    r = np.array([a[: n - k] @ b[k:] / (n - k) for k in range(max_lag + 1)])
    k = int(np.argmax(r))
    if k == 0 or k == max_lag:
        return k * dt_s
    minus, zero, plus = r[k - 1], r[k], r[k + 1]
    curvature = minus - 2.0 * zero + plus
    return (k + (0.5 * (minus - plus) / curvature if curvature < 0.0 else 0.0)) * dt_s


def quadratic_onset_s(t_s: np.ndarray, y: np.ndarray) -> float:
    """t_d of the module docstring from three or more samples (t, y) after the onset, early enough that the
    motion is still quadratic."""
    t = np.asarray(t_s, dtype=float)
    if t.size < 3:
        raise ValueError("quadratic_onset_s: needs three or more samples after the onset")
    t_ref = t[0]
    a, b, _ = np.polyfit(t - t_ref, np.asarray(y, dtype=float), 2)
    if a == 0.0:
        raise ValueError("quadratic_onset_s: the response does not accelerate")
    return float(t_ref - b / (2.0 * a))


@dataclass(frozen=True)
class LagFit:
    bandwidth_rad_s: Estimate
    start_s: float


def fit_first_order_step(t_s: np.ndarray, y: np.ndarray, step: float, floor: float = 0.05) -> LagFit:
    """b and t₀ of the module docstring for a step of size `step` (≠ 0), from samples after the step."""
    t = np.asarray(t_s, dtype=float)
    rest = 1.0 - np.asarray(y, dtype=float) / step
    use = rest > floor
    if use.sum() < 3:
        raise ValueError("fit_first_order_step: fewer than three samples before the response settles")
    fit = least_squares(np.column_stack((t[use], np.ones(int(use.sum())))), np.log(rest[use]))
    slope, intercept = fit.coefficients
    b = Estimate(-slope.value, -slope.hi, -slope.lo)
    return LagFit(b, float(intercept.value / b.value))  # ln(1 − y/u) = −b t + b t₀
