"""Structured solver for the convex MPC: OSQP's ADMM on the stage form, its KKT solves by a Riccati recursion.

The QP of `convex_mpc` (local frame), over X_k = x_{k+1} and U_k = u_k, k = 0 … N−1:

    min  Σ_k ½ X_kᵀ Q X_k + q_kᵀ X_k + ½ U_kᵀ R U_k                      (Q, R diagonal)
    s.t. X_k = A_k X_{k−1} + B_k U_k + c_k        (X_{−1} = 0: c_0 carries A_0 x_0)
         l ≤ C U, C X ≤ u:  per stance foot f_z ∈ [f_min, f_max], f_x ∓ μ f_z, f_y ∓ μ f_z ≶ 0 (5 rows);
                            |τ_w| ≤ τ_max; ρ_k within its bounds (per wheel and step)

A_k = I + N_k with N_k sparse (given as fixed (row, col) positions and per-step values). Swing feet's forces
are not variables (the QP fixes them to zero), so step k has 3·(stance feet) + n_w inputs.

Iteration (OSQP, Stellato et al. 2020, eqs. 13-16, on the QP as equilibrated for OSQP: variable scaling D,
row scaling E, cost scale c, written in unscaled variables: σ_i = σ / (c D_i²), ρ_i = ρ_row E_i² / c):
    (w̃, ν̃) = argmin ½ wᵀPw + qᵀw + ½‖w − wᵏ‖²_Σ + ½‖Cw − zᵏ + Ρ⁻¹yᵏ‖²_Ρ  s.t. the dynamics
    wᵏ⁺¹ = α w̃ + (1 − α) wᵏ,   ζ = α C w̃ + (1 − α) zᵏ
    zᵏ⁺¹ = Π_[l,u](ζ + Ρ⁻¹ yᵏ),   yᵏ⁺¹ = yᵏ + Ρ (ζ − zᵏ⁺¹),   νᵏ⁺¹ = α ν̃ + (1 − α) νᵏ
The dynamics are equality rows kept exact in the x-update (OSQP's equality rows with ρ → ∞, whose dual update
is then exactly the relaxation of ν); ν are their multipliers (the costates). The x-update is a stage LQR
solved by a backward Riccati recursion (`factorize`, once per ρ) and a backward/forward sweep (`riccati_solve`,
once per iteration). Stopping tests (primal and dual residuals, duality gap), ρ adaptation and the
primal-infeasibility certificate are OSQP's, on the equilibrated QP (the dynamics rows with unit scaling).
The QP is never unbounded (every input is boxed and x_0 fixed), so there is no dual-infeasibility test.
A tick costs one factorization (more only if ρ adapts) and one sweep per iteration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadcal.jit import njit

ROWS_PER_FOOT = 5
N_LEGS = 4
N_FORCES = 12
N_BASE = 12
# A_d − I of the SRB model (`srb_model.SrbModel.discrete`): Θ ← ω (dt R_zᵀ, its 5 non-zeros), r ← v (dt I).
A_OFF_ROWS = np.array([0, 0, 1, 1, 2, 3, 4, 5], dtype=np.intp)
A_OFF_COLS = np.array([6, 7, 6, 7, 8, 9, 10, 11], dtype=np.intp)
G_PER_COLUMN = 4  # non-zeros of each input's column of G = B dt: three ω rows and one v (or ρ) row

SOLVED, MAX_ITER, PRIMAL_INFEASIBLE, NUMERICAL_FAILURE = 1, 2, 3, 4
STATUS_TEXT = {SOLVED: "solved", MAX_ITER: "maximum iterations reached",
               PRIMAL_INFEASIBLE: "primal infeasible", NUMERICAL_FAILURE: "non-finite or indefinite KKT"}


@dataclass(frozen=True)
class AdmmSettings:
    """OSQP's settings of the same names (`check_termination`: iterations between stopping tests).

    eps and rho: exact dynamics let the residual tests pass one iteration after a warm start while the forces
    are still about 0.2 N off; a small relative part keeps the first-step force error within OSQP's at eps 1e-3.
    Chosen on benchmarks/mpc_tick.py's recorded trot, with and without wheels, as the fewest iterations whose
    error stays within OSQP's at eps 1e-3 at the median and p99 (ρ 0.04 needs fewer than OSQP's 0.07 here);
    the benchmark's other recorded sequences check it. adaptive_rho_interval: OSQP 1.x's
    default (25 moved ρ at contact changes to values that slowed the following ticks).
    """

    eps_abs: float = 1e-3
    eps_rel: float = 3e-5
    eps_prim_inf: float = 1e-4
    rho: float = 0.04
    sigma: float = 1e-6
    alpha: float = 1.6
    max_iter: int = 250
    check_termination: int = 1
    adaptive_rho_interval: int = 50
    adaptive_rho_tolerance: float = 5.0
    rho_min: float = 1e-6
    rho_max: float = 1e6
    rho_eq_scale: float = 1e3

    def packed(self) -> tuple[np.ndarray, np.ndarray]:
        """(floats, ints) in the order `admm_solve` reads them."""
        return (np.array([self.eps_abs, self.eps_rel, self.eps_prim_inf, self.sigma, self.alpha, self.rho_min,
                          self.rho_max, self.rho_eq_scale, self.adaptive_rho_tolerance]),
                np.array([self.max_iter, self.check_termination, self.adaptive_rho_interval], dtype=np.intp))


def iterate_size(n: int, nx: int, nu: int, n_w: int) -> int:
    """Length of the flat iterate: [X (N·nx), U (N·nu), z and y of the force rows (2 · N·20), of the torque
    rows (2 · N·n_w), of the momentum rows (2 · N·n_w), ν (N·nx), ρ (1)]."""
    return n * nx + n * nu + 2 * n * N_LEGS * ROWS_PER_FOOT + 4 * n * n_w + n * nx + 1


def input_rows(n_w: int) -> np.ndarray:
    """(nu, 4) rows of G's non-zeros per input column: f_i,a acts on ω (6, 7, 8) and v_a (9 + a), τ_w on ω and ρ_w."""
    rows = np.empty((N_FORCES + n_w, G_PER_COLUMN), dtype=np.intp)
    rows[:, :3] = [6, 7, 8]
    rows[:N_FORCES, 3] = 9 + np.arange(N_FORCES) % 3
    rows[N_FORCES:, 3] = N_BASE + np.arange(n_w)
    return rows


