"""The convex MPC's per-tick arithmetic, compiled (`quadcal.jit`): the QP's changing values from the
linearization points and the measured state, and the plan from OSQP's solution.

The maths is that of `srb_model.SrbModel.trapezoidal` (the numpy reference the tests compare with) and of
`convex_mpc`'s docstring; which entries and rows change comes from `convex_mpc._QpLayout`, as flat indices.
State x = [Θ, r, ω, v, ρ] (nx = 12 + n_w), input u = [f_FR, f_FL, f_RR, f_RL, τ_w] (nu = 12 + n_w).
"""

from __future__ import annotations

import math

import numpy as np

from quadcal.jit import njit

ROWS_PER_FOOT = 5  # f_z box, f_x ∓ μ f_z, f_y ∓ μ f_z


@njit
def reference_states(ref_rpy_rad: np.ndarray, ref_com_world_m: np.ndarray, ref_ang_vel_world: np.ndarray,
                     ref_lin_vel_world: np.ndarray, yaw0_rad: float, roll_offset_rad: float,
                     out: np.ndarray) -> None:
    """x^ref (N, nx) for x_1 … x_N: yaw unwrapped to within π of ψ_0, roll + roll_offset (eq. 2.19: K_φ ρ_x),
    ρ^ref = 0."""
    out[:] = 0.0
    for k in range(out.shape[0]):
        for a in range(3):
            out[k, a] = ref_rpy_rad[k, a]
            out[k, 3 + a] = ref_com_world_m[k, a]
            out[k, 6 + a] = ref_ang_vel_world[k, a]
            out[k, 9 + a] = ref_lin_vel_world[k, a]
        out[k, 2] = yaw0_rad + (out[k, 2] - yaw0_rad + math.pi) % (2 * math.pi) - math.pi
        out[k, 0] += roll_offset_rad


@njit
def dynamics_values(yaw_rad: np.ndarray, feet_rel_com_world_m: np.ndarray, dt_s: float,
                    inertia_inv_base: np.ndarray, wheel_axes_in_base: np.ndarray, mass_kg: float,
                    e_idx: np.ndarray, f_idx: np.ndarray, g_idx: np.ndarray, out: np.ndarray,
                    f_first: np.ndarray) -> None:
    """E_k (all k), −F_k (k ≥ 1) and −G_k (all k) at the pattern's flat indices, each block step-major, into
    out; the whole F_0 into f_first (its x_0 terms go to the bounds).

    E = I − A dt/2, F = I + A dt/2, G = B dt at yaw ψ_k and feet p_i (relative to the CoM, world):
        A[Θ, ω] = R_zᵀ,  A[r, v] = I,
        B[v, f_i] = I/m,  B[ω, f_i] = R_z I_B⁻¹ R_zᵀ [p_i]×,  B[ω, τ_w] = −R_z I_B⁻¹ Wᵀ,  B[ρ, τ_w] = I.
    """
    n = yaw_rad.shape[0]
    n_w = wheel_axes_in_base.shape[0]
    nx = 12 + n_w
    half_dt = 0.5 * dt_s
    e = np.zeros((nx, nx))
    f = np.zeros((nx, nx))
    g = np.zeros((nx, nx))  # nu = nx
    for i in range(nx):
        e[i, i] = f[i, i] = 1.0
    for a in range(3):
        e[3 + a, 9 + a], f[3 + a, 9 + a] = -half_dt, half_dt
        for leg in range(4):
            g[9 + a, 3 * leg + a] = dt_s / mass_kg
    for w in range(n_w):
        g[12 + w, 12 + w] = dt_s
    e_flat, f_flat, g_flat = e.reshape(nx * nx), f.reshape(nx * nx), g.reshape(nx * nx)
    rz = np.zeros((3, 3))
    rz[2, 2] = 1.0
    rz_inv_inertia = np.empty((3, 3))  # R_z I_B⁻¹
    torque_yaw = np.empty((3, 3))  # R_zᵀ [p_i]×
    n_e, n_f, n_g = e_idx.shape[0], f_idx.shape[0], g_idx.shape[0]
    f_row0, g_row0 = n * n_e, n * n_e + (n - 1) * n_f
    for k in range(n):
        c, s = math.cos(yaw_rad[k]), math.sin(yaw_rad[k])
        rz[0, 0], rz[0, 1], rz[1, 0], rz[1, 1] = c, -s, s, c
        for a in range(3):
            for b in range(3):
                e[a, 6 + b], f[a, 6 + b] = -half_dt * rz[b, a], half_dt * rz[b, a]
                rz_inv_inertia[a, b] = (rz[a, 0] * inertia_inv_base[0, b] + rz[a, 1] * inertia_inv_base[1, b]
                                        + rz[a, 2] * inertia_inv_base[2, b])
        for leg in range(4):
            px, py, pz = (feet_rel_com_world_m[k, leg, 0], feet_rel_com_world_m[k, leg, 1],
                          feet_rel_com_world_m[k, leg, 2])
            for a in range(3):  # row a of R_zᵀ [p]×, [p]× = [[0, −pz, py], [pz, 0, −px], [−py, px, 0]]
                r0, r1, r2 = rz[0, a], rz[1, a], rz[2, a]
                torque_yaw[a, 0] = r1 * pz - r2 * py
                torque_yaw[a, 1] = -r0 * pz + r2 * px
                torque_yaw[a, 2] = r0 * py - r1 * px
            for a in range(3):
                for b in range(3):
                    g[6 + a, 3 * leg + b] = dt_s * (rz_inv_inertia[a, 0] * torque_yaw[0, b]
                                                    + rz_inv_inertia[a, 1] * torque_yaw[1, b]
                                                    + rz_inv_inertia[a, 2] * torque_yaw[2, b])
        for w in range(n_w):
            for a in range(3):
                g[6 + a, 12 + w] = -dt_s * (rz_inv_inertia[a, 0] * wheel_axes_in_base[w, 0]
                                            + rz_inv_inertia[a, 1] * wheel_axes_in_base[w, 1]
                                            + rz_inv_inertia[a, 2] * wheel_axes_in_base[w, 2])
        for j in range(n_e):
            out[k * n_e + j] = e_flat[e_idx[j]]
        if k == 0:
            f_first[:, :] = f
        else:
            for j in range(n_f):
                out[f_row0 + (k - 1) * n_f + j] = -f_flat[f_idx[j]]
        for j in range(n_g):
            out[g_row0 + k * n_g + j] = -g_flat[g_idx[j]]


