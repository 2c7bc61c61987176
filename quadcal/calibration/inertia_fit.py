"""Moment of inertia and damping of one body axis from a sinusoidal excitation (thesis eq. 4.2–4.5).

Per axis j, I_j ω̇_j + C_j ω_j = τ_j (eq. 4.2), where τ_j is the torque about the CoM minus the rate of change
of the angular momentum that is not the body's rigid rotation (legs moving over planted feet, wheels
spinning), which is passed in as `momentum_other`. ω_j is replaced by a sinusoid fitted to the gyro and ω̇_j
by its analytic derivative (eq. 4.3–4.4); then [ω̇_j(t_k), ω_j(t_k), 1]·[I_j, C_j, b]ᵀ = τ_j(t_k) is solved by
least squares over all samples (eq. 4.5, with a constant b for a static torque offset). Two ways to get the
sinusoid, reported side by side:
- "fft": frequency, amplitude and phase from the FFT of ω (eq. 4.3, the thesis' variant);
- "time_domain": least squares at the commanded frequency.
Several excitation segments of one axis are stacked into one regression.
The 95 % interval of I_j is a block bootstrap over whole periods: BOOTSTRAP_DRAWS resamples draw each
segment's periods with replacement and refit; with n periods in all (a handful), the interval is the fit's
I_j ± t₀.₉₇₅(n − 1) · s_boot · √(n / (n − 1)), s_boot the draws' standard deviation (the bootstrap's variance is
(n − 1)/n of the true one, and its percentiles are too narrow for so few blocks). Periods are the blocks
because the noise that matters (the feet's contact, the torque estimate's errors) is correlated within a period
and far less across periods. That half-width covers the noise the run shows; what it cannot show, the error of
the assumptions the torque was computed with (quadcal.calibration.joint_belief), comes from refits with the
torque of each drawn belief (`model_torques`): the interval is I_j ± √(h_noise² + (1.96 s_model)²), s_model the
refits' standard deviation. With two or more distinct frequencies a stiffness K_j is fitted too,
I_j ω̇ + C_j ω + K_j θ = τ_j with θ = −ω̇/Ω² (the angle's sinusoid):
a torque in phase with the angle (feet twisting against the ground, which the joint torques cannot tell from
foot forces) is indistinguishable from inertia at one frequency, and separates from it across frequencies.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from quadcal.calibration.sinusoid import Sinusoid, dominant_sinusoid, sinusoid_at

METHODS = ("fft", "time_domain")


@dataclass(frozen=True)
class Segment:
    """One excitation window of one axis: samples (N,) and the commanded frequency."""

    t_s: np.ndarray
    omega_rad_s: np.ndarray
    torque_nm: np.ndarray
    freq_hz: float
    momentum_other_nms: np.ndarray | None = None


@dataclass(frozen=True)
class AxisFit:
    inertia_kgm2: float
    damping_nms_per_rad: float
    stiffness_nm_per_rad: float | None
    r2: float
    freqs_hz: tuple[float, ...]


def _omega_model(seg: Segment, method: str) -> Sinusoid:
    if method == "fft":
        return dominant_sinusoid(seg.t_s, seg.omega_rad_s)
    if method == "time_domain":
        return sinusoid_at(seg.t_s, seg.omega_rad_s, seg.freq_hz)
    raise ValueError(f"unknown method {method!r}")


def _regression(segments: Sequence[Segment], method: str) -> tuple[np.ndarray, np.ndarray, list[float]]:
    """Stacked regressor [ω̇, ω, (θ,) one bias column per segment], target τ − dL_other/dt, the frequencies."""
    rows, targets, freqs = [], [], []
    stiffness = _with_stiffness(segments)
    for k, seg in enumerate(segments):
        omega = _omega_model(seg, method)
        t = seg.t_s
        target = np.asarray(seg.torque_nm, dtype=float)
        if seg.momentum_other_nms is not None:
            target = target - sinusoid_at(t, seg.momentum_other_nms, omega.freq_hz).derivative(t)
        bias = np.zeros((t.size, len(segments)))
        bias[:, k] = 1.0
        omega_dot = omega.derivative(t)
        columns = [omega_dot, omega.value(t) - omega.offset]
        if stiffness:
            columns.append(-omega_dot / (2 * np.pi * omega.freq_hz) ** 2)
        rows.append(np.column_stack(columns + [bias]))
        targets.append(target)
        freqs.append(omega.freq_hz)
    return np.vstack(rows), np.concatenate(targets), freqs


def fit_axis(segments: Sequence[Segment], method: str) -> AxisFit:
    """I_j, C_j of eq. 4.2 over one or more segments, by `method` ('fft' or 'time_domain')."""
    a, y, freqs = _regression(segments, method)
    sol, *_ = np.linalg.lstsq(a, y, rcond=None)
    resid = y - a @ sol
    n_model = 3 if _with_stiffness(segments) else 2
    centred = np.concatenate(_split(y - a[:, n_model:] @ sol[n_model:], segments))
    ss_tot = float(centred @ centred)
    r2 = 1.0 - float(resid @ resid) / ss_tot if ss_tot > 0 else 0.0
    return AxisFit(float(sol[0]), float(sol[1]), float(sol[2]) if n_model == 3 else None, r2, tuple(freqs))


BOOTSTRAP_DRAWS = 400


@dataclass(frozen=True)
class Interval95:
    low: float
    high: float
    noise_half: float  # the period bootstrap's half-width
    model_half: float  # 1.96 × the spread over the drawn beliefs (0 without them)


def inertia_interval95(segments: Sequence[Segment], rng: np.random.Generator,
                       model_torques: Sequence[Sequence[np.ndarray]] = ()) -> Interval95:
    """The 95 % interval of I_j by the time-domain fit (module docstring). Each bootstrap draw resamples every
    segment's periods and refits everything, the sinusoid of ω included (its error is part of the estimate's;
    the FFT variant needs contiguous samples, so the interval is the time-domain fit's). model_torques[d][k] is
    segment k's torque under drawn belief d."""
    periods = [np.floor((seg.t_s - seg.t_s[0]) * seg.freq_hz).astype(int) for seg in segments]
    rows_of = [[np.flatnonzero(p == k) for k in np.unique(p)] for p in periods]
    draws = np.empty(BOOTSTRAP_DRAWS)
    for n in range(BOOTSTRAP_DRAWS):
        resampled = []
        for seg, blocks in zip(segments, rows_of):
            rows = np.concatenate([blocks[b] for b in rng.integers(0, len(blocks), len(blocks))])
            other = None if seg.momentum_other_nms is None else seg.momentum_other_nms[rows]
            resampled.append(Segment(seg.t_s[rows], seg.omega_rad_s[rows], seg.torque_nm[rows], seg.freq_hz, other))
        a, y, _ = _regression(resampled, "time_domain")
        draws[n] = np.linalg.lstsq(a, y, rcond=None)[0][0]
    n_blocks = sum(len(blocks) for blocks in rows_of)
    half = (float(stats.t.ppf(0.975, n_blocks - 1)) * float(draws.std(ddof=1))
            * np.sqrt(n_blocks / (n_blocks - 1)))
    refits = [fit_axis([Segment(seg.t_s, seg.omega_rad_s, torque, seg.freq_hz, seg.momentum_other_nms)
                        for seg, torque in zip(segments, torques)], "time_domain").inertia_kgm2
              for torques in model_torques]
    model_half = 1.96 * float(np.std(refits, ddof=1)) if len(refits) >= 2 else 0.0
    centre = fit_axis(segments, "time_domain").inertia_kgm2
    total = float(np.hypot(half, model_half))
    return Interval95(centre - total, centre + total, float(half), model_half)


def _with_stiffness(segments: Sequence[Segment]) -> bool:
    return len({round(seg.freq_hz, 6) for seg in segments}) >= 2


def fitted_curves(segments: Sequence[Segment], method: str) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per segment (t, target torque, fitted I ω̇ + C ω + b), for plots."""
    a, y, _ = _regression(segments, method)
    sol, *_ = np.linalg.lstsq(a, y, rcond=None)
    return list(zip((seg.t_s for seg in segments), _split(y, segments), _split(a @ sol, segments)))


def _split(values: np.ndarray, segments: Sequence[Segment]) -> list[np.ndarray]:
    edges = np.cumsum([seg.t_s.size for seg in segments])[:-1]
    return np.split(values, edges)
