"""Overlapping Allan variance of a rate signal and the two IMU noise terms read from it (IEEE Std 952 notation).

For n rate samples y_k at period τ₀ and its integral θ_j = τ₀ Σ_{k<j} y_k (n + 1 points), the overlapping Allan
variance at cluster size m (τ = m τ₀) is

    σ²(τ) = Σ_{j=0}^{n−2m} (θ_{j+2m} − 2θ_{j+m} + θ_j)² / (2 τ² (n − 2m + 1)).

A sensor with white rate noise of density N (unit/√Hz, i.e. unit·√s) and a bias random walk of K (unit/√s)
has σ²(τ) = N²/τ + K²τ/3 (slopes −1/2 and +1/2 of σ(τ) on log axes). A flicker floor (bias instability) is read
as min σ(τ)/0.664, the IEEE convention, without an interval.

Degrees of freedom of σ²(τ) (NIST SP 1065 §5.2, Table 5, overlapping ADEV, N = n + 1 phase points):
    white FM (white rate noise):  ν_W = (3(N−1)/(2m) − 2(N−2)/N) · 4m²/(4m² + 5)
    random-walk FM (bias walk):   ν_K = (N−2)/m · ((N−1)² − 3m(N−1) + 4m²)/(N−3)²
and for the two together the Satterthwaite combination ν = (c_W + c_K)²/(c_W²/ν_W + c_K²/ν_K) of the terms'
shares c. Each term is then taken from the one τ where it is best determined (smallest relative variance
2/(ν s²), s its share of σ²): its value is σ̂²(τ) less the other term, its interval the chi-square one of σ̂²(τ)
less the other term.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

from quadcal.identification.estimate import Estimate, variance_interval

FLICKER_FLOOR_FACTOR = 0.664  # σ(τ) at the flat floor = √(2 ln 2 / π) B (IEEE Std 952, Annex C)
MAX_CLUSTER_FRACTION = 0.2    # m ≤ n/5: longer clusters have a handful of degrees of freedom


@dataclass(frozen=True)
class AllanCurve:
    """σ²(τ) at octave-spaced cluster sizes: tau_s, avar (unit²), cluster sizes m; n the rate samples used."""

    tau_s: np.ndarray
    avar: np.ndarray
    m: np.ndarray
    n: int
    dt_s: float

    @property
    def adev(self) -> np.ndarray:
        return np.sqrt(self.avar)


@dataclass(frozen=True)
class NoiseTerms:
    """White rate-noise density N (unit·√s = unit/√Hz), bias random walk K (unit/√s), the flicker floor B
    (unit, an upper bound: the curve's minimum over 0.664), and the τ each of N and K was read at."""

    white_density: Estimate
    bias_walk: Estimate
    bias_instability: float
    white_tau_s: float
    walk_tau_s: float

    def model_avar(self, tau_s: np.ndarray) -> np.ndarray:
        """N²/τ + K²τ/3 at the point estimates (the plotted fitted line)."""
        return self.white_density.value ** 2 / tau_s + self.bias_walk.value ** 2 * tau_s / 3.0


def octave_cluster_sizes(n: int) -> np.ndarray:
    """m = 1, 2, 4, … up to n·MAX_CLUSTER_FRACTION (at least m = 1)."""
    top = max(1, int(n * MAX_CLUSTER_FRACTION))
    return 2 ** np.arange(int(np.log2(top)) + 1)


def mean_curve(curves: list[AllanCurve]) -> AllanCurve:
    """The average of curves of one length and period (independent axes pooled: pass copies=len to the fit)."""
    first = curves[0]
    return AllanCurve(first.tau_s, np.mean([c.avar for c in curves], axis=0), first.m, first.n, first.dt_s)


def overlapping_allan_variance(rate: np.ndarray, dt_s: float, m: np.ndarray | None = None) -> AllanCurve:
    """The module docstring's σ²(τ) of a 1-D rate signal sampled every dt_s, at cluster sizes m (default octaves)."""
    y = np.asarray(rate, dtype=float)
    if y.ndim != 1 or y.size < 3:
        raise ValueError(f"overlapping_allan_variance: expected a 1-D signal of 3 or more samples, got {y.shape}")
    n = y.size
    sizes = octave_cluster_sizes(n) if m is None else np.asarray(m, dtype=int)
    if sizes.min() < 1 or 2 * sizes.max() > n:
        raise ValueError(f"overlapping_allan_variance: cluster sizes must be 1 to {n // 2}, got {sizes}")
    # Remove the mean first: it cancels in the second difference, and keeps θ small (no cancellation error).
    theta = np.concatenate(([0.0], np.cumsum(y - y.mean()))) * dt_s
    avar = np.empty(sizes.size)
    for i, k in enumerate(sizes):
        d = theta[2 * k:] - 2.0 * theta[k:-k] + theta[:-2 * k]
        avar[i] = np.mean(d * d) / (2.0 * (k * dt_s) ** 2)
    return AllanCurve(sizes * dt_s, avar, sizes, n, dt_s)


def dof_white(n: int, m: np.ndarray) -> np.ndarray:
    """ν_W of the module docstring for n rate samples at cluster sizes m."""
    big_n = n + 1.0
    m = np.asarray(m, dtype=float)
    return (3.0 * (big_n - 1.0) / (2.0 * m) - 2.0 * (big_n - 2.0) / big_n) * 4.0 * m ** 2 / (4.0 * m ** 2 + 5.0)


def dof_walk(n: int, m: np.ndarray) -> np.ndarray:
    """ν_K of the module docstring for n rate samples at cluster sizes m."""
    big_n = n + 1.0
    m = np.asarray(m, dtype=float)
    return ((big_n - 2.0) / m * ((big_n - 1.0) ** 2 - 3.0 * m * (big_n - 1.0) + 4.0 * m ** 2)
            / (big_n - 3.0) ** 2)


def _terms(curve: AllanCurve, white_sq: float, walk_sq: float, copies: int
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(c_W, c_K, ν) at each τ of the curve for the given N², K², with `copies` independent curves averaged."""
    c_w = white_sq / curve.tau_s
    c_k = walk_sq * curve.tau_s / 3.0
    nu_w, nu_k = copies * dof_white(curve.n, curve.m), copies * dof_walk(curve.n, curve.m)
    denominator = c_w ** 2 / nu_w + c_k ** 2 / nu_k
    nu = np.where(denominator > 0.0, (c_w + c_k) ** 2 / np.where(denominator > 0.0, denominator, 1.0), nu_w)
    return c_w, c_k, nu


def fit_noise_terms(curve: AllanCurve, copies: int = 1) -> NoiseTerms:
    """N and K with 95 % intervals (module docstring), and the flicker floor.

    The shares come from a non-negative least-squares fit of N²/τ + K²τ/3 to σ̂²(τ), each point weighted by its
    standard deviation √(2/ν) σ²(τ) (refined three times, weights and ν from the previous fit). A constant signal
    has every term 0, exactly. `copies` independent curves averaged into this one (`mean_curve`, e.g. three axes)
    multiply every ν by that number."""
    if curve.avar.max() == 0.0:
        zero = Estimate(0.0, 0.0, 0.0)
        return NoiseTerms(zero, zero, 0.0, float(curve.tau_s[0]), float(curve.tau_s[-1]))
    design = np.column_stack((1.0 / curve.tau_s, curve.tau_s / 3.0))
    nu = copies * dof_white(curve.n, curve.m)
    model = curve.avar
    coef = np.zeros(2)
    for _ in range(4):
        # Weights from the previous fit's σ² rather than each point's own estimate: weighting by the estimate
        # favours the points that came out low, and biases the fit.
        weight = np.sqrt(nu / 2.0) / model
        coef, _ = nnls(design * weight[:, None], curve.avar * weight)
        c_w, c_k, nu = _terms(curve, coef[0], coef[1], copies)
        model = np.maximum(c_w + c_k, np.finfo(float).tiny)
    white = _read_term(curve, c_w, c_k, nu, scale=curve.tau_s)
    walk = _read_term(curve, c_k, c_w, nu, scale=3.0 / curve.tau_s)
    return NoiseTerms(white_density=white[0], bias_walk=walk[0],
                      bias_instability=float(curve.adev.min() / FLICKER_FLOOR_FACTOR),
                      white_tau_s=white[1], walk_tau_s=walk[1])


def _read_term(curve: AllanCurve, own: np.ndarray, other: np.ndarray, nu: np.ndarray,
               scale: np.ndarray) -> tuple[Estimate, float]:
    """A term's √(scale·(σ̂² − other)) at the τ where its relative variance 2/(ν s²) is least, with the chi-square
    interval. A term the fit gives no share is 0, its upper bound the least over τ of √(scale·(upper σ² − other))
    (all of σ² there that the other term leaves)."""
    share = own / np.maximum(own + other, np.finfo(float).tiny)
    if share.max() == 0.0:
        bounds = [(variance_interval(float(a), float(v))[1] - o) * sc
                  for a, v, o, sc in zip(curve.avar, nu, other, scale)]
        j = int(np.argmin(bounds))
        return Estimate(0.0, 0.0, float(np.sqrt(max(bounds[j], 0.0)))), float(curve.tau_s[j])
    j = int(np.argmax(nu * share ** 2))
    lo, hi = variance_interval(float(curve.avar[j]), float(nu[j]))
    values = np.array([curve.avar[j] - other[j], lo - other[j], hi - other[j]]) * scale[j]
    v, lo_v, hi_v = np.sqrt(np.maximum(values, 0.0))
    return Estimate(float(v), float(lo_v), float(hi_v)), float(curve.tau_s[j])
