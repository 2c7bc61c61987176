"""Centroidal configurations from a full robot state (for driving the policy from MuJoCo or hardware).

The policy needs the pair (q_{k−1}, q_k) one reference step h apart. From a measured state at one
instant, q_k is the configuration and q_{k−1} = q_k − h q̇ is the constant-velocity back-step, with the
Euler-angle rates θ̇ = E(θ)⁻¹ ω_body of the Z-Y-X convention (quadcal.rotations).
"""

import numpy as np

from quadcal.cimpc.model import BODY_POS, BODY_RPY, FEET, N_FEET, N_Q
from quadcal.rotations import quat_wxyz_to_rpy


def configuration(base_position_world_m: np.ndarray, base_quat_wxyz: np.ndarray,
                  feet_position_world_m: np.ndarray) -> np.ndarray:
    """q (18) from the base (CoM) position, its orientation (w, x, y, z) and the feet (4, 3) in FR, FL,
    RR, RL order, all in the world frame."""
    q = np.empty(N_Q)
    q[BODY_POS] = base_position_world_m
    q[BODY_RPY] = quat_wxyz_to_rpy(np.asarray(base_quat_wxyz, dtype=float) / np.linalg.norm(base_quat_wxyz))
    q[FEET] = np.asarray(feet_position_world_m, dtype=float).reshape(N_FEET * 3)
    return q


def euler_rates(rpy_rad: np.ndarray, omega_body_rad_s: np.ndarray) -> np.ndarray:
    """θ̇ (roll, pitch, yaw rates) from the body-frame angular velocity: ω_b = E(θ) θ̇ with
    E = [[1, 0, −sϑ], [0, cφ, sφ cϑ], [0, −sφ, cφ cϑ]] (Z-Y-X); singular at pitch ±π/2."""
    roll, pitch = rpy_rad[0], rpy_rad[1]
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    e = np.array([[1.0, 0.0, -sp], [0.0, cr, sr * cp], [0.0, -sr, cr * cp]])
    return np.linalg.solve(e, omega_body_rad_s)


def previous_configuration(q_now: np.ndarray, base_velocity_world_m_s: np.ndarray,
                           omega_body_rad_s: np.ndarray, feet_velocity_world_m_s: np.ndarray,
                           dt_s: float) -> np.ndarray:
    """q_{k−1} = q_k − h q̇ for the policy's (q_prev, q_now) pair."""
    q_dot = np.empty(N_Q)
    q_dot[BODY_POS] = base_velocity_world_m_s
    q_dot[BODY_RPY] = euler_rates(q_now[BODY_RPY], omega_body_rad_s)
    q_dot[FEET] = np.asarray(feet_velocity_world_m_s, dtype=float).reshape(N_FEET * 3)
    return q_now - dt_s * q_dot
