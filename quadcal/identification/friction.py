"""Friction from torque–velocity samples, and the spin-down of a free wheel.

Joint friction (Coulomb F_c and viscous b, N·m and N·m·s/rad) from samples (v_i, τ_i) taken at steady
velocities, where the motor's torque balances friction and a constant load d:

    τ_i = F_c sign(v_i) + b v_i + d + ε_i,    ε_i independent, equal variance

by ordinary least squares; the 95 % intervals are t intervals with n − 3 degrees of freedom. Samples should be
plateau means (one per steady segment), not raw ticks: consecutive ticks' errors are correlated and would
make the intervals too narrow.

Spin-down: a wheel of inertia I coasting under bearing friction f (N·m) and viscous b_w decelerates as
I ω̇ = −f sign(ω) − b_w ω. From samples (t, ω) on one side of zero, ω(t) is fitted by least squares on
ω̇ (a local slope over each window) against ω: ω̇ = −(f/I) sign(ω) − (b_w/I) ω.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.identification.estimate import Estimate, t_estimate


@dataclass(frozen=True)
class LinearFit:
    """Coefficients of y = X β with their 95 % t intervals; residual standard deviation and degrees of freedom."""

    coefficients: tuple[Estimate, ...]
    residual_std: float
    dof: int


def least_squares(design: np.ndarray, y: np.ndarray) -> LinearFit:
    """Ordinary least squares with covariance s² (XᵀX)⁻¹, s² the residual variance over n − p."""
    x = np.asarray(design, dtype=float)
    y = np.asarray(y, dtype=float)
    n, p = x.shape
    if n <= p:
        raise ValueError(f"least_squares: {n} samples do not determine {p} coefficients with an error estimate")
    beta, *_ = np.linalg.lstsq(x, y, rcond=None)
    residual = y - x @ beta
    dof = n - p
    s2 = float(residual @ residual / dof)
    cov = s2 * np.linalg.inv(x.T @ x)
    est = tuple(t_estimate(float(b), float(np.sqrt(cov[i, i])), dof) for i, b in enumerate(beta))
    return LinearFit(est, float(np.sqrt(s2)), dof)


def jackknife_least_squares(design: np.ndarray, y: np.ndarray) -> LinearFit:
    """Ordinary least squares with the delete-one jackknife's covariance (n − 1)/n Σ_i (β₍ᵢ₎ − β̄)(β₍ᵢ₎ − β̄)ᵀ,
    β₍ᵢ₎ the fit without row i, and t intervals with n − p degrees of freedom. Unlike s² (XᵀX)⁻¹ it does not
    assume every row is equally good: rows of two kinds with different errors (a tracking window, a torque
    step), or a row a model error bends, widen the interval of the coefficients they carry."""
    x = np.asarray(design, dtype=float)
    y = np.asarray(y, dtype=float)
    n, p = x.shape
    if n <= p + 1:
        raise ValueError(f"jackknife_least_squares: {n} samples leave fewer than {p} without one of them")
    beta = np.linalg.lstsq(x, y, rcond=None)[0]
    keep = ~np.eye(n, dtype=bool)
    loo = np.array([np.linalg.lstsq(x[k], y[k], rcond=None)[0] for k in keep])
    dev = loo - loo.mean(axis=0)
    cov = (n - 1) / n * dev.T @ dev
    residual = y - x @ beta
    dof = n - p
    est = tuple(t_estimate(float(b), float(np.sqrt(cov[i, i])), dof) for i, b in enumerate(beta))
    return LinearFit(est, float(np.sqrt(residual @ residual / dof)), dof)


@dataclass(frozen=True)
class FrictionFit:
    coulomb_nm: Estimate
    viscous_nm_s_per_rad: Estimate
    offset_nm: Estimate
    residual_std_nm: float


def fit_coulomb_viscous(velocity_rad_s: np.ndarray, torque_nm: np.ndarray) -> FrictionFit:
    """The module docstring's F_c, b, d from plateau samples (at least two each side of zero velocity)."""
    v = np.asarray(velocity_rad_s, dtype=float)
    tau = np.asarray(torque_nm, dtype=float)
    if (v > 0).sum() < 2 or (v < 0).sum() < 2:
        raise ValueError("fit_coulomb_viscous: needs at least two samples moving each way")
    fit = least_squares(np.column_stack((np.sign(v), v, np.ones_like(v))), tau)
    c, b, d = fit.coefficients
    return FrictionFit(c, b, d, fit.residual_std)


@dataclass(frozen=True)
class SpinDownFit:
    coulomb_nm: Estimate
    viscous_nm_s_per_rad: Estimate


def fit_spin_down(t_s: np.ndarray, omega_rad_s: np.ndarray, inertia_kgm2: float, window_s: float) -> SpinDownFit:
    """f and b_w of the module docstring from one coast-down (ω of one sign), with ω̇ the least-squares slope over
    consecutive, non-overlapping windows of window_s (independent errors between windows)."""
    t = np.asarray(t_s, dtype=float)
    w = np.asarray(omega_rad_s, dtype=float)
    edges = np.arange(t[0], t[-1], window_s)
    rates, speeds = [], []
    for lo in edges:
        sel = (t >= lo) & (t < lo + window_s)
        if sel.sum() >= 3 and np.ptp(t[sel]) > 0.0:
            slope, intercept = np.polyfit(t[sel] - t[sel].mean(), w[sel], 1)
            rates.append(slope)
            speeds.append(intercept)
    speeds_a = np.array(speeds)
    if speeds_a.size < 4 or not (np.all(speeds_a > 0) or np.all(speeds_a < 0)):
        raise ValueError("fit_spin_down: needs four or more windows with the wheel turning one way")
    fit = least_squares(np.column_stack((-np.sign(speeds_a), -speeds_a)), np.array(rates))
    a, b = fit.coefficients
    return SpinDownFit(a.scaled(inertia_kgm2), b.scaled(inertia_kgm2))
