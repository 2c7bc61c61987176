"""A sinusoid x(t) = a·sin(2πF t + φ) + x₀ and two ways to extract it from samples (thesis eq. 4.3–4.4).

- `dominant_sinusoid`: the FFT's strongest bin, refined by a parabola through the log-magnitudes of it and its
  neighbours, then a and φ from the discrete-time Fourier sum at that frequency (the FFT variant);
- `sinusoid_at`: linear least squares of x on [sin 2πFt, cos 2πFt, 1] at a frequency known beforehand.
The derivative is analytic, ẋ = a·2πF·cos(2πF t + φ) (eq. 4.4), so no numerical differentiation is needed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.errors import SolverFailed


@dataclass(frozen=True)
class Sinusoid:
    freq_hz: float
    amplitude: float
    phase_rad: float
    offset: float = 0.0

    def value(self, t_s: np.ndarray) -> np.ndarray:
        return self.amplitude * np.sin(2 * np.pi * self.freq_hz * np.asarray(t_s) + self.phase_rad) + self.offset

    def derivative(self, t_s: np.ndarray) -> np.ndarray:
        w = 2 * np.pi * self.freq_hz
        return self.amplitude * w * np.cos(w * np.asarray(t_s) + self.phase_rad)


def sinusoid_at(t_s: np.ndarray, x: np.ndarray, freq_hz: float) -> Sinusoid:
    """Least-squares sinusoid of a known frequency: x ≈ s·sin(Ωt) + c·cos(Ωt) + x₀ → a = |s + jc|, φ = ∠(s + jc)."""
    t = np.asarray(t_s, dtype=float)
    w = 2 * np.pi * freq_hz
    basis = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    (s, c, x0), *_ = np.linalg.lstsq(basis, np.asarray(x, dtype=float), rcond=None)
    return Sinusoid(freq_hz, float(np.hypot(s, c)), float(np.arctan2(c, s)), float(x0))


def dominant_sinusoid(t_s: np.ndarray, x: np.ndarray) -> Sinusoid:
    """The strongest non-zero frequency of uniformly sampled x (FFT peak, interpolated), with its a and φ."""
    t = np.asarray(t_s, dtype=float)
    x = np.asarray(x, dtype=float)
    n = t.size
    if n < 8:
        raise SolverFailed("too few samples for an FFT")
    dt = (t[-1] - t[0]) / (n - 1)
    x0 = float(x.mean())
    spectrum = np.abs(np.fft.rfft(x - x0))
    k = int(np.argmax(spectrum[1:]) + 1)
    shift = 0.0
    if 1 <= k < spectrum.size - 1:
        la, lb, lc = np.log(spectrum[k - 1:k + 2] + 1e-300)
        denom = la - 2 * lb + lc
        shift = 0.5 * (la - lc) / denom if denom != 0 else 0.0
    freq = (k + shift) / (n * dt)
    # a and φ from the Fourier sum at the refined frequency (unbiased for a whole number of periods).
    w = 2 * np.pi * freq
    z = 2.0 / n * np.sum((x - x0) * np.exp(-1j * w * t))
    # x − x₀ = a sin(wt + φ) = Im(a e^{jφ} e^{jwt}) → z ≈ −j a e^{jφ}
    phasor = 1j * z
    return Sinusoid(float(freq), float(abs(phasor)), float(np.angle(phasor)), x0)
