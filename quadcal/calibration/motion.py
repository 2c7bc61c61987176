"""Smooth joint-space moves for the joint position controller (thesis Algorithm 1, jointPositionControl).

q(t) = q_a + (q_b − q_a)·s(τ), τ = (t − t₀)/T, s = 3τ² − 2τ³: zero velocity at both ends, so feet are set down
and lifted without a jolt.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class JointMove:
    q_from_rad: np.ndarray
    q_to_rad: np.ndarray
    t_start_s: float
    duration_s: float

    @property
    def t_end_s(self) -> float:
        return self.t_start_s + self.duration_s

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(q_des, dq_des) at time t; holds q_to after the end."""
        tau = float(np.clip((t_s - self.t_start_s) / self.duration_s, 0.0, 1.0))
        s, ds = 3 * tau ** 2 - 2 * tau ** 3, (6 * tau - 6 * tau ** 2) / self.duration_s
        delta = self.q_to_rad - self.q_from_rad
        return self.q_from_rad + s * delta, ds * delta