@njit
def stage_dynamics(yaw_rad: np.ndarray, feet_rel_com_world_m: np.ndarray, dt_s: float, inertia_inv_base: np.ndarray,
                   wheel_axes_in_base: np.ndarray, mass_kg: float, gravity_m_s2: float, x0_local: np.ndarray,
                   a_off: np.ndarray, g_vals: np.ndarray, c: np.ndarray) -> None:
    """The explicit zero-order-hold step X_k = A_k X_{k−1} + B_k U_k + c_k at yaw ψ_k and feet p_i, with
    A_k = I + N_k and B_k = (I + N_k/2) G_k: a_off (N, 8) = N_k at (A_OFF_ROWS, A_OFF_COLS), g_vals (N, nu, 4)
    = G_k at `input_rows`, c (N, nx) with c_0 += A_0 x_0.

    `SrbModel.discrete`: A_d = I + A dt, B_d = B dt + A B dt²/2 = (I + A dt/2) B dt, c_d = (I + A dt/2) g dt,
    with G = B dt: G[ω, f_i] = dt R_z I_B⁻¹ R_zᵀ [p_i]×, G[ω, τ_w] = −dt R_z I_B⁻¹ Wᵀ, G[v, f_i] = dt I/m,
    G[ρ, τ_w] = dt I.
    """
    n, nx = c.shape
    n_w = wheel_axes_in_base.shape[0]
    half_dt2 = 0.5 * dt_s * dt_s
    c[:, :] = 0.0
    rz = np.zeros((3, 3))
    rz[2, 2] = 1.0
    m_inv = np.empty((3, 3))  # R_z I_B⁻¹ R_zᵀ
    tmp = np.empty((3, 3))  # R_z I_B⁻¹
    for k in range(n):
        cs, sn = math.cos(yaw_rad[k]), math.sin(yaw_rad[k])
        rz[0, 0], rz[0, 1], rz[1, 0], rz[1, 1] = cs, -sn, sn, cs
        a_off[k, 0], a_off[k, 1], a_off[k, 2], a_off[k, 3] = cs * dt_s, sn * dt_s, -sn * dt_s, cs * dt_s
        a_off[k, 4] = dt_s
        a_off[k, 5] = a_off[k, 6] = a_off[k, 7] = dt_s
        for i in range(3):
            for j in range(3):
                tmp[i, j] = rz[i, 0] * inertia_inv_base[0, j] + rz[i, 1] * inertia_inv_base[1, j] \
                    + rz[i, 2] * inertia_inv_base[2, j]
        for i in range(3):
            for j in range(3):
                m_inv[i, j] = tmp[i, 0] * rz[j, 0] + tmp[i, 1] * rz[j, 1] + tmp[i, 2] * rz[j, 2]
        for leg in range(N_LEGS):
            px, py, pz = feet_rel_com_world_m[k, leg, 0], feet_rel_com_world_m[k, leg, 1], \
                feet_rel_com_world_m[k, leg, 2]
            for i in range(3):  # row i of M [p]×, [p]× = [[0, −pz, py], [pz, 0, −px], [−py, px, 0]]
                g_vals[k, 3 * leg, i] = dt_s * (m_inv[i, 1] * pz - m_inv[i, 2] * py)
                g_vals[k, 3 * leg + 1, i] = dt_s * (-m_inv[i, 0] * pz + m_inv[i, 2] * px)
                g_vals[k, 3 * leg + 2, i] = dt_s * (m_inv[i, 0] * py - m_inv[i, 1] * px)
            for a in range(3):
                g_vals[k, 3 * leg + a, 3] = dt_s / mass_kg
        for w in range(n_w):
            for i in range(3):
                g_vals[k, N_FORCES + w, i] = -dt_s * (tmp[i, 0] * wheel_axes_in_base[w, 0]
                                                      + tmp[i, 1] * wheel_axes_in_base[w, 1]
                                                      + tmp[i, 2] * wheel_axes_in_base[w, 2])
            g_vals[k, N_FORCES + w, 3] = dt_s
        c[k, 11] = -gravity_m_s2 * dt_s
        c[k, 5] = -gravity_m_s2 * half_dt2
    for i in range(nx):
        c[0, i] += x0_local[i]
    for e in range(A_OFF_ROWS.shape[0]):
        c[0, A_OFF_ROWS[e]] += a_off[0, e] * x0_local[A_OFF_COLS[e]]


@njit
def _bt(a_rows: np.ndarray, a_cols: np.ndarray, a_off: np.ndarray, g_rows: np.ndarray, g_vals: np.ndarray, k: int,
        v: np.ndarray, j: int, half: np.ndarray, fresh: bool) -> float:
    """(B_kᵀ v)_j = G_k[:, j]ᵀ (I + N_k/2)ᵀ v; half holds (I + N_k/2)ᵀ v, recomputed if fresh."""
    if fresh:
        half[:] = v
        for e in range(a_rows.shape[0]):
            half[a_cols[e]] += 0.5 * a_off[k, e] * v[a_rows[e]]
    acc = 0.0
    for t in range(g_rows.shape[1]):
        acc += g_vals[k, j, t] * half[g_rows[j, t]]
    return acc


