"""Gait scheduler: a phase per foot from one gait counter (thesis §2.2.4).

Leg i's phase is φ_i = (t / T + offset_i) mod 1; it is in stance for φ_i < duty and in swing after.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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

    def phases(self, t_s: float | np.ndarray) -> np.ndarray:
        """φ_i for each time: shape (..., 4)."""
        t = np.asarray(t_s, dtype=float)[..., None]
        return np.mod(t / self.gait.period_s + self.offsets, 1.0)

    def at(self, t_s: float) -> GaitPhase:
        g = self.gait
        phi = self.phases(t_s)
        stance = phi < g.duty
        swing_frac = 1.0 - g.duty
        stance_prog = np.where(stance, phi / g.duty, 0.0)
        swing_prog = np.where(stance, 0.0, (phi - g.duty) / swing_frac) if swing_frac > 0 else np.zeros(4)
        return GaitPhase(stance, stance_prog, swing_prog, g.duty * g.period_s, swing_frac * g.period_s)

    def contact_schedule(self, t_s: float, horizon: int, dt_s: float) -> np.ndarray:
        """(N, 4) stance flags at t, t + dt, …, t + (N−1) dt (the MPC's steps)."""
        times = t_s + dt_s * np.arange(horizon)
        return self.phases(times) < self.gait.duty
