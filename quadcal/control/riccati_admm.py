"""Structured solver for the convex MPC: OSQP's ADMM on the stage form, its KKT solves by a Riccati recursion.

The QP of `convex_mpc` (local frame), over X_k = x_{k+1} and U_k = u_k, k = 0 … N−1:

    min  Σ_k ½ X_kᵀ Q X_k + q_kᵀ X_k + ½ U_kᵀ R U_k                      (Q, R diagonal)
    s.t. X_k = A_k X_{k−1} + B_k U_k + c_k        (X_{−1} = 0: c_0 carries A_0 x_0)
         l ≤ C U, C X ≤ u:  per stance foot f_z ∈ [f_min, f_max], f_x ∓ μ f_z, f_y ∓ μ f_z ≶ 0 (5 rows);
                            |τ_w| ≤ τ_max; ρ_k within its bounds (per wheel and step)

A_k = I + N_k with N_k sparse (fixed (row, col) positions, per-step values). Swing feet's forces are not
variables (the QP fixes them to zero), so step k has m_k = 3·(stance feet) + n_w inputs, held compact: the
stance feet's forces in leg order, then the wheel torques; B_k is stored as m_k dense rows of B_kᵀ. States are
padded to NXP = 16 entries (the padding has no cost, dynamics or inputs and stays 0), so that every inner loop
runs over one fixed, contiguous length the compiler vectorizes.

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
A tick (`structured_tick`: references, cost, bounds, stage model, solve and plan in one compiled call) costs
one factorization (more only if ρ adapts) and one sweep per iteration.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from typing import TYPE_CHECKING

from quadcal.control.mpc_kernels import reference_states
from quadcal.jit import njit

if TYPE_CHECKING:
    from quadcal.control.convex_mpc import MpcInput

ROWS_PER_FOOT = 5
N_LEGS = 4
N_FORCES = 12
N_BASE = 12
NXP = 16  # padded state width: 12 base states and up to 4 wheel momenta
MU = 16  # padded input count of a step: up to 4 feet's forces and 4 wheel torques
# A_d − I of the SRB model (`srb_model.SrbModel.discrete`): Θ ← ω (dt R_zᵀ, its 5 non-zeros), r ← v (dt I).
# The rows (0-5) and columns (6-11) are disjoint, so products with A_k can be formed in place.
A_OFF_ROWS = np.array([0, 0, 1, 1, 2, 3, 4, 5], dtype=np.intp)
A_OFF_COLS = np.array([6, 7, 6, 7, 8, 9, 10, 11], dtype=np.intp)
N_OFF = 8

SOLVED, MAX_ITER, PRIMAL_INFEASIBLE, NUMERICAL_FAILURE, NON_FINITE_INPUT = 1, 2, 3, 4, 5
STATUS_TEXT = {SOLVED: "solved", MAX_ITER: "maximum iterations reached",
               PRIMAL_INFEASIBLE: "primal infeasible", NUMERICAL_FAILURE: "non-finite or indefinite KKT",
               NON_FINITE_INPUT: "non-finite input"}


@dataclass(frozen=True)
class AdmmSettings:
    """OSQP's settings of the same names (`check_termination`: iterations between stopping tests).

    eps and rho: exact dynamics let the residual tests pass one iteration after a warm start while the forces
    are still about 0.2 N off; a small relative part keeps the first-step force error within OSQP's at eps 1e-3.
    eps, rho and check_termination chosen on benchmarks/mpc_tick.py's three recorded sequences (trot, 350 N
    impulse, beam), with and without wheels, as the fewest iterations whose first-step force error stays
    within OSQP's at eps 1e-3 at the median, p99 and maximum on all six (ρ 0.04 needs fewer than OSQP's 0.07
    here; a test every 3rd iteration costs about one iteration more than every iteration and saves two
    thirds of the tests, each about a quarter of an iteration; eps 2e-3 / 1e-4 lost the beam's median).
    adaptive_rho_interval: OSQP 1.x's default; ρ adapts within a tick only, every tick starting again at
    `rho` (carried over, a ρ adapted while the roll wheel saturated on the recorded impulse slowed the
    following ticks to 100-250 iterations, and some failed).
    """

    eps_abs: float = 1.5e-3
    eps_rel: float = 5e-5
    eps_prim_inf: float = 1e-4
    rho: float = 0.04
    sigma: float = 1e-6
    alpha: float = 1.6
    max_iter: int = 250
    check_termination: int = 3
    adaptive_rho_interval: int = 50
    adaptive_rho_tolerance: float = 5.0
    rho_min: float = 1e-6
    rho_max: float = 1e6
    rho_eq_scale: float = 1e3

    def packed(self) -> tuple[np.ndarray, np.ndarray]:
        """(floats, ints) in the order `admm_solve` reads them."""
        return (np.array([self.eps_abs, self.eps_rel, self.eps_prim_inf, self.sigma, self.alpha, self.rho_min,
                          self.rho_max, self.rho_eq_scale, self.adaptive_rho_tolerance, self.rho]),
                np.array([self.max_iter, self.check_termination, self.adaptive_rho_interval], dtype=np.intp))


def iterate_size(n: int, nu: int, n_w: int) -> int:
    """Length of the flat iterate: [X (N·NXP), U (N·nu, full layout), z and y of the force rows (2 · N·20), of
    the torque rows (2 · N·n_w), of the momentum rows (2 · N·n_w), ν (N·NXP), its gait (N·4, 1 in stance)]."""
    return n * NXP + n * nu + 2 * n * N_LEGS * ROWS_PER_FOOT + 4 * n * n_w + n * NXP + n * N_LEGS


# The workspace: stacks of same-shaped arrays, each entry named by its index.
X_C, X_QX, X_QDIAG, X_PC, X_SIGX, X_QLIN, X_XT, X_NUT, X_DNU, X_ATX, N_X_WORK = range(11)  # (N, NXP)
U_SIGU, U_DU, U_RLIN, U_UT, U_U, U_ATU, U_W, N_U_WORK = range(8)  # (N, MU), compact inputs
M_R, M_HINV, N_M_WORK = range(3)  # (N, MU, MU)
B_BT, B_GAIN, N_B_WORK = range(3)  # (N, MU, NXP): Bᵀ and K rows
T_BT, T_GAIN, N_T_WORK = range(3)  # (N, NXP, MU): their transposes
F_RHO, F_DY, N_F_WORK = range(3)  # (N, 4, 5) per foot row
W_RHOT, W_RHOM, W_DYT, W_DYM, W_LO, W_HI, N_W_WORK = range(7)  # (N, n_w) per wheel row, momentum bounds


@dataclass
class Workspace:
    """Scratch of one horizon (`admm_solve`): stage model, KKT factors and iteration temporaries."""

    x: np.ndarray
    u: np.ndarray
    m: np.ndarray
    b: np.ndarray
    t: np.ndarray
    f: np.ndarray
    w: np.ndarray
    a_off: np.ndarray
    ints: np.ndarray  # idx (N·MU), n_in (N), legs (4N), n_legs (N)

    @classmethod
    def zeros(cls, n: int, n_w: int) -> Workspace:
        return cls(np.zeros((N_X_WORK, n, NXP)), np.zeros((N_U_WORK, n, MU)), np.zeros((N_M_WORK, n, MU, MU)),
                   np.zeros((N_B_WORK, n, MU, NXP)), np.zeros((N_T_WORK, n, NXP, MU)),
                   np.zeros((N_F_WORK, n, N_LEGS, ROWS_PER_FOOT)), np.zeros((N_W_WORK, n, n_w)),
                   np.zeros((n, N_OFF)), np.zeros(n * MU + 6 * n, dtype=np.intp))

    def index_views(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """idx (N, MU), n_in (N), legs (N, 4), n_legs (N), as `stage_model` fills them."""
        n = self.a_off.shape[0]
        return _index_views(self.ints, n)


@njit
def _index_views(ints: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """idx (N, MU), n_in (N), legs (N, 4), n_legs (N) in the flat int workspace."""
    legs = ints[n * MU + n:n * MU + 5 * n].reshape((n, N_LEGS))
    return ints[:n * MU].reshape((n, MU)), ints[n * MU:n * MU + n], legs, ints[n * MU + 5 * n:n * MU + 6 * n]


@njit
def stage_model(yaw_rad: np.ndarray, feet_rel_com_world_m: np.ndarray, contact: np.ndarray, dt_s: float,
                inertia_inv_base: np.ndarray, wheel_axes_in_base: np.ndarray, mass_kg: float, gravity_m_s2: float,
                x0_local: np.ndarray, a_off: np.ndarray, bt: np.ndarray, bt_t: np.ndarray, c: np.ndarray,
                ints: np.ndarray) -> None:
    """The explicit zero-order-hold step X_k = A_k X_{k−1} + B_k U_k + c_k at yaw ψ_k and feet p_i, inputs of
    step k compact (`_index_views(ints)`): legs[k, :n_legs[k]] the stance legs, idx[k, :n_in[k]] the active
    inputs' indices in u; bt[k, a] (NXP) = column idx[k, a] of B_k (rows from n_in[k] on 0), bt_t[k] its
    transpose; a_off (N, 8) = N_k at (A_OFF_ROWS, A_OFF_COLS); c (N, NXP) with c_0 += A_0 x_0 (x0_local: nx).

    `SrbModel.discrete`: A_d = I + A dt, B_d = B dt + A B dt²/2 = (I + A dt/2) B dt, c_d = (I + A dt/2) g dt,
    with G = B dt: G[ω, f_i] = dt R_z I_B⁻¹ R_zᵀ [p_i]×, G[ω, τ_w] = −dt R_z I_B⁻¹ Wᵀ, G[v, f_i] = dt I/m,
    G[ρ, τ_w] = dt I.
    """
    n = c.shape[0]
    n_w = wheel_axes_in_base.shape[0]
    idx, n_in, legs, n_legs = _index_views(ints, n)
    c[:, :] = 0.0
    bt[:, :, :] = 0.0
    rz = np.zeros((3, 3))
    rz[2, 2] = 1.0
    m_inv = np.empty((3, 3))  # R_z I_B⁻¹ R_zᵀ
    tmp = np.empty((3, 3))  # R_z I_B⁻¹
    g = np.empty(3)
    dt_m = dt_s / mass_kg
    for k in range(n):
        cs, sn = math.cos(yaw_rad[k]), math.sin(yaw_rad[k])
        rz[0, 0], rz[0, 1], rz[1, 0], rz[1, 1] = cs, -sn, sn, cs
        off = a_off[k]
        off[0], off[1], off[2], off[3] = cs * dt_s, sn * dt_s, -sn * dt_s, cs * dt_s
        off[4] = off[5] = off[6] = off[7] = dt_s
        for i in range(3):
            for j in range(3):
                tmp[i, j] = rz[i, 0] * inertia_inv_base[0, j] + rz[i, 1] * inertia_inv_base[1, j] \
                    + rz[i, 2] * inertia_inv_base[2, j]
        for i in range(3):
            for j in range(3):
                m_inv[i, j] = tmp[i, 0] * rz[j, 0] + tmp[i, 1] * rz[j, 1] + tmp[i, 2] * rz[j, 2]
        a = 0
        ns = 0
        for leg in range(N_LEGS):
            if not contact[k, leg]:
                continue
            legs[k, ns] = leg
            ns += 1
            px, py, pz = feet_rel_com_world_m[k, leg, 0], feet_rel_com_world_m[k, leg, 1], \
                feet_rel_com_world_m[k, leg, 2]
            for axis in range(3):
                for i in range(3):  # column `axis` of M [p]×, [p]× = [[0, −pz, py], [pz, 0, −px], [−py, px, 0]]
                    if axis == 0:
                        g[i] = dt_s * (m_inv[i, 1] * pz - m_inv[i, 2] * py)
                    elif axis == 1:
                        g[i] = dt_s * (-m_inv[i, 0] * pz + m_inv[i, 2] * px)
                    else:
                        g[i] = dt_s * (m_inv[i, 0] * py - m_inv[i, 1] * px)
                row = bt[k, a]
                row[6], row[7], row[8], row[9 + axis] = g[0], g[1], g[2], dt_m
                row[0] = 0.5 * (off[0] * g[0] + off[1] * g[1])  # (N/2) G
                row[1] = 0.5 * (off[2] * g[0] + off[3] * g[1])
                row[2] = 0.5 * off[4] * g[2]
                row[3 + axis] = 0.5 * dt_s * dt_m
                idx[k, a] = 3 * leg + axis
                a += 1
        n_legs[k] = ns
        for w in range(n_w):
            for i in range(3):
                g[i] = -dt_s * (tmp[i, 0] * wheel_axes_in_base[w, 0] + tmp[i, 1] * wheel_axes_in_base[w, 1]
                                + tmp[i, 2] * wheel_axes_in_base[w, 2])
            row = bt[k, a]
            row[6], row[7], row[8], row[N_BASE + w] = g[0], g[1], g[2], dt_s
            row[0] = 0.5 * (off[0] * g[0] + off[1] * g[1])
            row[1] = 0.5 * (off[2] * g[0] + off[3] * g[1])
            row[2] = 0.5 * off[4] * g[2]
            idx[k, a] = N_FORCES + w
            a += 1
        n_in[k] = a
        for i in range(NXP):
            for j in range(MU):
                bt_t[k, i, j] = bt[k, j, i]
        c[k, 11] = -gravity_m_s2 * dt_s
        c[k, 5] = -gravity_m_s2 * 0.5 * dt_s * dt_s
    for i in range(x0_local.shape[0]):
        c[0, i] += x0_local[i]
    for e in range(N_OFF):
        c[0, A_OFF_ROWS[e]] += a_off[0, e] * x0_local[A_OFF_COLS[e]]


# The Riccati kernels keep their inner loops at fixed lengths over zero-padded rows, NXP for states and a
# compiled input width for inputs: at a fixed length the compiler unrolls them and vectorizes across the output
# entries (about 3× faster here than the same products over the exact, run-time lengths). A trot step has
# 2 stance feet, 6 + n_w inputs; a product over all MU = 16 would spend half its work on padding, so the
# kernels are compiled once per width in INPUT_WIDTHS and a solve takes the narrowest holding its steps.
INPUT_WIDTHS = (8, 12, MU)


def riccati_kernels(width: int) -> tuple[Callable[..., bool], Callable[..., None]]:
    """(factorize, riccati_solve) compiled for steps of at most `width` (≤ MU) inputs: they read and write the
    input entries [0, width) of the MU-wide workspace arrays only."""



    @njit
    def factorize(a_off: np.ndarray, bt: np.ndarray, bt_t: np.ndarray, n_in: np.ndarray, c: np.ndarray,
                  q_diag: np.ndarray, r_mat: np.ndarray, h_inv: np.ndarray, gain: np.ndarray, gain_t: np.ndarray,
                  pc: np.ndarray) -> bool:
        """Backward Riccati recursion of  min Σ ½ X_kᵀ diag(q_diag_k) X_k + ½ U_kᵀ r_mat_k U_k  s.t. the dynamics
        (compact inputs, `stage_model`; r_mat's leading n_in × n_in block); False if some H_k is not positive
        definite.

        P_{N−1} = Q_{N−1};  H_k = R_k + B_kᵀ P_k B_k,  G_k = B_kᵀ P_k A_k,  K_k = H_k⁻¹ G_k,
        P_{k−1} = Q_{k−1} + A_kᵀ P_k A_k − G_kᵀ K_k.  H⁻¹ from its Cholesky factor, H⁻¹ = L⁻ᵀ L⁻¹, so that the
        solves are products with no serial chain. P is symmetric, so Bᵀ P is formed from P's rows; A_k = I + N_k
        enters through N_k's 8 entries, in place. Out, within the width: h_inv (H_k⁻¹, zero past n_in), gain (K_k,
        k ≥ 1, rows from n_in[k] on 0) and gain_t (its transpose); pc (P_k c_k).
        """
        n = c.shape[0]
        p = np.zeros((NXP, NXP))
        btp = np.zeros((width, NXP))  # Bᵀ P, then G = Bᵀ P A (rows from n_in on 0)
        g_t = np.zeros((NXP, width))  # Gᵀ
        lk = np.zeros((width, width))  # L, then L⁻¹ (lower triangles)
        hrow = np.empty(width)
        row = np.empty(NXP)
        for i in range(NXP):
            p[i, i] = q_diag[n - 1, i]
        for k in range(n - 1, -1, -1):
            m = n_in[k]
            bk, btk, off, hk, ck = bt[k], bt_t[k], a_off[k], h_inv[k], c[k]
            for i in range(NXP):  # P c, P symmetric: Σ_j c_j P[j, i]
                acc = 0.0
                for j in range(NXP):
                    acc += ck[j] * p[j, i]
                pc[k, i] = acc
            for a in range(m):
                for j in range(NXP):
                    acc = 0.0
                    for i in range(NXP):
                        acc += bk[a, i] * p[i, j]
                    btp[a, j] = acc
            for a in range(m, width):
                for j in range(NXP):
                    btp[a, j] = 0.0
            for a in range(m):  # H = R + (Bᵀ P) B, row a, lower triangle kept
                for b in range(width):
                    acc = 0.0
                    for j in range(NXP):
                        acc += btp[a, j] * btk[j, b]
                    hrow[b] = acc
                for b in range(a + 1):
                    lk[a, b] = r_mat[k, a, b] + hrow[b]
            for j in range(m):  # Cholesky H = L Lᵀ, in place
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
            for j in range(m):  # L⁻¹, in place, column by column
                lk[j, j] = 1.0 / lk[j, j]
                for i in range(j + 1, m):
                    s = 0.0
                    for e in range(j, i):
                        s -= lk[i, e] * lk[e, j]
                    lk[i, j] = s / lk[i, i]
            for a in range(width):  # H⁻¹ = L⁻ᵀ L⁻¹
                for b in range(a + 1):
                    s = 0.0
                    if a < m:
                        for e in range(a, m):
                            s += lk[e, a] * lk[e, b]
                    hk[a, b] = s
                    hk[b, a] = s
            if k == 0:
                break
            for a in range(m):
                for e in range(N_OFF):
                    btp[a, A_OFF_COLS[e]] += off[e] * btp[a, A_OFF_ROWS[e]]
            kk, ktk = gain[k], gain_t[k]
            for a in range(m):  # K = H⁻¹ G
                for j in range(NXP):
                    acc = 0.0
                    for e in range(width):
                        acc += hk[a, e] * btp[e, j]
                    kk[a, j] = acc
            for a in range(m, width):
                for j in range(NXP):
                    kk[a, j] = 0.0
            for i in range(NXP):
                for a in range(width):
                    ktk[i, a] = kk[a, i]
                    g_t[i, a] = btp[a, i]
            for e in range(N_OFF):  # P A, then Aᵀ (P A)
                r, col, v = A_OFF_ROWS[e], A_OFF_COLS[e], off[e]
                for i in range(NXP):
                    p[i, col] += v * p[i, r]
            for e in range(N_OFF):
                r, col, v = A_OFF_ROWS[e], A_OFF_COLS[e], off[e]
                for j in range(NXP):
                    p[col, j] += v * p[r, j]
            qk = q_diag[k - 1]
            for i in range(NXP):  # symmetrize (the in-place products round differently), − Gᵀ K + Q
                for j in range(NXP):
                    acc = 0.0
                    for a in range(width):
                        acc += g_t[i, a] * kk[a, j]
                    row[j] = acc  # row i of Gᵀ K
                for j in range(i):
                    s = 0.5 * (p[i, j] + p[j, i]) - row[j]
                    p[i, j] = s
                    p[j, i] = s
                p[i, i] += qk[i] - row[i]
        return True


    @njit
    def riccati_solve(a_off: np.ndarray, bt: np.ndarray, bt_t: np.ndarray, n_in: np.ndarray, c: np.ndarray,
                      q_diag: np.ndarray, q_lin: np.ndarray, r_lin: np.ndarray, h_inv: np.ndarray, gain: np.ndarray,
                      gain_t: np.ndarray, pc: np.ndarray, d: np.ndarray, x_out: np.ndarray, u_out: np.ndarray,
                      costate_out: np.ndarray) -> None:
        """The LQR of `factorize` with linear terms q_lin (N, NXP) and r_lin (N, MU, compact, 0 past n_in): X,
        U (compact, 0 past n_in, written within the width) and the costates ν_k (multipliers of step k's dynamics:
        ν_{N−1} = Q X_{N−1} + q, ν_{k−1} = Q X_{k−1} + q + A_kᵀ ν_k). d (N, MU): scratch.

        Backward: s = P_k c_k + p_k, g = r_k + B_kᵀ s, d_k = H_k⁻¹ g, p_{k−1} = q_{k−1} + A_kᵀ s − K_kᵀ g.
        Forward: U_k = −(K_k X_{k−1} + d_k), X_k = A_k X_{k−1} + B_k U_k + c_k.
        """
        n = c.shape[0]
        p = np.empty(NXP)
        s = np.empty(NXP)
        g = np.empty(width)
        for i in range(NXP):
            p[i] = q_lin[n - 1, i]
        for k in range(n - 1, -1, -1):
            btk, hk, dk, rk = bt_t[k], h_inv[k], d[k], r_lin[k]
            for i in range(NXP):
                s[i] = pc[k, i] + p[i]
            for a in range(width):  # g = r + Bᵀ s (0 past n_in)
                acc = rk[a]
                for j in range(NXP):
                    acc += s[j] * btk[j, a]
                g[a] = acc
            for a in range(width):
                acc = 0.0
                for e in range(width):
                    acc += g[e] * hk[e, a]
                dk[a] = acc
            if k > 0:
                kk, off = gain[k], a_off[k]
                for e in range(N_OFF):
                    s[A_OFF_COLS[e]] += off[e] * s[A_OFF_ROWS[e]]  # Aᵀ s (rows and columns disjoint)
                for i in range(NXP):
                    acc = q_lin[k - 1, i] + s[i]
                    for a in range(width):
                        acc -= g[a] * kk[a, i]
                    p[i] = acc
        for k in range(n):
            bk, xk, uk, dk = bt[k], x_out[k], u_out[k], d[k]
            if k > 0:
                x_prev, ktk, off = x_out[k - 1], gain_t[k], a_off[k]
                for a in range(width):  # U = −(K X_{k−1} + d)
                    acc = dk[a]
                    for i in range(NXP):
                        acc += x_prev[i] * ktk[i, a]
                    uk[a] = -acc
                for i in range(NXP):
                    xk[i] = c[k, i] + x_prev[i]
                for e in range(N_OFF):
                    xk[A_OFF_ROWS[e]] += off[e] * x_prev[A_OFF_COLS[e]]
            else:
                for a in range(width):
                    uk[a] = -dk[a]
                for i in range(NXP):
                    xk[i] = c[k, i]
            for i in range(NXP):
                acc = xk[i]
                for a in range(width):
                    acc += uk[a] * bk[a, i]
                xk[i] = acc
        for i in range(NXP):
            costate_out[n - 1, i] = q_diag[n - 1, i] * x_out[n - 1, i] + q_lin[n - 1, i]
        for k in range(n - 1, 0, -1):
            nk, nm, off = costate_out[k], costate_out[k - 1], a_off[k]
            for i in range(NXP):
                nm[i] = q_diag[k - 1, i] * x_out[k - 1, i] + q_lin[k - 1, i] + nk[i]
            for e in range(N_OFF):
                nm[A_OFF_COLS[e]] += off[e] * nk[A_OFF_ROWS[e]]

    return factorize, riccati_solve


RICCATI_KERNELS = {width: riccati_kernels(width) for width in INPUT_WIDTHS}
_factorize_8, _riccati_solve_8 = RICCATI_KERNELS[8]
_factorize_12, _riccati_solve_12 = RICCATI_KERNELS[12]
_factorize_16, _riccati_solve_16 = RICCATI_KERNELS[MU]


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
def _kkt(rho: float, n_legs: np.ndarray, legs: np.ndarray, force_lo: np.ndarray, force_hi: np.ndarray,
         tau_max: float, mom_lo: np.ndarray, mom_hi: np.ndarray, e_f: np.ndarray, e_t: np.ndarray, e_m: np.ndarray,
         cost_scale: float, rho_min: float, rho_eq_scale: float, q_weights: np.ndarray, r_diag: np.ndarray,
         sig_x: np.ndarray, sig_u: np.ndarray, idx: np.ndarray, n_in: np.ndarray, mu: float, rho_f: np.ndarray,
         rho_t: np.ndarray, rho_m: np.ndarray, q_diag: np.ndarray, r_mat: np.ndarray) -> None:
    """The rows' ρ and the x-update's weights: Q̃ = Q + Σ_x + C_xᵀ Ρ C_x (diagonal, padded with 0) and
    R̃ = R + Σ_u + C_uᵀ Ρ C_u (compact: 3×3 per stance foot, diagonal for the wheels)."""
    n, n_w = rho_t.shape
    nx = q_weights.shape[0]
    for k in range(n):
        for i in range(NXP):
            q_diag[k, i] = q_weights[i] + sig_x[k, i] if i < nx else 0.0
        m = n_in[k]
        for a in range(m):
            for b in range(m):
                r_mat[k, a, b] = 0.0
            r_mat[k, a, a] = r_diag[idx[k, a]] + sig_u[k, a]
        for s in range(n_legs[k]):
            leg = legs[k, s]
            rf = rho_f[k, leg]
            for j in range(ROWS_PER_FOOT):
                rf[j] = _row_rho(force_lo[j], force_hi[j], rho, e_f[k, leg, j], cost_scale, rho_min, rho_eq_scale)
            ix, iy, iz = 3 * s, 3 * s + 1, 3 * s + 2
            r_mat[k, ix, ix] += rf[1] + rf[2]
            r_mat[k, iy, iy] += rf[3] + rf[4]
            r_mat[k, iz, iz] += rf[0] + mu * mu * (rf[1] + rf[2] + rf[3] + rf[4])
            r_mat[k, ix, iz] = r_mat[k, iz, ix] = mu * (rf[2] - rf[1])
            r_mat[k, iy, iz] = r_mat[k, iz, iy] = mu * (rf[4] - rf[3])
        base = 3 * n_legs[k]
        for wh in range(n_w):
            rho_t[k, wh] = _row_rho(-tau_max, tau_max, rho, e_t[k, wh], cost_scale, rho_min, rho_eq_scale)
            rho_m[k, wh] = _row_rho(mom_lo[k, wh], mom_hi[k, wh], rho, e_m[k, wh], cost_scale, rho_min, rho_eq_scale)
            r_mat[k, base + wh, base + wh] += rho_t[k, wh]
            q_diag[k, N_BASE + wh] += rho_m[k, wh]


@njit
def _foot_rows(u: np.ndarray, k: int, s: int, mu: float, out: np.ndarray) -> None:
    """C f for the s-th stance foot (compact u): f_z, f_x − μ f_z, f_x + μ f_z, f_y − μ f_z, f_y + μ f_z."""
    fx, fy, fz = u[k, 3 * s], u[k, 3 * s + 1], u[k, 3 * s + 2]
    out[0], out[1], out[2], out[3], out[4] = fz, fx - mu * fz, fx + mu * fz, fy - mu * fz, fy + mu * fz


@njit
def _dual_product(a_off: np.ndarray, bt_t: np.ndarray, n_legs: np.ndarray, legs: np.ndarray, mu: float,
                  y_f: np.ndarray, y_t: np.ndarray, y_m: np.ndarray, costate: np.ndarray, out_x: np.ndarray,
                  out_u: np.ndarray) -> None:
    """Cᵀ y + Dᵀ y_D with y_D = −ν (D w = X_k − A_k X_{k−1} − B_k U_k): on X_k, C_xᵀ y − ν_k + A_{k+1}ᵀ ν_{k+1};
    on U_k (compact), C_uᵀ y + B_kᵀ ν_k."""
    n = out_x.shape[0]
    n_w = y_t.shape[1]
    for k in range(n):
        ox, ck = out_x[k], costate[k]
        if k + 1 < n:
            cn, off = costate[k + 1], a_off[k + 1]
            for i in range(NXP):
                ox[i] = cn[i] - ck[i]
            for e in range(N_OFF):
                ox[A_OFF_COLS[e]] += off[e] * cn[A_OFF_ROWS[e]]
        else:
            for i in range(NXP):
                ox[i] = -ck[i]
        btk, ou = bt_t[k], out_u[k]
        for a in range(MU):
            acc = 0.0
            for j in range(NXP):
                acc += ck[j] * btk[j, a]
            ou[a] = acc
        ns = n_legs[k]
        for wh in range(n_w):
            ox[N_BASE + wh] += y_m[k, wh]
            ou[3 * ns + wh] += y_t[k, wh]
        for s in range(ns):
            yf = y_f[k, legs[k, s]]
            ou[3 * s] += yf[1] + yf[2]
            ou[3 * s + 1] += yf[3] + yf[4]
            ou[3 * s + 2] += yf[0] + mu * (yf[2] - yf[1] + yf[4] - yf[3])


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
def admm_solve(q_weights: np.ndarray, r_diag: np.ndarray, force_lo: np.ndarray, force_hi: np.ndarray, mu: float,
               tau_max: float, d_x: np.ndarray, d_u: np.ndarray, e_f: np.ndarray, e_t: np.ndarray, e_m: np.ndarray,
               cost_scale: float, settings_f: np.ndarray, settings_i: np.ndarray, it: np.ndarray, good: np.ndarray,
               wx: np.ndarray, wu: np.ndarray, wm: np.ndarray, wb: np.ndarray, wt: np.ndarray, wf: np.ndarray,
               ww: np.ndarray, a_off: np.ndarray, ints: np.ndarray, info: np.ndarray) -> int:
    """One QP solve from the warm start in `it` (layout: `iterate_size`) on the stage model `stage_model` wrote
    into the workspace (`Workspace`: a_off, wb[B_BT], wt[T_BT], wx[X_C], ints), wx[X_QX] the linear state cost
    (N, NXP) and ww[W_LO], ww[W_HI] the momentum bounds; returns a status code.

    On SOLVED, `good` takes a copy of `it`; otherwise `it` goes back to `good` (the last accepted iterate).
    info = [iterations, primal residual, dual residual, ρ] (residuals of the equilibrated QP, ∞-norm).
    """
    n = a_off.shape[0]
    nu = r_diag.shape[0]
    n_w = ww.shape[2]
    nx = q_weights.shape[0]
    eps_abs, eps_rel, eps_pinf, sigma, alpha = settings_f[0], settings_f[1], settings_f[2], settings_f[3], settings_f[4]
    rho_min, rho_max, rho_eq_scale, adapt_tol = settings_f[5], settings_f[6], settings_f[7], settings_f[8]
    max_iter, check_every, adapt_every = settings_i[0], settings_i[1], settings_i[2]
    nf = N_LEGS * ROWS_PER_FOOT
    o = 0
    x = it[o:o + n * NXP].reshape((n, NXP))
    o += n * NXP
    u_full = it[o:o + n * nu].reshape((n, nu))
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
    costate = it[o:o + n * NXP].reshape((n, NXP))
    o += n * NXP
    gait = it[o:o + n * N_LEGS].reshape((n, N_LEGS))
    rho = settings_f[9]  # every tick starts at the set ρ (its factorization is new anyway)

    idx, n_in, legs, n_legs = _index_views(ints, n)
    c, q_x, q_diag, pc, sig_x, q_lin = wx[X_C], wx[X_QX], wx[X_QDIAG], wx[X_PC], wx[X_SIGX], wx[X_QLIN]
    xt, nut, d_costate, at_x = wx[X_XT], wx[X_NUT], wx[X_DNU], wx[X_ATX]
    sig_u, du, r_lin, ut, u, at_u, w = wu[U_SIGU], wu[U_DU], wu[U_RLIN], wu[U_UT], wu[U_U], wu[U_ATU], wu[U_W]
    r_mat, h_inv, bt, gain, bt_t, gain_t = wm[M_R], wm[M_HINV], wb[B_BT], wb[B_GAIN], wt[T_BT], wt[T_GAIN]
    rho_f, dy_f = wf[F_RHO], wf[F_DY]
    rho_t, rho_m, dy_t, dy_m, mom_lo, mom_hi = ww[W_RHOT], ww[W_RHOM], ww[W_DYT], ww[W_DYM], ww[W_LO], ww[W_HI]
    rows = np.empty(ROWS_PER_FOOT)
    rows_t = np.empty(ROWS_PER_FOOT)

    for k in range(n):
        for leg in range(N_LEGS):
            stance = False
            for s in range(n_legs[k]):
                stance = stance or legs[k, s] == leg
            if not stance:  # swing feet: no force, no rows
                u_full[k, 3 * leg:3 * leg + 3] = 0.0
                z_f[k, leg, :] = 0.0
                y_f[k, leg, :] = 0.0
                dy_f[k, leg, :] = 0.0
                rho_f[k, leg, :] = 0.0
            elif gait[k, leg] == 0.0:
                # A foot new in stance at this step (the gait moves through the horizon a step every 25 ms)
                # starts from its neighbouring step's forces and multipliers, where it stood there.
                src = k + 1 if k + 1 < n and gait[k + 1, leg] != 0.0 else k - 1
                if src >= 0 and gait[src, leg] != 0.0:
                    u_full[k, 3 * leg:3 * leg + 3] = u_full[src, 3 * leg:3 * leg + 3]
                    z_f[k, leg, :] = z_f[src, leg, :]
                    y_f[k, leg, :] = y_f[src, leg, :]
    for k in range(n):
        for leg in range(N_LEGS):
            gait[k, leg] = 0.0
        for s in range(n_legs[k]):
            gait[k, legs[k, s]] = 1.0
    width = MU  # the narrowest compiled input width holding every step's inputs (`INPUT_WIDTHS`)
    for candidate in INPUT_WIDTHS[::-1]:
        if n_in.max() <= candidate:
            width = candidate
    for k in range(n):
        for a in range(MU):
            if a < n_in[k]:
                j = idx[k, a]
                u[k, a] = u_full[k, j]
                du[k, a] = d_u[k, j]
                sig_u[k, a] = sigma / (cost_scale * d_u[k, j] * d_u[k, j])
            else:  # and the sweep's inputs past n_in, which it writes within the width only
                u[k, a] = du[k, a] = sig_u[k, a] = ut[k, a] = 0.0
        for i in range(NXP):
            sig_x[k, i] = sigma / (cost_scale * d_x[k, i] * d_x[k, i]) if i < nx else 0.0

    status = MAX_ITER
    prim_res = dual_res = pw_norm = aty_norm = q_norm = np.inf
    refactor = True
    iteration = 0
    while iteration < max_iter:
        if refactor:
            _kkt(rho, n_legs, legs, force_lo, force_hi, tau_max, mom_lo, mom_hi, e_f, e_t, e_m, cost_scale, rho_min,
                 rho_eq_scale, q_weights, r_diag, sig_x, sig_u, idx, n_in, mu, rho_f, rho_t, rho_m, q_diag, r_mat)
            if width == 8:
                factorized = _factorize_8(a_off, bt, bt_t, n_in, c, q_diag, r_mat, h_inv, gain, gain_t, pc)
            elif width == 12:
                factorized = _factorize_12(a_off, bt, bt_t, n_in, c, q_diag, r_mat, h_inv, gain, gain_t, pc)
            else:
                factorized = _factorize_16(a_off, bt, bt_t, n_in, c, q_diag, r_mat, h_inv, gain, gain_t, pc)
            if not factorized:
                status = NUMERICAL_FAILURE
                break
            refactor = False
        iteration += 1
        # Linear terms of the x-update: q − Σ wᵏ − Cᵀ (Ρ zᵏ − yᵏ).
        for k in range(n):
            ql, xk, sx, qx = q_lin[k], x[k], sig_x[k], q_x[k]
            for i in range(NXP):
                ql[i] = qx[i] - sx[i] * xk[i]
            rl, uk, su = r_lin[k], u[k], sig_u[k]
            for a in range(MU):
                rl[a] = -su[a] * uk[a]
            ns = n_legs[k]
            for wh in range(n_w):
                ql[N_BASE + wh] -= rho_m[k, wh] * z_m[k, wh] - y_m[k, wh]
                rl[3 * ns + wh] -= rho_t[k, wh] * z_t[k, wh] - y_t[k, wh]
            for s in range(ns):
                leg = legs[k, s]
                t = rows
                for j in range(ROWS_PER_FOOT):
                    t[j] = rho_f[k, leg, j] * z_f[k, leg, j] - y_f[k, leg, j]
                rl[3 * s] -= t[1] + t[2]
                rl[3 * s + 1] -= t[3] + t[4]
                rl[3 * s + 2] -= t[0] + mu * (t[2] - t[1] + t[4] - t[3])
        if width == 8:
            _riccati_solve_8(a_off, bt, bt_t, n_in, c, q_diag, q_lin, r_lin, h_inv, gain, gain_t, pc, w, xt, ut, nut)
        elif width == 12:
            _riccati_solve_12(a_off, bt, bt_t, n_in, c, q_diag, q_lin, r_lin, h_inv, gain, gain_t, pc, w, xt, ut,
                              nut)
        else:
            _riccati_solve_16(a_off, bt, bt_t, n_in, c, q_diag, q_lin, r_lin, h_inv, gain, gain_t, pc, w, xt, ut,
                              nut)
        # Relaxation, projection, dual update.
        for k in range(n):
            xk, xtk, ck, ntk, dck = x[k], xt[k], costate[k], nut[k], d_costate[k]
            for i in range(NXP):
                xk[i] = alpha * xtk[i] + (1.0 - alpha) * xk[i]
                dck[i] = alpha * (ntk[i] - ck[i])
                ck[i] += dck[i]
            uk, utk = u[k], ut[k]
            for a in range(MU):
                uk[a] = alpha * utk[a] + (1.0 - alpha) * uk[a]
            ns = n_legs[k]
            for s in range(ns):
                leg = legs[k, s]
                _foot_rows(ut, k, s, mu, rows_t)
                for j in range(ROWS_PER_FOOT):
                    zeta = alpha * rows_t[j] + (1.0 - alpha) * z_f[k, leg, j]
                    r = rho_f[k, leg, j]
                    z_new = _clip(zeta + y_f[k, leg, j] / r, force_lo[j], force_hi[j])
                    dy = r * (zeta - z_new)
                    y_f[k, leg, j] += dy
                    dy_f[k, leg, j] = dy
                    z_f[k, leg, j] = z_new
            for wh in range(n_w):
                zeta = alpha * utk[3 * ns + wh] + (1.0 - alpha) * z_t[k, wh]
                z_new = _clip(zeta + y_t[k, wh] / rho_t[k, wh], -tau_max, tau_max)
                dy = rho_t[k, wh] * (zeta - z_new)
                y_t[k, wh] += dy
                dy_t[k, wh] = dy
                z_t[k, wh] = z_new
                zeta = alpha * xtk[N_BASE + wh] + (1.0 - alpha) * z_m[k, wh]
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
            ns = n_legs[k]
            for s in range(ns):
                leg = legs[k, s]
                _foot_rows(u, k, s, mu, rows)
                for j in range(ROWS_PER_FOOT):
                    e = e_f[k, leg, j]
                    prim_res = max(prim_res, e * abs(rows[j] - z_f[k, leg, j]))
                    cw_norm = max(cw_norm, e * abs(rows[j]))
                    z_norm = max(z_norm, e * abs(z_f[k, leg, j]))
            for wh in range(n_w):
                e = e_t[k, wh]
                ut_w = u[k, 3 * ns + wh]
                prim_res = max(prim_res, e * abs(ut_w - z_t[k, wh]))
                cw_norm = max(cw_norm, e * abs(ut_w))
                z_norm = max(z_norm, e * abs(z_t[k, wh]))
                e = e_m[k, wh]
                prim_res = max(prim_res, e * abs(x[k, N_BASE + wh] - z_m[k, wh]))
                cw_norm = max(cw_norm, e * abs(x[k, N_BASE + wh]))
                z_norm = max(z_norm, e * abs(z_m[k, wh]))
        if not math.isfinite(prim_res):
            status = NUMERICAL_FAILURE
            break
        # The dual residual only where it decides something (a primal residual within tolerance, or ρ
        # adaptation); the infeasibility certificate only where the primal test fails (it cannot pass otherwise).
        primal_ok = prim_res <= eps_abs + eps_rel * max(cw_norm, z_norm)
        if primal_ok or adapt:
            _dual_product(a_off, bt_t, n_legs, legs, mu, y_f, y_t, y_m, costate, at_x, at_u)
            dual_res = pw_norm = aty_norm = q_norm = 0.0
            for k in range(n):
                for i in range(nx):
                    s = cost_scale * d_x[k, i]
                    pw = q_weights[i] * x[k, i]
                    dual_res = max(dual_res, s * abs(pw + q_x[k, i] + at_x[k, i]))
                    pw_norm = max(pw_norm, s * abs(pw))
                    aty_norm = max(aty_norm, s * abs(at_x[k, i]))
                    q_norm = max(q_norm, s * abs(q_x[k, i]))
                for a in range(n_in[k]):
                    s = cost_scale * du[k, a]
                    pw = r_diag[idx[k, a]] * u[k, a]
                    dual_res = max(dual_res, s * abs(pw + at_u[k, a]))
                    pw_norm = max(pw_norm, s * abs(pw))
                    aty_norm = max(aty_norm, s * abs(at_u[k, a]))
            if not math.isfinite(dual_res):
                status = NUMERICAL_FAILURE
                break
        if check:
            if (primal_ok and dual_res <= eps_abs + eps_rel * max(pw_norm, aty_norm, q_norm)
                    and _gap_small(x, u, q_x, q_weights, r_diag, idx, n_in, n_legs, legs, force_lo, force_hi,
                                   tau_max, mom_lo, mom_hi, y_f, y_t, y_m, costate, c, cost_scale, eps_abs, eps_rel)):
                status = SOLVED
                break
            if not primal_ok and _primal_infeasible(a_off, bt_t, c, n_legs, legs, mu, force_lo, force_hi, tau_max,
                                                    mom_lo, mom_hi, e_f, e_t, e_m, d_x, du, n_in, dy_f, dy_t, dy_m,
                                                    d_costate, eps_pinf, at_x, at_u):
                status = PRIMAL_INFEASIBLE
                break
        if adapt:
            p_norm = prim_res / (max(cw_norm, z_norm) + 1e-30)
            d_norm = dual_res / (max(pw_norm, aty_norm, q_norm) + 1e-30)
            rho_new = _clip(rho * math.sqrt(p_norm / (d_norm + 1e-30)), rho_min, rho_max)
            if rho_new > adapt_tol * rho or rho_new < rho / adapt_tol:
                rho = rho_new
                refactor = True
    for k in range(n):  # the compact inputs back into the full layout
        for a in range(n_in[k]):
            u_full[k, idx[k, a]] = u[k, a]
    info[0], info[1], info[2], info[3] = iteration, prim_res, dual_res, rho
    if status == SOLVED:
        good[:] = it
    else:
        it[:] = good
    return status


@njit
def _gap_small(x: np.ndarray, u: np.ndarray, q_x: np.ndarray, q_weights: np.ndarray, r_diag: np.ndarray,
               idx: np.ndarray, n_in: np.ndarray, n_legs: np.ndarray, legs: np.ndarray, force_lo: np.ndarray,
               force_hi: np.ndarray, tau_max: float, mom_lo: np.ndarray, mom_hi: np.ndarray, y_f: np.ndarray,
               y_t: np.ndarray, y_m: np.ndarray, costate: np.ndarray, c: np.ndarray, cost_scale: float,
               eps_abs: float, eps_rel: float) -> bool:
    """OSQP's duality-gap test, equilibrated: c |wᵀPw + qᵀw + S(y)| ≤ eps_abs + eps_rel c max(|wᵀPw|, |qᵀw|,
    |S(y)|), S the support function of the bounds (the dynamics rows contribute b_Dᵀ y_D = −Σ c_kᵀ ν_k)."""
    n = x.shape[0]
    nx = q_weights.shape[0]
    n_w = y_t.shape[1]
    wpw = qw = sup = 0.0
    for k in range(n):
        for i in range(nx):
            wpw += q_weights[i] * x[k, i] * x[k, i]
            qw += q_x[k, i] * x[k, i]
            sup -= c[k, i] * costate[k, i]
        for a in range(n_in[k]):
            wpw += r_diag[idx[k, a]] * u[k, a] * u[k, a]
        for s in range(n_legs[k]):
            leg = legs[k, s]
            for j in range(ROWS_PER_FOOT):
                sup += _support(y_f[k, leg, j], force_lo[j], force_hi[j])
        for wh in range(n_w):
            sup += _support(y_t[k, wh], -tau_max, tau_max) + _support(y_m[k, wh], mom_lo[k, wh], mom_hi[k, wh])
    return cost_scale * abs(wpw + qw + sup) <= eps_abs + eps_rel * cost_scale * max(abs(wpw), abs(qw), abs(sup))


@njit
def _primal_infeasible(a_off: np.ndarray, bt_t: np.ndarray, c: np.ndarray, n_legs: np.ndarray, legs: np.ndarray,
                       mu: float, force_lo: np.ndarray, force_hi: np.ndarray, tau_max: float, mom_lo: np.ndarray,
                       mom_hi: np.ndarray, e_f: np.ndarray, e_t: np.ndarray, e_m: np.ndarray, d_x: np.ndarray,
                       du: np.ndarray, n_in: np.ndarray, dy_f: np.ndarray, dy_t: np.ndarray, dy_m: np.ndarray,
                       d_costate: np.ndarray, eps_pinf: float, at_x: np.ndarray, at_u: np.ndarray) -> bool:
    """OSQP's certificate on the last dual step δy (rows) and δν (dynamics, y_D = −ν), equilibrated:
    ‖D Aᵀ δy‖ ≤ ε ‖E⁻¹ δy‖ and uᵀ δy₊ + lᵀ δy₋ < −ε ‖E⁻¹ δy‖ (the cost scale c cancels)."""
    n = c.shape[0]
    n_w = dy_t.shape[1]
    norm_dy = support = 0.0
    for k in range(n):
        for s in range(n_legs[k]):
            leg = legs[k, s]
            for j in range(ROWS_PER_FOOT):
                dy = _recession_dy(dy_f[k, leg, j], force_lo[j], force_hi[j])
                dy_f[k, leg, j] = dy
                norm_dy = max(norm_dy, abs(dy) / e_f[k, leg, j])
                support += _support(dy, force_lo[j], force_hi[j])
        for wh in range(n_w):
            norm_dy = max(norm_dy, abs(dy_t[k, wh]) / e_t[k, wh], abs(dy_m[k, wh]) / e_m[k, wh])
            support += _support(dy_t[k, wh], -tau_max, tau_max) + _support(dy_m[k, wh], mom_lo[k, wh], mom_hi[k, wh])
        for i in range(NXP):
            norm_dy = max(norm_dy, abs(d_costate[k, i]))
            support -= c[k, i] * d_costate[k, i]
    if norm_dy < 1e-30 or support >= -eps_pinf * norm_dy:
        return False
    _dual_product(a_off, bt_t, n_legs, legs, mu, dy_f, dy_t, dy_m, d_costate, at_x, at_u)
    for k in range(n):
        for i in range(NXP):  # the padding's entries are 0
            if d_x[k, i] * abs(at_x[k, i]) > eps_pinf * norm_dy:
                return False
        for a in range(n_in[k]):
            if du[k, a] * abs(at_u[k, a]) > eps_pinf * norm_dy:
                return False
    return True


@njit
def structured_tick(rpy_rad: np.ndarray, com_world_m: np.ndarray, ang_vel_world_rad_s: np.ndarray,
                    lin_vel_world_m_s: np.ndarray, wheel_momentum_nms: np.ndarray, feet_rel_com_world_m: np.ndarray,
                    contact: np.ndarray, ref_rpy_rad: np.ndarray, ref_com_world_m: np.ndarray,
                    ref_ang_vel_world: np.ndarray, ref_lin_vel_world: np.ndarray, model_f: np.ndarray,
                    q_weights: np.ndarray, r_diag: np.ndarray, force_lo: np.ndarray, force_hi: np.ndarray,
                    momentum_max_nms: np.ndarray, d_x: np.ndarray, d_u: np.ndarray, e_f: np.ndarray, e_t: np.ndarray,
                    e_m: np.ndarray, settings_f: np.ndarray, settings_i: np.ndarray, it: np.ndarray, good: np.ndarray,
                    wx: np.ndarray, wu: np.ndarray, wm: np.ndarray, wb: np.ndarray, wt: np.ndarray, wf: np.ndarray,
                    ww: np.ndarray, a_off: np.ndarray, ints: np.ndarray, info: np.ndarray, x0: np.ndarray,
                    forces_out: np.ndarray, wheel_torque_out: np.ndarray, states_out: np.ndarray,
                    first_forces_out: np.ndarray) -> int:
    """A whole MPC tick of `convex_mpc` for this solver, in one call: x_0 (into x0) from the measured state,
    x^ref (`reference_states`, roll raised by K_φ ρ_x), the local frame's origin (x_0's yaw and horizontal CoM),
    linear cost q = Q (origin − x^ref), momentum bounds |ρ_{k+1}| ≤ max(ρ_max, |ρ_0| − (k+1) dt τ_max), step k
    linearized at the yaw of x_k (ψ_0 measured, then x^ref), the solve, and on SOLVED the plan (forces within
    the cone, torques within ±τ_max, states in the world frame) and the first step's forces (0 on the feet in
    swing now). Returns the status (NON_FINITE_INPUT: nothing solved).

    model_f = [dt, mass, gravity, μ, τ_max, f_z min, f_z max, cost scale, K_φ, I_B⁻¹ (9, row-major),
    wheel axes (3 n_w, row-major)]; the workspace as in `admm_solve`.
    """
    n = contact.shape[0]
    nx = x0.shape[0]
    nu = r_diag.shape[0]
    n_w = nu - N_FORCES
    dt_s, mass_kg, gravity, mu, tau_max = model_f[0], model_f[1], model_f[2], model_f[3], model_f[4]
    fz_min, fz_max, cost_scale, k_phi = model_f[5], model_f[6], model_f[7], model_f[8]
    inertia_inv = model_f[9:18].reshape((3, 3))
    axes = model_f[18:18 + 3 * n_w].reshape((n_w, 3))
    roll_offset_rad = 0.0
    for a in range(3):
        x0[a], x0[3 + a], x0[6 + a], x0[9 + a] = rpy_rad[a], com_world_m[a], ang_vel_world_rad_s[a], \
            lin_vel_world_m_s[a]
    for wh in range(n_w):
        x0[N_BASE + wh] = wheel_momentum_nms[wh]
        roll_offset_rad += k_phi * axes[wh, 0] * wheel_momentum_nms[wh]  # ρ_x = Σ_j W_jx ρ_j
    x_ref = states_out  # x^ref first, the plan's states once solved
    reference_states(ref_rpy_rad, ref_com_world_m, ref_ang_vel_world, ref_lin_vel_world, x0[2], roll_offset_rad,
                     x_ref)
    if not (np.isfinite(x0).all() and np.isfinite(feet_rel_com_world_m).all() and np.isfinite(x_ref).all()):
        return NON_FINITE_INPUT
    origin = np.zeros(nx)
    origin[2:5] = x0[2:5]
    x0_local = x0 - origin
    yaw = np.empty(n)
    yaw[0] = x0[2]
    for k in range(1, n):
        yaw[k] = x_ref[k - 1, 2]
    q_x, mom_lo, mom_hi = wx[X_QX], ww[W_LO], ww[W_HI]
    for k in range(n):
        for j in range(NXP):
            q_x[k, j] = (origin[j] - x_ref[k, j]) * q_weights[j] if j < nx else 0.0
        for wh in range(n_w):
            bound = max(momentum_max_nms[wh], abs(x0[N_BASE + wh]) - (k + 1) * dt_s * tau_max)
            mom_lo[k, wh], mom_hi[k, wh] = -bound, bound
    stage_model(yaw, feet_rel_com_world_m, contact, dt_s, inertia_inv, axes, mass_kg, gravity, x0_local, a_off,
                wb[B_BT], wt[T_BT], wx[X_C], ints)
    status = admm_solve(q_weights, r_diag, force_lo, force_hi, mu, tau_max, d_x, d_u, e_f, e_t, e_m, cost_scale,
                        settings_f, settings_i, it, good, wx, wu, wm, wb, wt, wf, ww, a_off, ints, info)
    if status != SOLVED:
        return status
    u_full = it[n * NXP:n * NXP + n * nu].reshape((n, nu))
    for k in range(n):
        for j in range(nx):
            states_out[k, j] = it[k * NXP + j] + origin[j]
        for leg in range(N_LEGS):  # within the cone and the normal-force box (0 on swing feet)
            fz = _clip(u_full[k, 3 * leg + 2], fz_min, fz_max) if contact[k, leg] else 0.0
            limit = mu * fz
            forces_out[k, leg, 0] = _clip(u_full[k, 3 * leg], -limit, limit)
            forces_out[k, leg, 1] = _clip(u_full[k, 3 * leg + 1], -limit, limit)
            forces_out[k, leg, 2] = fz
        for wh in range(n_w):
            wheel_torque_out[k, wh] = _clip(u_full[k, N_FORCES + wh], -tau_max, tau_max)
    for leg in range(N_LEGS):
        for a in range(3):
            first_forces_out[leg, a] = forces_out[0, leg, a] if contact[0, leg] else 0.0
    return SOLVED


class RiccatiAdmm:
    """The convex MPC's QP solved by `admm_solve`, its iterate kept across ticks (warm start).

    Built once per MPC with its model constants, weights, limits and OSQP's equilibration of the same QP
    (d_x (N, nx), d_u (N, nu) variable scaling, e_f (N, 4, 5), e_t and e_m (N, n_w) row scaling, cost scale).
    The MPC asks `tick`; its ticks are 2 ms apart at 500 Hz, a small part of a 25 ms step, so the previous
    iterate is the warm start as it stands (not shifted by a step).
    """

    def __init__(self, *, horizon: int, dt_s: float, mass_kg: float, inertia_base_kgm2: np.ndarray,
                 wheel_axes_in_base: np.ndarray, gravity_m_s2: float, q_weights: np.ndarray, r_diag: np.ndarray,
                 mu: float, force_lo: np.ndarray, force_hi: np.ndarray, fz_min_n: float, fz_max_n: float,
                 torque_max_nm: float, momentum_max_nms: np.ndarray, d_x: np.ndarray, d_u: np.ndarray,
                 e_f: np.ndarray, e_t: np.ndarray, e_m: np.ndarray, cost_scale: float, k_phi_rad_per_nms: float,
                 settings: AdmmSettings = AdmmSettings()) -> None:
        n, n_w = horizon, len(wheel_axes_in_base)
        nx, nu = N_BASE + n_w, N_FORCES + n_w
        if nx > NXP:
            raise ValueError(f"riccati_admm takes at most {NXP - N_BASE} wheels, got {n_w}")
        self.settings = settings
        self._axes = np.ascontiguousarray(wheel_axes_in_base, float).reshape(n_w, 3)
        self._model_f = np.concatenate([[dt_s, mass_kg, gravity_m_s2, mu, torque_max_nm, fz_min_n, fz_max_n,
                                         cost_scale, k_phi_rad_per_nms], np.linalg.inv(inertia_base_kgm2).ravel(),
                                        self._axes.ravel()])
        self._q_weights, self._r_diag = np.asarray(q_weights, float), np.asarray(r_diag, float)
        self._force_lo, self._force_hi = np.asarray(force_lo, float), np.asarray(force_hi, float)
        self._momentum_max = np.asarray(momentum_max_nms, float).reshape(n_w)
        self._d_x = np.ones((n, NXP))
        self._d_x[:, :nx] = d_x
        self._d_u = np.ascontiguousarray(d_u, float)
        self._e_f, self._e_t, self._e_m = (np.ascontiguousarray(a, float) for a in (e_f, e_t, e_m))
        self._settings_f, self._settings_i = settings.packed()
        self._it, self._good = np.empty(iterate_size(n, nu, n_w)), np.empty(iterate_size(n, nu, n_w))
        self.work = Workspace.zeros(n, n_w)
        self._n, self._nx, self._nu = n, nx, nu
        self.info = np.zeros(4)  # iterations, primal and dual residual, ρ
        self.reset()

    def reset(self) -> None:
        """Warm-start the next solve from zero."""
        self._it[:] = 0.0
        self._good[:] = self._it

    def tick(self, inp: MpcInput, feet_rel_com_world_m: np.ndarray, x0: np.ndarray, forces_out: np.ndarray,
             wheel_torque_out: np.ndarray, states_out: np.ndarray, first_forces_out: np.ndarray) -> int:
        """`structured_tick` on this MPC's constants for the measured state and references in inp (feet
        (N, 4, 3)): the status; x0 (nx) filled, and on SOLVED the plan and first-step forces in the outputs."""
        wk = self.work
        return structured_tick(
            inp.rpy_rad, inp.com_world_m, inp.ang_vel_world_rad_s, inp.lin_vel_world_m_s, inp.wheel_momentum_nms,
            feet_rel_com_world_m, inp.contact_schedule, inp.ref_rpy_rad, inp.ref_com_world_m, inp.ref_ang_vel_world,
            inp.ref_lin_vel_world, self._model_f, self._q_weights, self._r_diag, self._force_lo, self._force_hi,
            self._momentum_max, self._d_x, self._d_u, self._e_f, self._e_t, self._e_m, self._settings_f,
            self._settings_i, self._it, self._good, wk.x, wk.u, wk.m, wk.b, wk.t, wk.f, wk.w, wk.a_off, wk.ints,
            self.info, x0, forces_out, wheel_torque_out, states_out, first_forces_out)

    def solve(self, yaw_rad: np.ndarray, feet_rel_com_world_m: np.ndarray, x0_local: np.ndarray, q_x: np.ndarray,
              contact: np.ndarray, momentum_lo: np.ndarray, momentum_hi: np.ndarray) -> tuple[int, np.ndarray,
                                                                                              np.ndarray]:
        """The QP at given linearization yaws (N,), feet (N, 4, 3), local x_0, linear state cost q_x (N, nx) and
        momentum bounds (N, n_w), from the warm start: (status, X (N, nx), U (N, nu)), views of the iterate
        (the last accepted one if the status is not SOLVED), valid until the next solve."""
        n, nx, nu, wk, mf = self._n, self._nx, self._nu, self.work, self._model_f
        stage_model(yaw_rad, feet_rel_com_world_m, contact, mf[0], mf[9:18].reshape(3, 3), self._axes, mf[1], mf[2],
                    x0_local, wk.a_off, wk.b[B_BT], wk.t[T_BT], wk.x[X_C], wk.ints)
        wk.x[X_QX] = 0.0
        wk.x[X_QX, :, :nx] = q_x
        wk.w[W_LO], wk.w[W_HI] = momentum_lo, momentum_hi
        status = admm_solve(self._q_weights, self._r_diag, self._force_lo, self._force_hi, mf[3], mf[4], self._d_x,
                            self._d_u, self._e_f, self._e_t, self._e_m, mf[7], self._settings_f, self._settings_i,
                            self._it, self._good, wk.x, wk.u, wk.m, wk.b, wk.t, wk.f, wk.w, wk.a_off, wk.ints,
                            self.info)
        x = self._it[: n * NXP].reshape(n, NXP)[:, :nx]
        u = self._it[n * NXP: n * NXP + n * nu].reshape(n, nu)
        return status, x, u