@njit
def factorize(a_rows: np.ndarray, a_cols: np.ndarray, a_off: np.ndarray, g_rows: np.ndarray, g_vals: np.ndarray,
              c: np.ndarray, q_diag: np.ndarray, r_mat: np.ndarray, active: np.ndarray, chol: np.ndarray,
              gain: np.ndarray, pc: np.ndarray, idx: np.ndarray, n_in: np.ndarray) -> bool:
    """Backward Riccati recursion of  min Σ ½ X_kᵀ diag(q_diag_k) X_k + ½ U_kᵀ r_mat_k U_k  s.t. the dynamics,
    U_k restricted to its active entries; False if some H_k is not positive definite.

    P_{N−1} = Q_{N−1};  H_k = R_k + B_kᵀ P_k B_k = L_k L_kᵀ,  Y_k = L_k⁻¹ B_kᵀ P_k A_k,
    P_{k−1} = Q_{k−1} + A_kᵀ P_k A_k − Y_kᵀ Y_k.  A_k = I + N_k and B_k = (I + N_k/2) G_k enter through their
    non-zeros only (Bᵀ P = Gᵀ (I + N/2)ᵀ P, G with 4 non-zeros per column). P stays exactly symmetric, so the
    products are formed row by row (Bᵀ P rather than P B): every inner loop runs along a contiguous row.
    Out: chol (L_k), gain (Y_k, k ≥ 1, (nu, nx) per step, its first n_in rows used), pc (P_k c_k), idx/n_in
    (which inputs are active, how many).
    """
    n, nx = c.shape
    nu = g_vals.shape[1]
    n_off, n_g = a_rows.shape[0], g_rows.shape[1]
    p = np.zeros((nx, nx))
    ht = np.empty((nx, nx))  # (I + N/2)ᵀ P
    pa = np.empty((nx, nx))  # P A
    pbt = np.empty((nu, nx))  # Bᵀ P
    bpbt = np.empty((nu, nx))  # Bᵀ P (I + N/2)
    g = np.empty((nu, nx))  # Bᵀ P A
    for i in range(nx):
        p[i, i] = q_diag[n - 1, i]
    for k in range(n - 1, -1, -1):
        m = 0
        for j in range(nu):
            if active[k, j]:
                idx[k, m] = j
                m += 1
        n_in[k] = m
        for i in range(nx):
            acc = 0.0
            for j in range(nx):
                acc += p[i, j] * c[k, j]
            pc[k, i] = acc
        ht[:, :] = p
        for e in range(n_off):
            r, col, v = a_rows[e], a_cols[e], 0.5 * a_off[k, e]
            for j in range(nx):
                ht[col, j] += v * p[r, j]
        for a in range(m):  # Bᵀ P = Gᵀ (I + N/2)ᵀ P
            j = idx[k, a]
            row = pbt[a]
            row[:] = 0.0
            for t in range(n_g):
                gv, src = g_vals[k, j, t], ht[g_rows[j, t]]
                for i in range(nx):
                    row[i] += gv * src[i]
        bpbt[:m] = pbt[:m]  # Bᵀ P (I + N/2)
        for e in range(n_off):
            r, col, v = a_rows[e], a_cols[e], 0.5 * a_off[k, e]
            for a in range(m):
                bpbt[a, col] += v * pbt[a, r]
        lk = chol[k]
        for a in range(m):
            j = idx[k, a]
            for e in range(a + 1):
                acc = r_mat[k, j, idx[k, e]]
                for t in range(n_g):
                    acc += g_vals[k, j, t] * bpbt[e, g_rows[j, t]]
                lk[a, e] = acc
        for j in range(m):  # Cholesky, in place (lower triangle)
            d = lk[j, j]
            for e in range(j):
                d -= lk[j, e] * lk[j, e]
            if not d > 0.0:
                return False
            d = math.sqrt(d)
            lk[j, j] = d
            for i in range(j + 1, m):
                s = lk[i, j]
                for e in range(j):
                    s -= lk[i, e] * lk[j, e]
                lk[i, j] = s / d
        if k == 0:
            break
        g[:m] = pbt[:m]  # Bᵀ P A
        for e in range(n_off):
            r, col, v = a_rows[e], a_cols[e], a_off[k, e]
            for a in range(m):
                g[a, col] += v * pbt[a, r]
        yk = gain[k]  # Y = L⁻¹ Bᵀ P A, row by row
        for a in range(m):
            row = yk[a]
            row[:] = g[a]
            for e in range(a):
                le, prev = lk[a, e], yk[e]
                for j in range(nx):
                    row[j] -= le * prev[j]
            d = lk[a, a]
            for j in range(nx):
                row[j] /= d
        pa[:, :] = p  # P A
        for e in range(n_off):
            r, col, v = a_rows[e], a_cols[e], a_off[k, e]
            for i in range(nx):
                pa[i, col] += v * p[i, r]
        p[:, :] = pa  # Aᵀ (P A)
        for e in range(n_off):
            r, col, v = a_rows[e], a_cols[e], a_off[k, e]
            for j in range(nx):
                p[col, j] += v * pa[r, j]
        for i in range(nx):  # symmetrize, then − Yᵀ Y + Q (each entry's sum in the same order as its mirror's)
            for j in range(i):
                s = 0.5 * (p[i, j] + p[j, i])
                p[i, j] = s
                p[j, i] = s
        for a in range(m):
            ya = yk[a]
            for i in range(nx):
                v = ya[i]
                row = p[i]
                for j in range(nx):
                    row[j] -= v * ya[j]
        for i in range(nx):
            p[i, i] += q_diag[k - 1, i]
    return True


