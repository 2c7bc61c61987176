"""The locomotion controller's joint torques for one tick, compiled (`quadcal.jit`).

Stance legs: τ_i = −J_iᵀ Rᵀ f_i (eq. 2.18; f_i is the ground-reaction force ON the foot that the MPC plans,
world frame, so the leg pushes with −f_i). Swing legs: eq. 2.21 on the Bezier reference (`swing`), with the
reference moved into the base frame: p_d,b = Rᵀ (p_ref − p_base), v_d,b = Rᵀ (v_ref − v_base) − ω_b × p_d,b.
"""

from __future__ import annotations

import numpy as np

from quadcal.control.swing import swing_reference, task_space_pd_torque
from quadcal.jit import njit


@njit
def leg_torques(stance: np.ndarray, swing_start_world_m: np.ndarray, swing_end_world_m: np.ndarray,
                swing_height_m: float, swing_progress: np.ndarray, swing_duration_s: float, rot: np.ndarray,
                base_pos_world_m: np.ndarray, base_vel_world_m_s: np.ndarray, omega_base_rad_s: np.ndarray,
                jac_base: np.ndarray, feet_base_m: np.ndarray, feet_vel_base_m_s: np.ndarray,
                feet_world_m: np.ndarray, kp_n_per_m: np.ndarray, kd_n_s_per_m: np.ndarray,
                forces_world_n: np.ndarray, tau_out: np.ndarray, foot_des_world_out: np.ndarray) -> None:
    """Joint torques (12,) into tau_out and each foot's desired world position (4, 3) into foot_des_world_out
    (the swing reference; a stance foot's own position). rot: base → world."""
    wx, wy, wz = omega_base_rad_s[0], omega_base_rad_s[1], omega_base_rad_s[2]
    for leg in range(4):
        jac = jac_base[leg]
        if stance[leg]:
            foot_des_world_out[leg] = feet_world_m[leg]
            f_base = rot.T @ forces_world_n[leg]
            for j in range(3):
                tau_out[3 * leg + j] = -(jac[0, j] * f_base[0] + jac[1, j] * f_base[1] + jac[2, j] * f_base[2])
        else:
            p_ref, v_ref = swing_reference(swing_start_world_m[leg:leg + 1], swing_end_world_m[leg:leg + 1],
                                           swing_height_m, swing_progress[leg:leg + 1], swing_duration_s)
            foot_des_world_out[leg] = p_ref[0]
            p_des = rot.T @ (p_ref[0] - base_pos_world_m)
            v_des = rot.T @ (v_ref[0] - base_vel_world_m_s)
            v_des[0] -= wy * p_des[2] - wz * p_des[1]
            v_des[1] -= wz * p_des[0] - wx * p_des[2]
            v_des[2] -= wx * p_des[1] - wy * p_des[0]
            tau_out[3 * leg:3 * leg + 3] = task_space_pd_torque(jac, p_des, feet_base_m[leg], v_des,
                                                                feet_vel_base_m_s[leg], kp_n_per_m, kd_n_s_per_m)
