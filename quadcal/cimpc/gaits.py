"""Hand-designed (not yet dynamically feasible) motions that seed reference generation (thesis §3.6.1).

Each design gives configurations q_0..q_{T+1} (T+2, 18) and, per step t (the step producing q_{t+2}),
which contacts carry load (T, n_c). Foot order FR, FL, RR, RL; nominal feet under the hips of the A1
(FACTS §1: hips at ±0.1805, ±0.047; hip-to-thigh 0.0838), body height 0.28 m by default.
"""

from dataclasses import dataclass

import numpy as np

from quadcal.cimpc.model import BODY_POS, N_FEET, N_Q, foot_slice

FOOT_X_M = np.array([0.18, 0.18, -0.18, -0.18])
FOOT_Y_M = np.array([-0.13, 0.13, -0.13, 0.13])


@dataclass(frozen=True)
class Design:
    """Seed configurations (T+2, 18), active contacts per step (T, n_c) and periodicity."""

    q: np.ndarray
    active: np.ndarray
    periodic: bool
    stride_x_m: float = 0.0


def standing_configuration(height_m: float = 0.28, body_x_m: float = 0.0) -> np.ndarray:
    """Level body at height over feet on z = 0 at the nominal stance."""
    q = np.zeros(N_Q)
    q[BODY_POS] = (body_x_m, 0.0, height_m)
    for i in range(N_FEET):
        q[foot_slice(i)] = (body_x_m + FOOT_X_M[i], FOOT_Y_M[i], 0.0)
    return q


def stand(n_knots: int = 8, height_m: float = 0.28) -> Design:
    """Constant standing pose with all four contacts loaded."""
    q = np.tile(standing_configuration(height_m), (n_knots + 2, 1))
    return Design(q, np.ones((n_knots, N_FEET), dtype=bool), periodic=True)


def trot(dt_s: float = 0.05, cycle_s: float = 0.8, speed_m_s: float = 0.0, clearance_m: float = 0.08,
         height_m: float = 0.28) -> Design:
    """Trot: FR+RL swing in the first half cycle, FL+RR in the second, body at constant speed.

    With k the step within a foot's cycle (swing for k < n/2) and c its completed cycles, the foot is at
    x = x_hip(c) − L/4 + L (1 − cos(π min(k, n/2) / (n/2)))/2 and z = clearance sin(2π k / n) in swing,
    where L = speed · cycle is the stride, so stance is centred under the hip.
    """
    n = int(round(cycle_s / dt_s))
    half = n // 2
    stride = speed_m_s * cycle_s
    q = np.zeros((n + 2, N_Q))
    foot_z = np.zeros((n + 2, N_FEET))
    for t in range(n + 2):
        q[t] = standing_configuration(height_m, body_x_m=speed_m_s * t * dt_s)
        for i in range(N_FEET):
            phase_start = 0 if i in (0, 3) else half
            k = (t - phase_start) % n
            cycles = (t - phase_start) // n
            swing = min(k, half) / half
            hip_x = FOOT_X_M[i] + speed_m_s * dt_s * (phase_start + cycles * n)
            q[t, foot_slice(i).start] = hip_x - 0.25 * stride + 0.5 * stride * (1.0 - np.cos(np.pi * swing))
            foot_z[t, i] = clearance_m * np.sin(np.pi * swing) if k < half else 0.0
    q[:, 8::3] = foot_z
    return Design(q, foot_z[2:] <= 0.0, periodic=True, stride_x_m=stride)