@njit
def riccati_solve(a_rows: np.ndarray, a_cols: np.ndarray, a_off: np.ndarray, g_rows: np.ndarray, g_vals: np.ndarray,
                  c: np.ndarray, q_diag: np.ndarray, q_lin: np.ndarray, r_lin: np.ndarray, chol: np.ndarray,
                  gain: np.ndarray, pc: np.ndarray, idx: np.ndarray, n_in: np.ndarray, w: np.ndarray,
                  x_out: np.ndarray, u_out: np.ndarray, costate_out: np.ndarray) -> None:
    """The LQR of `factorize` with linear terms q_lin (N, nx) and r_lin (N, nu): X, U (inactive entries 0) and
    the costates ν_k (multipliers of step k's dynamics: ν_{N−1} = Q X_{N−1} + q, ν_{k−1} = Q X_{k−1} + q + A_kᵀ ν_k).

    Backward: s = P_k c_k + p_k, w_k = L_k⁻¹ (r_k + B_kᵀ s), p_{k−1} = q_{k−1} + A_kᵀ s − Y_kᵀ w_k.
    Forward: U_k = −L_k⁻ᵀ (Y_k X_{k−1} + w_k), X_k = A_k X_{k−1} + B_k U_k + c_k.
    """
    n, nx = c.shape
    n_off, n_g = a_rows.shape[0], g_rows.shape[1]
    p = np.empty(nx)
    s = np.empty(nx)
    half = np.empty(nx)
    gu = np.empty(nx)
    v = np.empty(u_out.shape[1])
    for i in range(nx):
        p[i] = q_lin[n - 1, i]
    for k in range(n - 1, -1, -1):
        m = n_in[k]
        lk = chol[k]
        for i in range(nx):
            s[i] = pc[k, i] + p[i]
        for a in range(m):
            acc = r_lin[k, idx[k, a]] + _bt(a_rows, a_cols, a_off, g_rows, g_vals, k, s, idx[k, a], half, a == 0)
            for e in range(a):
                acc -= lk[a, e] * w[k, e]
            w[k, a] = acc / lk[a, a]
        if k > 0:
            yk = gain[k]
            for i in range(nx):
                p[i] = q_lin[k - 1, i] + s[i]
            for a in range(m):
                wa, ya = w[k, a], yk[a]
                for i in range(nx):
                    p[i] -= ya[i] * wa
            for e in range(n_off):
                p[a_cols[e]] += a_off[k, e] * s[a_rows[e]]
    for k in range(n):
        m = n_in[k]
        lk = chol[k]
        for a in range(m):
            v[a] = w[k, a]
        if k > 0:
            x_prev = x_out[k - 1]
            for a in range(m):  # v += Y_k X_{k−1}
                acc, ya = v[a], gain[k, a]
                for i in range(nx):
                    acc += ya[i] * x_prev[i]
                v[a] = acc
        for a in range(m - 1, -1, -1):
            acc = v[a]
            for e in range(a + 1, m):
                acc -= lk[e, a] * v[e]
            v[a] = acc / lk[a, a]  # now −U_k (active entries)
        u_out[k, :] = 0.0
        gu[:] = 0.0
        for a in range(m):
            j = idx[k, a]
            u_out[k, j] = -v[a]
            for t in range(n_g):
                gu[g_rows[j, t]] -= g_vals[k, j, t] * v[a]
        for e in range(n_off):  # B U = (I + N/2) G U
            gu[a_rows[e]] += 0.5 * a_off[k, e] * gu[a_cols[e]]
        for i in range(nx):
            x_out[k, i] = c[k, i] + gu[i] + (x_out[k - 1, i] if k > 0 else 0.0)
        if k > 0:
            for e in range(n_off):
                x_out[k, a_rows[e]] += a_off[k, e] * x_out[k - 1, a_cols[e]]
    for i in range(nx):
        costate_out[n - 1, i] = q_diag[n - 1, i] * x_out[n - 1, i] + q_lin[n - 1, i]
    for k in range(n - 1, 0, -1):
        for i in range(nx):
            costate_out[k - 1, i] = q_diag[k - 1, i] * x_out[k - 1, i] + q_lin[k - 1, i] + costate_out[k, i]
        for e in range(n_off):
            costate_out[k - 1, a_cols[e]] += a_off[k, e] * costate_out[k, a_rows[e]]


@njit
def _row_rho(lo: float, hi: float, rho: float, e_row: float, cost_scale: float, rho_min: float,
             rho_eq_scale: float) -> float:
    """OSQP's per-row ρ (ρ_min for free rows, rho_eq_scale ρ for equalities), unscaled: ρ E² / c."""
    if lo == -np.inf and hi == np.inf:
        base = rho_min
    elif hi - lo < 1e-4 * max(1.0, abs(hi)):
        base = rho_eq_scale * rho
    else:
        base = rho
    return base * e_row * e_row / cost_scale


@njit
def _set_rho(rho: float, contact: np.ndarray, force_lo: np.ndarray, force_hi: np.ndarray, tau_max: float,
             mom_lo: np.ndarray, mom_hi: np.ndarray, e_f: np.ndarray, e_t: np.ndarray, e_m: np.ndarray,
             cost_scale: float, rho_min: float, rho_eq_scale: float, rho_f: np.ndarray, rho_t: np.ndarray,
             rho_m: np.ndarray) -> None:
    n, n_w = rho_t.shape
    for k in range(n):
        for leg in range(N_LEGS):
            for j in range(ROWS_PER_FOOT):
                rho_f[k, leg, j] = _row_rho(force_lo[j], force_hi[j], rho, e_f[k, leg, j], cost_scale, rho_min,
                                            rho_eq_scale) if contact[k, leg] else 0.0
        for wh in range(n_w):
            rho_t[k, wh] = _row_rho(-tau_max, tau_max, rho, e_t[k, wh], cost_scale, rho_min, rho_eq_scale)
            rho_m[k, wh] = _row_rho(mom_lo[k, wh], mom_hi[k, wh], rho, e_m[k, wh], cost_scale, rho_min,
                                    rho_eq_scale)


@njit
def _kkt_matrices(q_weights: np.ndarray, r_diag: np.ndarray, sig_x: np.ndarray, sig_u: np.ndarray, mu: float,
                  contact: np.ndarray, rho_f: np.ndarray, rho_t: np.ndarray, rho_m: np.ndarray, q_diag: np.ndarray,
                  r_mat: np.ndarray) -> None:
    """Q̃ = Q + Σ_x + C_xᵀ Ρ C_x (diagonal) and R̃ = R + Σ_u + C_uᵀ Ρ C_u (3×3 per foot, diagonal for wheels)."""
    n, nx = q_diag.shape
    n_w = rho_t.shape[1]
    r_mat[:, :, :] = 0.0
    for k in range(n):
        for i in range(nx):
            q_diag[k, i] = q_weights[i] + sig_x[k, i]
        for wh in range(n_w):
            q_diag[k, N_BASE + wh] += rho_m[k, wh]
            j = N_FORCES + wh
            r_mat[k, j, j] = r_diag[j] + sig_u[k, j] + rho_t[k, wh]
        for leg in range(N_LEGS):
            ix, iy, iz = 3 * leg, 3 * leg + 1, 3 * leg + 2
            for j in range(3):
                r_mat[k, ix + j, ix + j] = r_diag[ix + j] + sig_u[k, ix + j]
            if not contact[k, leg]:
                continue
            rf = rho_f[k, leg]
            r_mat[k, ix, ix] += rf[1] + rf[2]
            r_mat[k, iy, iy] += rf[3] + rf[4]
            r_mat[k, iz, iz] += rf[0] + mu * mu * (rf[1] + rf[2] + rf[3] + rf[4])
            r_mat[k, ix, iz] = r_mat[k, iz, ix] = mu * (rf[2] - rf[1])
            r_mat[k, iy, iz] = r_mat[k, iz, iy] = mu * (rf[4] - rf[3])


