"""The feet's pneumatic pressure sensors as the A1 reports them: raw int16 units, not newtons (REALISM §4).

Per foot i, each call with time step dt and n, n' ~ N(0, 1) drawn fresh:

    d_i   ← d_i + σ_d √dt n          (drift: a random walk, d_i = 0 at reset, so Var d_i(t) = σ_d² t)
    raw_i = clip(rint(k_i F_i + o_i + d_i + σ_n n'), max(−S, −32768), min(S, 32767))    (int16 range)

k_i (raw/N) and o_i (raw) are the per-run scale and offset (draws.py), σ_d, σ_n and S the config's drift walk,
noise and saturation (S rounded down to a whole count, so a clipped reading is still an integer). rint rounds
half to even; the result has no −0.0 (an int16 has none).

The zero config (k = 1, o = 0, no drift or noise, S = 32767) gives raw = clip(rint(F), −32767, 32767) + 0.0: the
ideal plant must report the same to match it.
"""

from __future__ import annotations

import math

import numpy as np

from quadcal.jit import njit
from quadcal.robot_model.config import FootSensorConfig

N_FEET = 4
INT16_MIN, INT16_MAX = -32768.0, 32767.0


@njit
def _measure(force_z_n: np.ndarray, scale_raw_per_n: np.ndarray, offset_raw: np.ndarray, drift_raw: np.ndarray,
             noise: np.ndarray, drift_step_std_raw: float, noise_std_raw: float, low_raw: float, high_raw: float
             ) -> np.ndarray:
    """raw (n,) for (n,) forces; steps drift_raw in place. noise holds 2n standard normals (drift's, then the
    reading's), read only where the σ is non-zero."""
    n = force_z_n.shape[0]
    raw = np.empty(n)
    for i in range(n):
        if drift_step_std_raw != 0.0:
            drift_raw[i] += drift_step_std_raw * noise[i]
        x = scale_raw_per_n[i] * force_z_n[i] + offset_raw[i] + drift_raw[i]
        if noise_std_raw != 0.0:
            x += noise_std_raw * noise[n + i]
        r = np.rint(x)
        if r > high_raw:
            r = high_raw
        elif r < low_raw:
            r = low_raw
        raw[i] = r + 0.0  # −0.0 + 0.0 is +0.0
    return raw


class FootSensorModel:
    """Four feet's raw pressure readings (FR, FL, RR, RL), deterministic given rng."""

    def __init__(self, cfg: FootSensorConfig, scale_raw_per_n: np.ndarray, offset_raw: np.ndarray,
                 rng: np.random.Generator) -> None:
        """scale_raw_per_n, offset_raw: this run's k_i and o_i, (4,) each."""
        self._scale = np.array(scale_raw_per_n, dtype=np.float64)
        self._offset = np.array(offset_raw, dtype=np.float64)
        for name, value in (("scale_raw_per_n", self._scale), ("offset_raw", self._offset)):
            if value.shape != (N_FEET,):
                raise ValueError(f"{name}: expected shape ({N_FEET},), got {value.shape}")
        saturation = float(math.floor(cfg.saturation_raw))
        self._low_raw, self._high_raw = max(-saturation, INT16_MIN), min(saturation, INT16_MAX)
        self._drift_walk = float(cfg.drift_walk_raw_per_sqrt_s)
        self._noise_std = float(cfg.noise_std_raw)
        self._rng = rng
        self._noise = np.zeros(2 * N_FEET)  # refilled in place each call
        self._drift_raw = np.zeros(N_FEET)

    def reset(self) -> None:
        """Drift back to zero (the start of a run)."""
        self._drift_raw[:] = 0.0

    def measure(self, force_z_n: np.ndarray, dt_s: float) -> np.ndarray:
        """Raw readings (4,) for the feet's normal forces F_z (N, (4,) float64), dt_s after the previous call.

        Whole numbers in int16 range, returned as float64 because SensorState's arrays are float64 (and so are the
        log's channels): the values are exact, the dtype is only the container."""
        drift_step = self._drift_walk * math.sqrt(dt_s)
        if drift_step != 0.0 or self._noise_std != 0.0:
            self._rng.standard_normal(out=self._noise)
        return _measure(force_z_n, self._scale, self._offset, self._drift_raw, self._noise, drift_step,
                        self._noise_std, self._low_raw, self._high_raw)
