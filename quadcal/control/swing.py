"""Swing feet: the Raibert-style foothold (thesis eq. 2.20), a Bezier swing path, and the task-space PD
that tracks it (eq. 2.21)."""

from __future__ import annotations

import numpy as np

from quadcal.jit import njit


@njit
def foothold_world(p_hip_ground_world_m: np.ndarray, v_com_world_m_s: np.ndarray, v_des_world_m_s: np.ndarray,
                   stance_duration_s: float, k_velocity_s: float = 0.03) -> np.ndarray:
    """p_d = p_hip + v Δt/2 + k (v − v_des) in the ground plane, for (4, 3) hip projections (eq. 2.20).

    The velocity-error term is the usual capture-point correction that steps toward a disturbance.
    """
    out = p_hip_ground_world_m.copy()
    for a in range(2):
        step = v_com_world_m_s[a] * stance_duration_s / 2 + k_velocity_s * (v_com_world_m_s[a] - v_des_world_m_s[a])
        out[:, a] += step
    return out


@njit
def swing_reference(p_start_m: np.ndarray, p_end_m: np.ndarray, height_m: float, progress: np.ndarray,
                    duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity (world) along a swing from p_start to p_end, progress u ∈ [0, 1] per foot.

    With the cubic Bezier s(u) = 3u² − 2u³ (control points 0, 0, 1, 1), s'(u) = 6u(1 − u):
    horizontal p_start + (p_end − p_start) s(u); vertical a Bezier rise to the apex
    max(z_start, z_end) + height over the first half and a Bezier fall onto z_end over the second.
    Inputs (k, 3) and (k,); outputs (k, 3) each. Compiled (`quadcal.jit`): it runs every control tick.
    """
    k = p_start_m.shape[0]
    pos, vel = np.empty((k, 3)), np.empty((k, 3))
    for i in range(k):
        u = min(max(progress[i], 0.0), 1.0)
        s, ds = 3 * u * u - 2 * u ** 3, 6 * u * (1 - u)
        for a in range(2):
            delta = p_end_m[i, a] - p_start_m[i, a]
            pos[i, a] = p_start_m[i, a] + delta * s
            vel[i, a] = delta * (ds / duration_s)
        apex = max(p_start_m[i, 2], p_end_m[i, 2]) + height_m
        if u < 0.5:
            u_half, z_from, z_to = 2 * u, p_start_m[i, 2], apex
        else:
            u_half, z_from, z_to = 2 * u - 1, apex, p_end_m[i, 2]
        sh, dsh = 3 * u_half * u_half - 2 * u_half ** 3, 6 * u_half * (1 - u_half)
        pos[i, 2] = z_from + (z_to - z_from) * sh
        vel[i, 2] = (z_to - z_from) * dsh * 2 / duration_s
    return pos, vel


@njit
def task_space_pd_torque(jacobian_base: np.ndarray, p_des_base_m: np.ndarray, p_base_m: np.ndarray,
                         v_des_base_m_s: np.ndarray, v_base_m_s: np.ndarray, kp_n_per_m: np.ndarray,
                         kd_n_s_per_m: np.ndarray) -> np.ndarray:
    """τ = Jᵀ (K_p (p_d − p) + K_d (v_d − v)) for one leg, base frame (eq. 2.21)."""
    force = kp_n_per_m * (p_des_base_m - p_base_m) + kd_n_s_per_m * (v_des_base_m_s - v_base_m_s)
    tau = np.zeros(3)
    for j in range(3):
        for a in range(3):
            tau[j] += jacobian_base[a, j] * force[a]
    return tau
