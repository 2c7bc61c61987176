"""Gait scheduler: a phase per foot from one gait counter (thesis §2.2.4).

Leg i's phase is φ_i = (t / T + offset_i) mod 1; it is in stance for φ_i < duty and in swing after.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.jit import njit

from quadcal.profile import Gait


@dataclass(frozen=True)
class GaitPhase:
    """Per-leg schedule at one instant (legs FR, FL, RR, RL)."""

    stance: np.ndarray          # (4,) bool
    stance_progress: np.ndarray  # (4,) in [0, 1) through the current stance (0 for swing legs)
    swing_progress: np.ndarray   # (4,) in [0, 1) through the current swing (0 for stance legs)
    stance_duration_s: float
    swing_duration_s: float


class GaitScheduler:
    """Phases and the MPC contact schedule of a periodic gait, from time since the gait started."""

    def __init__(self, gait: Gait):
        self.gait = gait
        self.offsets = np.asarray(gait.offsets, dtype=float)
        self.at(0.0)  # loads the compiled kernels (`quadcal.jit`) now, not in a control tick
        self.contact_schedule(0.0, 1, 0.01)

    def at(self, t_s: float) -> GaitPhase:
        g = self.gait
        stance, stance_prog, swing_prog = np.empty(4, bool), np.empty(4), np.empty(4)
        _phase_at(float(t_s), g.period_s, g.duty, self.offsets, stance, stance_prog, swing_prog)
        return GaitPhase(stance, stance_prog, swing_prog, g.duty * g.period_s, (1.0 - g.duty) * g.period_s)

    def contact_schedule(self, t_s: float, horizon: int, dt_s: float) -> np.ndarray:
        """(N, 4) stance flags at t, t + dt, …, t + (N−1) dt (the MPC's steps)."""
        out = np.empty((horizon, 4), bool)
        _schedule(float(t_s), float(dt_s), self.gait.period_s, self.gait.duty, self.offsets, out)
        return out


@njit
def _phase_at(t_s: float, period_s: float, duty: float, offsets: np.ndarray, stance: np.ndarray,
              stance_progress: np.ndarray, swing_progress: np.ndarray) -> None:
    """`GaitPhase` arrays at t: φ_i = (t/T + offset_i) mod 1; stance progress φ/duty, swing (φ − duty)/(1 − duty)."""
    for i in range(4):
        phi = (t_s / period_s + offsets[i]) % 1.0
        stance[i] = phi < duty
        stance_progress[i] = phi / duty if stance[i] else 0.0
        swing_progress[i] = 0.0 if stance[i] or duty >= 1.0 else (phi - duty) / (1.0 - duty)


@njit
def _schedule(t_s: float, dt_s: float, period_s: float, duty: float, offsets: np.ndarray, out: np.ndarray) -> None:
    """Stance flags φ_i(t + k dt) < duty for k = 0 … N−1."""
    for k in range(out.shape[0]):
        for i in range(4):
            out[k, i] = ((t_s + dt_s * k) / period_s + offsets[i]) % 1.0 < duty