@njit
def _foot_rows(f: np.ndarray, k: int, leg: int, mu: float, out: np.ndarray) -> None:
    """C f for one foot: f_z, f_x − μ f_z, f_x + μ f_z, f_y − μ f_z, f_y + μ f_z."""
    fx, fy, fz = f[k, 3 * leg], f[k, 3 * leg + 1], f[k, 3 * leg + 2]
    out[0], out[1], out[2], out[3], out[4] = fz, fx - mu * fz, fx + mu * fz, fy - mu * fz, fy + mu * fz


@njit
def _dual_product(a_rows: np.ndarray, a_cols: np.ndarray, a_off: np.ndarray, g_rows: np.ndarray, g_vals: np.ndarray,
                  contact: np.ndarray, mu: float, y_f: np.ndarray, y_t: np.ndarray, y_m: np.ndarray,
                  costate: np.ndarray, out_x: np.ndarray, out_u: np.ndarray) -> None:
    """Cᵀ y + Dᵀ y_D with y_D = −ν (D w = X_k − A_k X_{k−1} − B_k U_k): on X_k, C_xᵀ y − ν_k + A_{k+1}ᵀ ν_{k+1};
    on U_k, C_uᵀ y + B_kᵀ ν_k (swing feet's entries 0: not variables)."""
    n, nx = out_x.shape
    n_w = y_t.shape[1]
    half = np.empty(nx)
    for k in range(n):
        for i in range(nx):
            out_x[k, i] = -costate[k, i] + (costate[k + 1, i] if k + 1 < n else 0.0)
        if k + 1 < n:
            for e in range(a_rows.shape[0]):
                out_x[k, a_cols[e]] += a_off[k + 1, e] * costate[k + 1, a_rows[e]]
        ck = costate[k]
        _bt(a_rows, a_cols, a_off, g_rows, g_vals, k, ck, 0, half, True)  # fills half
        for wh in range(n_w):
            out_x[k, N_BASE + wh] += y_m[k, wh]
            j = N_FORCES + wh
            out_u[k, j] = y_t[k, wh] + _bt(a_rows, a_cols, a_off, g_rows, g_vals, k, ck, j, half, False)
        for leg in range(N_LEGS):
            ix = 3 * leg
            if not contact[k, leg]:
                out_u[k, ix] = out_u[k, ix + 1] = out_u[k, ix + 2] = 0.0
                continue
            yf = y_f[k, leg]
            out_u[k, ix] = yf[1] + yf[2] + _bt(a_rows, a_cols, a_off, g_rows, g_vals, k, ck, ix, half, False)
            out_u[k, ix + 1] = yf[3] + yf[4] + _bt(a_rows, a_cols, a_off, g_rows, g_vals, k, ck, ix + 1, half, False)
            out_u[k, ix + 2] = (yf[0] + mu * (yf[2] - yf[1] + yf[4] - yf[3])
                                + _bt(a_rows, a_cols, a_off, g_rows, g_vals, k, ck, ix + 2, half, False))


@njit
def _clip(v: float, lo: float, hi: float) -> float:
    return min(max(v, lo), hi)


@njit
def _recession_dy(dy: float, lo: float, hi: float) -> float:
    """δy projected onto the polar of the recession cone of [lo, hi] (OSQP: an infinite bound admits no
    multiplier of that sign)."""
    if hi == np.inf:
        dy = min(dy, 0.0)
    if lo == -np.inf:
        dy = max(dy, 0.0)
    return dy


@njit
def _support(dy: float, lo: float, hi: float) -> float:
    """u max(δy, 0) + l min(δy, 0), zero where δy is zero (infinite bounds)."""
    return (hi * dy if dy > 0.0 else 0.0) + (lo * dy if dy < 0.0 else 0.0)


