"""Swing feet: the Raibert-style foothold (thesis eq. 2.20), a Bezier swing path, and the task-space PD
that tracks it (eq. 2.21)."""

from __future__ import annotations

import numpy as np


def foothold_world(p_hip_ground_world_m: np.ndarray, v_com_world_m_s: np.ndarray, v_des_world_m_s: np.ndarray,
                   stance_duration_s: float, k_velocity_s: float = 0.03) -> np.ndarray:
    """p_d = p_hip + v Δt/2 + k (v − v_des) in the ground plane, for (4, 3) hip projections (eq. 2.20).

    The velocity-error term is the usual capture-point correction that steps toward a disturbance.
    """
    step = v_com_world_m_s * stance_duration_s / 2 + k_velocity_s * (v_com_world_m_s - v_des_world_m_s)
    out = np.array(p_hip_ground_world_m, dtype=float)
    out[..., 0:2] += step[0:2]
    return out


def _smoothstep(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cubic Bezier with control points (0, 0, 1, 1): s(u) = 3u² − 2u³ and ds/du."""
    return 3 * u * u - 2 * u ** 3, 6 * u * (1 - u)


def swing_reference(p_start_m: np.ndarray, p_end_m: np.ndarray, height_m: float, progress: np.ndarray,
                    duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity (world) along a swing from p_start to p_end, progress u ∈ [0, 1] per foot.

    Horizontal: p_start + (p_end − p_start) s(u). Vertical: a Bezier rise to the apex
    max(z_start, z_end) + height over the first half, and a Bezier fall onto z_end over the second.
    Inputs (k, 3) and (k,); outputs (k, 3) each.
    """
    u = np.clip(np.asarray(progress, dtype=float), 0.0, 1.0)
    s, ds = _smoothstep(u)
    delta = p_end_m - p_start_m
    pos = p_start_m + delta * s[:, None]
    vel = delta * (ds / duration_s)[:, None]
    apex = np.maximum(p_start_m[:, 2], p_end_m[:, 2]) + height_m
    first = u < 0.5
    u_half = np.where(first, 2 * u, 2 * u - 1)
    sh, dsh = _smoothstep(u_half)
    z_from = np.where(first, p_start_m[:, 2], apex)
    z_to = np.where(first, apex, p_end_m[:, 2])
    pos[:, 2] = z_from + (z_to - z_from) * sh
    vel[:, 2] = (z_to - z_from) * dsh * 2 / duration_s
    return pos, vel


def task_space_pd_torque(jacobian_base: np.ndarray, p_des_base_m: np.ndarray, p_base_m: np.ndarray,
                         v_des_base_m_s: np.ndarray, v_base_m_s: np.ndarray, kp_n_per_m: np.ndarray,
                         kd_n_s_per_m: np.ndarray) -> np.ndarray:
    """τ = Jᵀ (K_p (p_d − p) + K_d (v_d − v)) for one leg, base frame (eq. 2.21)."""
    force = kp_n_per_m * (p_des_base_m - p_base_m) + kd_n_s_per_m * (v_des_base_m_s - v_base_m_s)
    return jacobian_base.T @ force