@njit
def bounds_and_cost(contact: np.ndarray, force_lower: np.ndarray, force_upper: np.ndarray, force_row0: int,
                    rho0_nms: np.ndarray, momentum_max_nms: np.ndarray, momentum_drain_nms: np.ndarray,
                    momentum_row0: int, x_ref: np.ndarray, origin: np.ndarray, q_weights: np.ndarray,
                    lower: np.ndarray, upper: np.ndarray, q: np.ndarray) -> None:
    """The QP's changing bounds and linear cost, in place.

    Force rows of stance feet get the normal-force box and pyramid bounds, swing feet 0 (eq. 2.17d); wheel
    momentum |ρ_{k+1}| ≤ max(ρ_max, |ρ_0| − drain_k) (an over-limit start comes back as fast as allowed);
    q = Q (origin − x^ref) on the state variables (the cost's linear term in the local frame).
    """
    n, nx = x_ref.shape
    n_w = rho0_nms.shape[0]
    for k in range(n):
        for leg in range(4):
            row = force_row0 + ROWS_PER_FOOT * (4 * k + leg)
            on = contact[k, leg]
            for j in range(ROWS_PER_FOOT):
                lower[row + j] = force_lower[j] if on else 0.0
                upper[row + j] = force_upper[j] if on else 0.0
        for w in range(n_w):
            bound = max(momentum_max_nms[w], abs(rho0_nms[w]) - momentum_drain_nms[k])
            lower[momentum_row0 + k * n_w + w], upper[momentum_row0 + k * n_w + w] = -bound, bound
        for j in range(nx):
            q[k * nx + j] = (origin[j] - x_ref[k, j]) * q_weights[j]