@njit
def admm_solve(a_off: np.ndarray, g_rows: np.ndarray, g_vals: np.ndarray, c: np.ndarray, q_x: np.ndarray,
               q_weights: np.ndarray,
               r_diag: np.ndarray, contact: np.ndarray, force_lo: np.ndarray, force_hi: np.ndarray, mu: float,
               tau_max: float, mom_lo: np.ndarray, mom_hi: np.ndarray, d_x: np.ndarray, d_u: np.ndarray,
               e_f: np.ndarray, e_t: np.ndarray, e_m: np.ndarray, cost_scale: float, settings_f: np.ndarray,
               settings_i: np.ndarray, it: np.ndarray, good: np.ndarray, info: np.ndarray) -> int:
    """One QP solve from the warm start in `it` (layout: `iterate_size`); returns a status code.

    On SOLVED, `good` takes a copy of `it`; otherwise `it` goes back to `good` (the last accepted iterate).
    info = [iterations, primal residual, dual residual, ρ] (residuals of the equilibrated QP, ∞-norm).
    """
    n, nx = c.shape
    nu = g_vals.shape[1]
    n_w = mom_lo.shape[1]
    eps_abs, eps_rel, eps_pinf, sigma, alpha = settings_f[0], settings_f[1], settings_f[2], settings_f[3], settings_f[4]
    rho_min, rho_max, rho_eq_scale, adapt_tol = settings_f[5], settings_f[6], settings_f[7], settings_f[8]
    max_iter, check_every, adapt_every = settings_i[0], settings_i[1], settings_i[2]
    nf = N_LEGS * ROWS_PER_FOOT
    o = 0
    x = it[o:o + n * nx].reshape((n, nx))
    o += n * nx
    u = it[o:o + n * nu].reshape((n, nu))
    o += n * nu
    z_f = it[o:o + n * nf].reshape((n, N_LEGS, ROWS_PER_FOOT))
    o += n * nf
    y_f = it[o:o + n * nf].reshape((n, N_LEGS, ROWS_PER_FOOT))
    o += n * nf
    z_t = it[o:o + n * n_w].reshape((n, n_w))
    o += n * n_w
    y_t = it[o:o + n * n_w].reshape((n, n_w))
    o += n * n_w
    z_m = it[o:o + n * n_w].reshape((n, n_w))
    o += n * n_w
    y_m = it[o:o + n * n_w].reshape((n, n_w))
    o += n * n_w
    costate = it[o:o + n * nx].reshape((n, nx))
    o += n * nx
    rho = it[o]

    active = np.zeros((n, nu), dtype=np.bool_)
    for k in range(n):
        for leg in range(N_LEGS):
            if contact[k, leg]:
                active[k, 3 * leg:3 * leg + 3] = True
            else:  # swing feet: no force, no rows (warm start of a foot coming into stance starts from 0)
                u[k, 3 * leg:3 * leg + 3] = 0.0
                z_f[k, leg, :] = 0.0
                y_f[k, leg, :] = 0.0
        active[k, N_FORCES:] = True
    sig_x = sigma / (cost_scale * d_x * d_x)
    sig_u = sigma / (cost_scale * d_u * d_u)
    rho_f = np.zeros((n, N_LEGS, ROWS_PER_FOOT))
    rho_t = np.zeros((n, n_w))
    rho_m = np.zeros((n, n_w))
    q_diag = np.empty((n, nx))
    r_mat = np.empty((n, nu, nu))
    chol = np.empty((n, nu, nu))
    gain = np.empty((n, nu, nx))
    pc = np.empty((n, nx))
    idx = np.zeros((n, nu), dtype=np.intp)
    n_in = np.zeros(n, dtype=np.intp)
    w = np.empty((n, nu))
    q_lin = np.empty((n, nx))
    r_lin = np.empty((n, nu))
    xt = np.empty((n, nx))
    ut = np.empty((n, nu))
    nut = np.empty((n, nx))
    at_x = np.empty((n, nx))
    at_u = np.empty((n, nu))
    dy_f = np.zeros((n, N_LEGS, ROWS_PER_FOOT))
    dy_t = np.zeros((n, n_w))
    dy_m = np.zeros((n, n_w))
    d_costate = np.empty((n, nx))
    rows = np.empty(ROWS_PER_FOOT)
    rows_t = np.empty(ROWS_PER_FOOT)

    status = MAX_ITER
    prim_res = dual_res = np.inf
    refactor = True
    iteration = 0
    while iteration < max_iter:
        if refactor:
            _set_rho(rho, contact, force_lo, force_hi, tau_max, mom_lo, mom_hi, e_f, e_t, e_m, cost_scale,
                     rho_min, rho_eq_scale, rho_f, rho_t, rho_m)
            _kkt_matrices(q_weights, r_diag, sig_x, sig_u, mu, contact, rho_f, rho_t, rho_m, q_diag, r_mat)
            if not factorize(A_OFF_ROWS, A_OFF_COLS, a_off, g_rows, g_vals, c, q_diag, r_mat, active, chol, gain,
                             pc, idx, n_in):
                status = NUMERICAL_FAILURE
                break
            refactor = False
        iteration += 1
        # Linear terms of the x-update: q − Σ wᵏ − Cᵀ (Ρ zᵏ − yᵏ).
        for k in range(n):
            for i in range(nx):
                q_lin[k, i] = q_x[k, i] - sig_x[k, i] * x[k, i]
            for wh in range(n_w):
                q_lin[k, N_BASE + wh] -= rho_m[k, wh] * z_m[k, wh] - y_m[k, wh]
                j = N_FORCES + wh
                r_lin[k, j] = -sig_u[k, j] * u[k, j] - (rho_t[k, wh] * z_t[k, wh] - y_t[k, wh])
            for leg in range(N_LEGS):
                ix = 3 * leg
                r_lin[k, ix] = -sig_u[k, ix] * u[k, ix]
                r_lin[k, ix + 1] = -sig_u[k, ix + 1] * u[k, ix + 1]
                r_lin[k, ix + 2] = -sig_u[k, ix + 2] * u[k, ix + 2]
                if contact[k, leg]:
                    t = rows
                    for j in range(ROWS_PER_FOOT):
                        t[j] = rho_f[k, leg, j] * z_f[k, leg, j] - y_f[k, leg, j]
                    r_lin[k, ix] -= t[1] + t[2]
                    r_lin[k, ix + 1] -= t[3] + t[4]
                    r_lin[k, ix + 2] -= t[0] + mu * (t[2] - t[1] + t[4] - t[3])
        riccati_solve(A_OFF_ROWS, A_OFF_COLS, a_off, g_rows, g_vals, c, q_diag, q_lin, r_lin, chol, gain, pc, idx,
                      n_in, w, xt, ut, nut)
        # Relaxation, projection, dual update.
        for k in range(n):
            for i in range(nx):
                x[k, i] = alpha * xt[k, i] + (1.0 - alpha) * x[k, i]
                d_costate[k, i] = alpha * (nut[k, i] - costate[k, i])
                costate[k, i] += d_costate[k, i]
            for j in range(nu):
                u[k, j] = alpha * ut[k, j] + (1.0 - alpha) * u[k, j]
            for leg in range(N_LEGS):
                if not contact[k, leg]:
                    continue
                _foot_rows(ut, k, leg, mu, rows_t)
                for j in range(ROWS_PER_FOOT):
                    zeta = alpha * rows_t[j] + (1.0 - alpha) * z_f[k, leg, j]
                    r = rho_f[k, leg, j]
                    z_new = _clip(zeta + y_f[k, leg, j] / r, force_lo[j], force_hi[j])
                    dy = r * (zeta - z_new)
                    y_f[k, leg, j] += dy
                    dy_f[k, leg, j] = dy
                    z_f[k, leg, j] = z_new
            for wh in range(n_w):
                zeta = alpha * ut[k, N_FORCES + wh] + (1.0 - alpha) * z_t[k, wh]
                z_new = _clip(zeta + y_t[k, wh] / rho_t[k, wh], -tau_max, tau_max)
                dy = rho_t[k, wh] * (zeta - z_new)
                y_t[k, wh] += dy
                dy_t[k, wh] = dy
                z_t[k, wh] = z_new
                zeta = alpha * xt[k, N_BASE + wh] + (1.0 - alpha) * z_m[k, wh]
                z_new = _clip(zeta + y_m[k, wh] / rho_m[k, wh], mom_lo[k, wh], mom_hi[k, wh])
                dy = rho_m[k, wh] * (zeta - z_new)
                y_m[k, wh] += dy
                dy_m[k, wh] = dy
                z_m[k, wh] = z_new

        check = iteration % check_every == 0 or iteration == max_iter
        adapt = adapt_every > 0 and iteration % adapt_every == 0
        if not (check or adapt):
            continue
        # Residuals of the equilibrated QP: primal ‖E (C w − z)‖, dual ‖c D (P w + q + Cᵀy + Dᵀy_D)‖.
        prim_res = cw_norm = z_norm = 0.0
        for k in range(n):
            for leg in range(N_LEGS):
                if not contact[k, leg]:
                    continue
                _foot_rows(u, k, leg, mu, rows)
                for j in range(ROWS_PER_FOOT):
                    e = e_f[k, leg, j]
                    prim_res = max(prim_res, e * abs(rows[j] - z_f[k, leg, j]))
                    cw_norm = max(cw_norm, e * abs(rows[j]))
                    z_norm = max(z_norm, e * abs(z_f[k, leg, j]))
            for wh in range(n_w):
                e = e_t[k, wh]
                prim_res = max(prim_res, e * abs(u[k, N_FORCES + wh] - z_t[k, wh]))
                cw_norm = max(cw_norm, e * abs(u[k, N_FORCES + wh]))
                z_norm = max(z_norm, e * abs(z_t[k, wh]))
                e = e_m[k, wh]
                prim_res = max(prim_res, e * abs(x[k, N_BASE + wh] - z_m[k, wh]))
                cw_norm = max(cw_norm, e * abs(x[k, N_BASE + wh]))
                z_norm = max(z_norm, e * abs(z_m[k, wh]))
        _dual_product(A_OFF_ROWS, A_OFF_COLS, a_off, g_rows, g_vals, contact, mu, y_f, y_t, y_m, costate, at_x, at_u)
        dual_res = pw_norm = aty_norm = q_norm = 0.0
        for k in range(n):
            for i in range(nx):
                s = cost_scale * d_x[k, i]
                pw = q_weights[i] * x[k, i]
                dual_res = max(dual_res, s * abs(pw + q_x[k, i] + at_x[k, i]))
                pw_norm = max(pw_norm, s * abs(pw))
                aty_norm = max(aty_norm, s * abs(at_x[k, i]))
                q_norm = max(q_norm, s * abs(q_x[k, i]))
            for j in range(nu):
                if active[k, j]:
                    s = cost_scale * d_u[k, j]
                    pw = r_diag[j] * u[k, j]
                    dual_res = max(dual_res, s * abs(pw + at_u[k, j]))
                    pw_norm = max(pw_norm, s * abs(pw))
                    aty_norm = max(aty_norm, s * abs(at_u[k, j]))
        if not (math.isfinite(prim_res) and math.isfinite(dual_res)):
            status = NUMERICAL_FAILURE
            break
        if check:
            if (prim_res <= eps_abs + eps_rel * max(cw_norm, z_norm)
                    and dual_res <= eps_abs + eps_rel * max(pw_norm, aty_norm, q_norm)
                    and _gap_small(x, u, q_x, q_weights, r_diag, active, contact, force_lo, force_hi, tau_max, mom_lo,
                                   mom_hi, y_f, y_t, y_m, costate, c, cost_scale, eps_abs, eps_rel)):
                status = SOLVED
                break
            if _primal_infeasible(a_off, g_rows, g_vals, c, contact, mu, force_lo, force_hi, tau_max, mom_lo, mom_hi,
                                  e_f, e_t,
                                  e_m, d_x, d_u, active, dy_f, dy_t, dy_m, d_costate, eps_pinf, at_x, at_u):
                status = PRIMAL_INFEASIBLE
                break
        if adapt:
            p_norm = prim_res / (max(cw_norm, z_norm) + 1e-30)
            d_norm = dual_res / (max(pw_norm, aty_norm, q_norm) + 1e-30)
            rho_new = _clip(rho * math.sqrt(p_norm / (d_norm + 1e-30)), rho_min, rho_max)
            if rho_new > adapt_tol * rho or rho_new < rho / adapt_tol:
                rho = rho_new
                refactor = True
    it[it.shape[0] - 1] = rho
    info[0], info[1], info[2], info[3] = iteration, prim_res, dual_res, rho
    if status == SOLVED:
        good[:] = it
    else:
        it[:] = good
    return status


