"""Hand-designed (not yet dynamically feasible) motions that seed reference generation (thesis §3.6.1).

Each design gives configurations q_0..q_{T+1} (T+2, 18) and, per step t (the step producing q_{t+2}),
which contacts carry load (T, n_c). Foot order FR, FL, RR, RL; nominal feet under the hips of the A1
(FACTS §1: hips at ±0.1805, ±0.047; hip-to-thigh 0.0838), body height 0.28 m by default.
"""

from dataclasses import dataclass

import numpy as np

from quadcal.cimpc.model import BODY_POS, N_FEET, N_Q, foot_slice
from quadcal.constants import GRAVITY_M_S2

FOOT_X_M = np.array([0.18, 0.18, -0.18, -0.18])
FOOT_Y_M = np.array([-0.13, 0.13, -0.13, 0.13])


@dataclass(frozen=True)
class Design:
    """Seed configurations (T+2, 18), active contacts per step (T, n_c), periodicity and optional
    normal-force targets (T, n_c) for contacts whose load is not an even share of the weight."""

    q: np.ndarray
    active: np.ndarray
    periodic: bool
    stride_x_m: float = 0.0
    normal_targets_n: np.ndarray | None = None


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


def _smoothstep(s: np.ndarray) -> np.ndarray:
    """3s² − 2s³ on [0, 1], clamped (zero slope at both ends)."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def _keyframes(times: np.ndarray, keys: list[tuple[int, np.ndarray]]) -> np.ndarray:
    """Smoothstep interpolation between (knot, value) keyframes, held before the first and after the last."""
    out = np.empty((times.size, keys[0][1].size))
    for t in times:
        value = keys[0][1]
        for (k0, v0), (k1, v1) in zip(keys[:-1], keys[1:]):
            if k0 <= t:
                value = v0 + (v1 - v0) * _smoothstep(np.array((t - k0) / max(k1 - k0, 1)))
        out[t] = value
    return out


def _swing(start_m: np.ndarray, end_m: np.ndarray, lift_m: float, s: np.ndarray) -> np.ndarray:
    """Foot path for s ∈ [0, 1] that climbs first and moves across later, so it clears a step edge:
    z rises over the first half and x, y move over the last 60 %, plus a lift_m sin(π s) bump."""
    rise = _smoothstep(s / 0.5)
    move = _smoothstep((s - 0.4) / 0.6)
    path = np.empty((s.size, 3))
    path[:, :2] = start_m[:2] + np.outer(move, end_m[:2] - start_m[:2])
    path[:, 2] = start_m[2] + rise * (end_m[2] - start_m[2]) + lift_m * np.sin(np.pi * np.clip(s, 0.0, 1.0))
    return path


def _crawl(body_keys: list[tuple[int, np.ndarray]], swings: list[tuple[int, int, int, np.ndarray, float]],
           n_configs: int) -> tuple[np.ndarray, np.ndarray]:
    """Configurations for a body keyframe motion with one-foot-at-a-time swings.

    swings: (foot, first knot, last knot, landing position, lift); returns q (n, 18) and the foot
    phase per configuration (n, 4): 0 stance before, 1 swinging, 2 stance after its swing."""
    times = np.arange(n_configs)
    q = np.zeros((n_configs, N_Q))
    q[:, :6] = _keyframes(times, body_keys)
    feet = np.tile(standing_configuration(0.0)[6:].reshape(N_FEET, 3), (n_configs, 1, 1))
    phase = np.zeros((n_configs, N_FEET), dtype=int)
    for foot, first, last, landing, lift in swings:
        start = feet[first, foot].copy()
        s = (times - first) / (last - first)
        feet[:, foot] = np.where((s >= 1.0)[:, None], landing, feet[:, foot])
        inside = (s > 0.0) & (s < 1.0)
        feet[inside, foot] = _swing(start, landing, lift, s[inside])
        phase[inside, foot] = 1
        phase[s >= 1.0, foot] = 2
    q[:, 6:] = feet.reshape(n_configs, 12)
    return q, phase


def box_climb(step_height_m: float = 0.2, step_edge_x_m: float = 0.25, height_m: float = 0.28) -> Design:
    """Front feet onto a box one at a time (the CoM shifting over the support triangle first), then the
    body leans forward, up and nose-up over the box; ends in a held static pose (thesis §3.6.5)."""
    top_x = step_edge_x_m + 0.1
    land_fr = np.array([top_x, FOOT_Y_M[0], step_height_m])
    land_fl = np.array([top_x, FOOT_Y_M[1], step_height_m])
    left_back = np.array([-0.04, 0.04, height_m, 0.0, 0.0, 0.0])
    right = np.array([0.0, -0.04, height_m, 0.0, 0.0, 0.0])
    lean = np.array([0.1, 0.0, height_m + 0.08, 0.0, -0.25, 0.0])
    body = [(0, np.array([0.0, 0.0, height_m, 0.0, 0.0, 0.0])), (2, np.array([0.0, 0.0, height_m, 0.0, 0.0, 0.0])),
            (12, left_back), (28, left_back), (38, right), (52, right), (68, lean)]
    swings = [(0, 16, 26, land_fr, 0.06), (1, 40, 50, land_fl, 0.06)]
    n = 76
    q, phase = _crawl(body, swings, n)
    return Design(q, phase[2:] != 1, periodic=False)


def wall_lean(wall_x_m: float = 0.25, foot_height_m: float = 0.2, press_n: float = 15.0,
              height_m: float = 0.28, weight_n: float = (13.5 + 4 * 0.2) * GRAVITY_M_S2) -> Design:
    """Both front feet onto a wall at x = wall_x, one at a time, then the body leans back on the rear feet
    and pitches nose-up against the wall; ends in a held static pose (thesis §3.6.6: the support shifts
    from the ground to the wall).

    The CoM first shifts back-left over FL, RR, RL and FR goes to the wall; it then moves back between
    the rear feet, where RR, RL and the pressing FR (pitch moment 0.2 m · press plus the wall's vertical
    friction) hold it while FL goes to the wall. Contacts are the four ground contacts followed by the
    four wall contacts (`surfaces.wall`); a front foot's wall contact is loaded (target press_n) once it is
    there. The ground contacts' normal-force targets share weight_n, the model's total weight
    (m_b + 4 m_f) g (default: the default centroidal parameters); they only regularize the optimization."""
    on_wall_fr = np.array([wall_x_m, FOOT_Y_M[0], foot_height_m])
    on_wall_fl = np.array([wall_x_m, FOOT_Y_M[1], foot_height_m])
    start = np.array([0.0, 0.0, height_m, 0.0, 0.0, 0.0])
    back_left = np.array([-0.05, 0.04, height_m, 0.0, 0.0, 0.0])
    back = np.array([-0.11, 0.0, height_m, 0.0, -0.05, 0.0])
    lean = np.array([-0.11, 0.0, height_m + 0.02, 0.0, -0.15, 0.0])
    body = [(0, start), (2, start), (14, back_left), (28, back_left), (40, back), (56, back), (68, lean)]
    n = 76
    q, phase = _crawl(body, [(0, 16, 26, on_wall_fr, 0.04), (1, 42, 52, on_wall_fl, 0.04)], n)
    active = np.zeros((n - 2, 2 * N_FEET), dtype=bool)
    active[:, :N_FEET] = phase[2:] == 0
    active[:, N_FEET:] = phase[2:] == 2
    ground_loaded = active[:, :N_FEET].sum(axis=1, keepdims=True)
    normal = np.zeros(active.shape)
    normal[:, :N_FEET] = np.where(active[:, :N_FEET], weight_n / ground_loaded, 0.0)
    normal[:, N_FEET:] = np.where(active[:, N_FEET:], press_n, 0.0)
    return Design(q, active, periodic=False, normal_targets_n=normal)