@njit
def tick_values(x0: np.ndarray, feet_rel_com_world_m: np.ndarray, contact: np.ndarray, ref_rpy_rad: np.ndarray,
                ref_com_world_m: np.ndarray, ref_ang_vel_world: np.ndarray, ref_lin_vel_world: np.ndarray,
                roll_offset_rad: float, dt_s: float, inertia_inv_base: np.ndarray, wheel_axes_in_base: np.ndarray,
                mass_kg: float, e_idx: np.ndarray, f_idx: np.ndarray, g_idx: np.ndarray, gravity_step: np.ndarray,
                force_lower: np.ndarray, force_upper: np.ndarray, force_row0: int, momentum_max_nms: np.ndarray,
                momentum_drain_nms: np.ndarray, momentum_row0: int, q_weights: np.ndarray, x_ref: np.ndarray,
                origin: np.ndarray, dynamic: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                q: np.ndarray) -> bool:
    """Everything one MPC tick changes in the QP, from the measured state x_0 and the horizon's references;
    False (nothing written but x_ref) if an input is not finite.

    x^ref by `reference_states`; the local frame's origin is x_0's yaw and horizontal CoM position; step k is
    linearized at the yaw of x_k (ψ_0 measured, then x^ref); dynamics values by `dynamics_values`; the first
    dynamics rows carry the x_0 terms, E_0 x_1 − G_0 u_0 = h + F_0 (x_0 − origin); bounds and cost by
    `bounds_and_cost`.
    """
    reference_states(ref_rpy_rad, ref_com_world_m, ref_ang_vel_world, ref_lin_vel_world, x0[2], roll_offset_rad,
                     x_ref)
    if not (np.isfinite(x0).all() and np.isfinite(feet_rel_com_world_m).all() and np.isfinite(x_ref).all()):
        return False
    nx, n = x0.shape[0], x_ref.shape[0]
    origin[:] = 0.0
    origin[2:5] = x0[2:5]
    yaw = np.empty(n)
    yaw[0] = x0[2]
    yaw[1:] = x_ref[:-1, 2]
    f_first = np.empty((nx, nx))
    dynamics_values(yaw, feet_rel_com_world_m, dt_s, inertia_inv_base, wheel_axes_in_base, mass_kg, e_idx, f_idx,
                    g_idx, dynamic, f_first)
    for i in range(nx):
        row = gravity_step[i]
        for j in range(nx):
            row += f_first[i, j] * (x0[j] - origin[j])
        lower[i] = upper[i] = row
    bounds_and_cost(contact, force_lower, force_upper, force_row0, x0[12:], momentum_max_nms, momentum_drain_nms,
                    momentum_row0, x_ref, origin, q_weights, lower, upper, q)
    return True


@njit
def clip_to_cone(forces_n: np.ndarray, contact: np.ndarray, mu: float, fz_min_n: float, fz_max_n: float,
                 out: np.ndarray) -> None:
    """(N, 4, 3) forces with f_z in [f_min, f_max] (0 on swing feet) and |f_x|, |f_y| ≤ μ f_z: removes the
    solver-tolerance violations of the friction pyramid and the normal-force box."""
    for k in range(forces_n.shape[0]):
        for leg in range(4):
            fz = min(max(forces_n[k, leg, 2], fz_min_n), fz_max_n) if contact[k, leg] else 0.0
            limit = mu * fz
            out[k, leg, 0] = min(max(forces_n[k, leg, 0], -limit), limit)
            out[k, leg, 1] = min(max(forces_n[k, leg, 1], -limit), limit)
            out[k, leg, 2] = fz


@njit
def plan_from_solution(z: np.ndarray, contact: np.ndarray, mu: float, fz_min_n: float, fz_max_n: float,
                       torque_max_nm: float, origin: np.ndarray, forces_out: np.ndarray, wheel_torque_out: np.ndarray,
                       states_out: np.ndarray) -> None:
    """The plan from z = [x_1 … x_N (local frame), u_0 … u_{N−1}]: forces within the cone, wheel torques
    within ±τ_max, states back in the world frame (+ origin)."""
    n, nx = states_out.shape
    nu = 12 + wheel_torque_out.shape[1]
    u0 = n * nx
    raw = np.empty((n, 4, 3))
    for k in range(n):
        for j in range(nx):
            states_out[k, j] = z[k * nx + j] + origin[j]
        for leg in range(4):
            for a in range(3):
                raw[k, leg, a] = z[u0 + k * nu + 3 * leg + a]
        for w in range(wheel_torque_out.shape[1]):
            wheel_torque_out[k, w] = min(max(z[u0 + k * nu + 12 + w], -torque_max_nm), torque_max_nm)
    clip_to_cone(raw, contact, mu, fz_min_n, fz_max_n, forces_out)