@njit
def _gap_small(x: np.ndarray, u: np.ndarray, q_x: np.ndarray, q_weights: np.ndarray, r_diag: np.ndarray,
               active: np.ndarray, contact: np.ndarray, force_lo: np.ndarray, force_hi: np.ndarray, tau_max: float,
               mom_lo: np.ndarray, mom_hi: np.ndarray, y_f: np.ndarray, y_t: np.ndarray, y_m: np.ndarray,
               costate: np.ndarray, c: np.ndarray, cost_scale: float, eps_abs: float, eps_rel: float) -> bool:
    """OSQP's duality-gap test, equilibrated: c |wᵀPw + qᵀw + S(y)| ≤ eps_abs + eps_rel c max(|wᵀPw|, |qᵀw|,
    |S(y)|), S the support function of the bounds (the dynamics rows contribute b_Dᵀ y_D = −Σ c_kᵀ ν_k)."""
    n, nx = x.shape
    n_w = y_t.shape[1]
    wpw = qw = sup = 0.0
    for k in range(n):
        for i in range(nx):
            wpw += q_weights[i] * x[k, i] * x[k, i]
            qw += q_x[k, i] * x[k, i]
            sup -= c[k, i] * costate[k, i]
        for j in range(u.shape[1]):
            if active[k, j]:
                wpw += r_diag[j] * u[k, j] * u[k, j]
        for leg in range(N_LEGS):
            if contact[k, leg]:
                for j in range(ROWS_PER_FOOT):
                    sup += _support(y_f[k, leg, j], force_lo[j], force_hi[j])
        for wh in range(n_w):
            sup += _support(y_t[k, wh], -tau_max, tau_max) + _support(y_m[k, wh], mom_lo[k, wh], mom_hi[k, wh])
    return cost_scale * abs(wpw + qw + sup) <= eps_abs + eps_rel * cost_scale * max(abs(wpw), abs(qw), abs(sup))


@njit
def _primal_infeasible(a_off: np.ndarray, g_rows: np.ndarray, g_vals: np.ndarray, c: np.ndarray,
                       contact: np.ndarray, mu: float,
                       force_lo: np.ndarray, force_hi: np.ndarray, tau_max: float, mom_lo: np.ndarray,
                       mom_hi: np.ndarray, e_f: np.ndarray, e_t: np.ndarray, e_m: np.ndarray, d_x: np.ndarray,
                       d_u: np.ndarray, active: np.ndarray, dy_f: np.ndarray, dy_t: np.ndarray, dy_m: np.ndarray,
                       d_costate: np.ndarray, eps_pinf: float, at_x: np.ndarray, at_u: np.ndarray) -> bool:
    """OSQP's certificate on the last dual step δy (rows) and δν (dynamics, y_D = −ν), equilibrated:
    ‖D Aᵀ δy‖ ≤ ε ‖E⁻¹ δy‖ and uᵀ δy₊ + lᵀ δy₋ < −ε ‖E⁻¹ δy‖ (the cost scale c cancels)."""
    n, nx = c.shape
    n_w = dy_t.shape[1]
    norm_dy = support = 0.0
    for k in range(n):
        for leg in range(N_LEGS):
            if not contact[k, leg]:
                continue
            for j in range(ROWS_PER_FOOT):
                dy = _recession_dy(dy_f[k, leg, j], force_lo[j], force_hi[j])
                dy_f[k, leg, j] = dy
                norm_dy = max(norm_dy, abs(dy) / e_f[k, leg, j])
                support += _support(dy, force_lo[j], force_hi[j])
        for wh in range(n_w):
            norm_dy = max(norm_dy, abs(dy_t[k, wh]) / e_t[k, wh], abs(dy_m[k, wh]) / e_m[k, wh])
            support += _support(dy_t[k, wh], -tau_max, tau_max) + _support(dy_m[k, wh], mom_lo[k, wh], mom_hi[k, wh])
        for i in range(nx):
            norm_dy = max(norm_dy, abs(d_costate[k, i]))
            support -= c[k, i] * d_costate[k, i]
    if norm_dy < 1e-30 or support >= -eps_pinf * norm_dy:
        return False
    _dual_product(A_OFF_ROWS, A_OFF_COLS, a_off, g_rows, g_vals, contact, mu, dy_f, dy_t, dy_m, d_costate, at_x,
                  at_u)
    for k in range(n):
        for i in range(nx):
            if d_x[k, i] * abs(at_x[k, i]) > eps_pinf * norm_dy:
                return False
        for j in range(at_u.shape[1]):
            if active[k, j] and d_u[k, j] * abs(at_u[k, j]) > eps_pinf * norm_dy:
                return False
    return True


class RiccatiAdmm:
    """The convex MPC's QP solved by `admm_solve`, its iterate kept across ticks (warm start).

    Built once per MPC with its model constants, weights, limits and OSQP's equilibration of the same QP
    (d_x (N, nx), d_u (N, nu) variable scaling, e_f (N, 4, 5), e_t and e_m (N, n_w) row scaling, cost scale).
    """

    def __init__(self, *, horizon: int, dt_s: float, mass_kg: float, inertia_base_kgm2: np.ndarray,
                 wheel_axes_in_base: np.ndarray, gravity_m_s2: float, q_weights: np.ndarray, r_diag: np.ndarray,
                 mu: float, force_lo: np.ndarray, force_hi: np.ndarray, torque_max_nm: float, d_x: np.ndarray,
                 d_u: np.ndarray, e_f: np.ndarray, e_t: np.ndarray, e_m: np.ndarray, cost_scale: float,
                 settings: AdmmSettings = AdmmSettings()) -> None:
        n, n_w = horizon, len(wheel_axes_in_base)
        nx, nu = N_BASE + n_w, N_FORCES + n_w
        self.settings = settings
        self._dt_s, self._mass_kg, self._gravity_m_s2 = float(dt_s), float(mass_kg), float(gravity_m_s2)
        self._inertia_inv = np.linalg.inv(inertia_base_kgm2)
        self._axes = np.ascontiguousarray(wheel_axes_in_base, float).reshape(n_w, 3)
        self._q_weights, self._r_diag = np.asarray(q_weights, float), np.asarray(r_diag, float)
        self._force_lo, self._force_hi = np.asarray(force_lo, float), np.asarray(force_hi, float)
        self._mu, self._torque_max = float(mu), float(torque_max_nm)
        self._d_x, self._d_u = np.ascontiguousarray(d_x, float), np.ascontiguousarray(d_u, float)
        self._e_f, self._e_t, self._e_m = (np.ascontiguousarray(a, float) for a in (e_f, e_t, e_m))
        self._cost_scale = float(cost_scale)
        self._settings_f, self._settings_i = settings.packed()
        self._a_off, self._c = np.empty((n, len(A_OFF_ROWS))), np.empty((n, nx))
        self._g_rows, self._g_vals = input_rows(n_w), np.empty((n, nu, G_PER_COLUMN))
        self._it, self._good = np.empty(iterate_size(n, nx, nu, n_w)), np.empty(iterate_size(n, nx, nu, n_w))
        self._n_z = n * (nx + nu)
        self.info = np.zeros(4)  # iterations, primal and dual residual, ρ
        self.reset()

    def reset(self) -> None:
        """Warm-start the next solve from zero, at the initial ρ."""
        self._it[:] = 0.0
        self._it[-1] = self.settings.rho
        self._good[:] = self._it

    def solve(self, yaw_rad: np.ndarray, feet_rel_com_world_m: np.ndarray, x0_local: np.ndarray, q_x: np.ndarray,
              contact: np.ndarray, momentum_lo: np.ndarray, momentum_hi: np.ndarray) -> tuple[int, np.ndarray]:
        """Linearize at yaw_rad (N,) and feet (N, 4, 3), solve from the warm start: (status, z) with
        z = [X (N·nx), U (N·nu)] a view of the iterate (valid until the next solve; the last accepted one
        if the status is not SOLVED). q_x (N, nx): linear state cost; momentum bounds (N, n_w)."""
        stage_dynamics(yaw_rad, feet_rel_com_world_m, self._dt_s, self._inertia_inv, self._axes, self._mass_kg,
                       self._gravity_m_s2, x0_local, self._a_off, self._g_vals, self._c)
        status = admm_solve(self._a_off, self._g_rows, self._g_vals, self._c, q_x, self._q_weights, self._r_diag,
                            contact, self._force_lo, self._force_hi, self._mu, self._torque_max, momentum_lo,
                            momentum_hi, self._d_x, self._d_u, self._e_f, self._e_t, self._e_m, self._cost_scale,
                            self._settings_f, self._settings_i, self._it, self._good, self.info)
        return status, self._it[: self._n_z]
