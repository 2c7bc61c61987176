"""Linearized contact-implicit dynamics about reference knots (thesis eq. 3.28–3.29), structured solve.

At knot (w̄, θ̄) the linear rows (dynamics, distance, cone, MDP) are replaced by
C (w − w̄) + D (θ − θ̄) + r̄ = 0, computed offline; online only the central rows x ∘ z = κ change.
With w = (q₂, x, z) the linear rows have the fixed block structure

    dynamics  A_q δq₂ + A_x δx + D_d δθ + r̄_d = 0
    z rows    δz − G_q δq₂ − G_x δx + D_z δθ + r̄_z = 0

so the Schur complement of the fixed block A_q (factorized once) eliminates q₂ and z offline:

    q₂ = E_x x + E_θ θ + q_c,   E_x = −A_q⁻¹ A_x,  E_θ = −A_q⁻¹ D_d
    z  = S x + K_θ θ + c,       S = G_q E_x + G_x,  K_θ = G_q E_θ − D_z

leaving a 6 n_c = 24-dimensional LCP per knot, z = S x + K_θ θ + c, x ∘ z = κ, x, z > 0. Its Newton
step is
(Z X⁻¹ + S) Δx = −r_c / x + r_z with r_z = z − S x − K_θ θ − c, r_c = x ∘ z − κ, and
Δz = S Δx − r_z; the IFT sensitivity is ∂x/∂θ = −(Z X⁻¹ + S)⁻¹ K_θ (eq. 3.27). The H knots of a
horizon are solved as one batch (one LU factorization of each knot's 24 × 24 Newton matrix per
iteration, shared by the Mehrotra predictor and corrector), with per-knot fraction-to-boundary steps;
a solve can start from the tangent prediction x + ∂x/∂θ Δθ of a nearby solution (`tangent_start`).
`dense_residual` / `dense_jacobian` give the same problem as the full 66 × 66 system, for checking.
"""

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.linalg import lapack

from quadcal.cimpc.dynamics import ContactDynamics
from quadcal.cimpc.model import N_Q


@dataclass(frozen=True)
class LinearizedKnot:
    """Offline linearization of one knot: C = ∂r_L/∂w, D = ∂r_L/∂θ, r̄_L and the reduced LCP data."""

    w_ref: np.ndarray
    theta_ref: np.ndarray
    c_matrix: np.ndarray
    d_matrix: np.ndarray
    r_ref: np.ndarray
    s_matrix: np.ndarray
    k_theta: np.ndarray
    c_offset: np.ndarray
    e_x: np.ndarray
    e_theta: np.ndarray
    q_offset: np.ndarray


def linearize_knot(dynamics: ContactDynamics, w_ref: np.ndarray, theta_ref: np.ndarray) -> LinearizedKnot:
    """Linearize the linear rows of eq. 3.10–3.13 at (w̄, θ̄) and eliminate q₂ and z (Schur complement)."""
    lay = dynamics.layout
    res = dynamics.residual
    rows = lay.linear_rows
    c_mat = res.jacobian_w(w_ref, theta_ref)[rows]
    d_mat = res.jacobian_theta(w_ref, theta_ref)[rows]
    r_ref = res.residual(w_ref, theta_ref, 0.0)[rows]
    dyn = lay.dynamics_rows
    zr = slice(N_Q, rows.stop)
    if np.any(c_mat[dyn, lay.z]) or not np.array_equal(c_mat[zr, lay.z], np.eye(lay.n_pairs)):
        raise ValueError("linear rows do not have the expected block structure")
    lu = sla.lu_factor(c_mat[dyn, lay.q2])
    e_x = -sla.lu_solve(lu, c_mat[dyn, lay.x])
    e_theta = -sla.lu_solve(lu, d_mat[dyn])
    e_0 = -sla.lu_solve(lu, r_ref[dyn])
    g_q, g_x = -c_mat[zr, lay.q2], -c_mat[zr, lay.x]
    s_mat = g_q @ e_x + g_x
    k_theta = g_q @ e_theta - d_mat[zr]
    x_ref, z_ref = w_ref[lay.x], w_ref[lay.z]
    # δz = S δx + K_θ δθ + G_q e₀ − r̄_z, written in absolute variables.
    c_offset = z_ref - s_mat @ x_ref - k_theta @ theta_ref + g_q @ e_0 - r_ref[zr]
    q_offset = w_ref[lay.q2] + e_0 - e_x @ x_ref - e_theta @ theta_ref
    return LinearizedKnot(w_ref, theta_ref, c_mat, d_mat, r_ref, s_mat, k_theta, c_offset, e_x, e_theta,
                          q_offset)


def dense_residual(knot: LinearizedKnot, dynamics: ContactDynamics, w: np.ndarray, theta: np.ndarray,
                   kappa: float) -> np.ndarray:
    """Full eq. 3.28 residual: [C (w − w̄) + D (θ − θ̄) + r̄; x ∘ z − κ] (n_w)."""
    lay = dynamics.layout
    linear = knot.c_matrix @ (w - knot.w_ref) + knot.d_matrix @ (theta - knot.theta_ref) + knot.r_ref
    return np.concatenate([linear, w[lay.x] * w[lay.z] - kappa])


def dense_jacobian(knot: LinearizedKnot, dynamics: ContactDynamics, w: np.ndarray) -> np.ndarray:
    """∂/∂w of `dense_residual` (n_w, n_w): C on top, [diag z, diag x] below."""
    lay = dynamics.layout
    n = lay.n_pairs
    central = np.zeros((n, lay.n_w))
    central[:, lay.x] = np.diag(w[lay.z])
    central[:, lay.z] = np.diag(w[lay.x])
    return np.vstack([knot.c_matrix, central])


@dataclass(frozen=True)
class LCPOptions:
    """Batched linearized solve: central-path parameter and convergence tolerances."""

    kappa: float = 1e-3
    residual_tol: float = 1e-7
    central_rel_tol: float = 1e-2
    max_iterations: int = 30
    boundary_fraction: float = 0.995


@dataclass
class BatchSolution:
    """Solution of H linearized knots: x, z (H, 24), q₂ (H, 18) with ∂q₂/∂θ (H, 18, 48), and the
    contact slacks σ = L x (H, 5 n_c) with ∂σ/∂θ (H, 5 n_c, 48), see `contact_slack_map`, and
    ∂x/∂θ (H, 24, 48) for `KnotWindow.predict`."""

    x: np.ndarray
    z: np.ndarray
    q2: np.ndarray
    dq2_dtheta: np.ndarray | None
    slacks: np.ndarray
    dslacks_dtheta: np.ndarray | None
    converged: bool
    iterations: int
    dx_dtheta: np.ndarray | None = None


def _boundary_step(v: np.ndarray, dv: np.ndarray, tau: float) -> np.ndarray:
    """Per-row largest α ≤ 1 with v + α dv ≥ (1 − τ) v, for (H, n) arrays with v > 0."""
    ratio = np.full(v.shape, 1.0)
    np.divide(-tau * v, dv, out=ratio, where=dv < -tau * v)
    return ratio.min(axis=1)


def _lu_factor(matrices: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """LAPACK LU factors (getrf) of each square matrix of an (H, n, n) stack."""
    return [lapack.dgetrf(m)[:2] for m in matrices]


def _lu_solve(factors: list[tuple[np.ndarray, np.ndarray]], rhs: np.ndarray) -> np.ndarray:
    """Solutions (H, n) of M_k v_k = rhs_k from `_lu_factor` factors."""
    return np.stack([lapack.dgetrs(lu, piv, b)[0] for (lu, piv), b in zip(factors, rhs)])


def _inverse(matrices: np.ndarray) -> np.ndarray:
    """Inverse of each matrix of an (H, n, n) stack (getrf + getri; faster than numpy's batched inv
    at n = 24)."""
    return np.stack([lapack.dgetri(*lapack.dgetrf(m)[:2])[0] for m in matrices])


def tangent_start(s: np.ndarray, k_theta: np.ndarray, x: np.ndarray, z: np.ndarray, dx_dtheta: np.ndarray,
                  dtheta: np.ndarray, floor_fraction: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Warm start for data θ + Δθ (Δθ: H, 48) from x, z > 0 (H, 24) at θ with sensitivity ∂x/∂θ:
    x + ∂x/∂θ Δθ and z + S Δx + K_θ Δθ (the linear rows move with it), each kept ≥ floor_fraction of
    its old value so that the start stays interior."""
    dx = (dx_dtheta @ dtheta[:, :, None])[:, :, 0]
    dz = (s @ dx[:, :, None] + k_theta @ dtheta[:, :, None])[:, :, 0]
    return np.maximum(x + dx, floor_fraction * x), np.maximum(z + dz, floor_fraction * z)


def contact_slack_map(n_contacts: int, friction_coefficient: float) -> np.ndarray:
    """L (5 n_c, 6 n_c) with L x = [γ; μ γ_c − s₁ f₁ − s₂ f₂ for each contact c and signs s ∈ {±1}²],
    the normal forces and the faces of the friction pyramid for the net tangential force
    f = (β₁ − β₃, β₂ − β₄); x = (γ, ψ, β) as in `residual.Layout`."""
    nc = n_contacts
    out = np.zeros((5 * nc, 6 * nc))
    out[:nc, :nc] = np.eye(nc)
    faces = [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)]
    for c in range(nc):
        beta = 2 * nc + 4 * c
        for k, (s1, s2) in enumerate(faces):
            row = nc + 4 * c + k
            out[row, c] = friction_coefficient
            out[row, [beta, beta + 2]] = -s1, s1
            out[row, [beta + 1, beta + 3]] = -s2, s2
    return out


class LinearizedTrajectory:
    """Stacked linearized knots of a reference and the batched structured interior point."""

    def __init__(self, knots: list[LinearizedKnot], friction_coefficient: float) -> None:
        self.s = np.stack([k.s_matrix for k in knots])
        self.k_theta = np.stack([k.k_theta for k in knots])
        self.c_offset = np.stack([k.c_offset for k in knots])
        self.e_x = np.stack([k.e_x for k in knots])
        self.e_theta = np.stack([k.e_theta for k in knots])
        self.q_offset = np.stack([k.q_offset for k in knots])
        self.theta_ref = np.stack([k.theta_ref for k in knots])
        self.x_ref = np.stack([k.w_ref[N_Q : N_Q + k.s_matrix.shape[0]] for k in knots])
        self.z_ref = np.stack([k.w_ref[N_Q + k.s_matrix.shape[0] :] for k in knots])
        self.n_knots = len(knots)
        self.n_pairs = self.s.shape[1]
        self.n_contacts = self.n_pairs // 6
        self.slack_map = contact_slack_map(self.n_contacts, friction_coefficient)

    def window(self, knots: np.ndarray) -> "KnotWindow":
        """The arrays of knots[k] gathered once, for repeated solves over the same horizon."""
        select = np.concatenate([self.e_x[knots], np.broadcast_to(self.slack_map, (len(knots),)
                                                                   + self.slack_map.shape)], axis=1)
        return KnotWindow(self.s[knots], self.k_theta[knots], self.c_offset[knots], self.e_x[knots],
                          self.e_theta[knots], self.q_offset[knots], select, self.slack_map)

    def solve(self, knots: np.ndarray, theta: np.ndarray, x0: np.ndarray, z0: np.ndarray,
              options: LCPOptions = LCPOptions()) -> BatchSolution:
        """Solve the reduced LCPs of knots[k] at data theta[k] (H, 48) from x0, z0 > 0 (H, 24)."""
        return self.window(knots).solve(theta, x0, z0, options)

    def central_path(self, options: LCPOptions) -> BatchSolution:
        """Every knot's LCP solved at its own θ̄ with options.kappa, with sensitivities (a start for
        knots without a previous solution, see `predict`)."""
        knots = np.arange(self.n_knots)
        x0, z0 = self.reference_start(knots, 1.0)
        return self.window(knots).solve(self.theta_ref, x0, z0, options)

    def predict(self, knots: np.ndarray, central: BatchSolution, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Starts for knots[k] at data theta[k] by `tangent_start` from their `central_path` solutions."""
        assert central.dx_dtheta is not None  # central_path solves with sensitivities
        return tangent_start(self.s[knots], self.k_theta[knots], central.x[knots], central.z[knots],
                             central.dx_dtheta[knots], theta - self.theta_ref[knots])

    def reference_start(self, knots: np.ndarray, floor: float) -> tuple[np.ndarray, np.ndarray]:
        """A strictly positive start: the reference x, z of knots raised to at least `floor`."""
        return np.maximum(self.x_ref[knots], floor), np.maximum(self.z_ref[knots], floor)



@dataclass(frozen=True)
class KnotWindow:
    """Reduced-LCP data of H knots (see the module docstring) and the batched interior point."""

    s: np.ndarray
    k_theta: np.ndarray
    c_offset: np.ndarray
    e_x: np.ndarray
    e_theta: np.ndarray
    q_offset: np.ndarray
    select: np.ndarray
    slack_map: np.ndarray

    def solve(self, theta: np.ndarray, x0: np.ndarray, z0: np.ndarray, options: LCPOptions = LCPOptions(),
              sensitivities: bool = True) -> BatchSolution:
        """Solve the H reduced LCPs at data theta (H, 48) from x0, z0 > 0 (H, 24); without
        `sensitivities` the derivative fields of the result are None.

        Mehrotra centring is used while some knot's mean complementarity μ exceeds 10 κ; near the
        target the steps are plain Newton steps on x ∘ z = κ (one batched solve per iteration).
        Converged when max |r_z| ≤ residual_tol and max |x ∘ z − κ| ≤ central_rel_tol κ over all knots.
        """
        s = self.s
        c = (self.k_theta @ theta[:, :, None])[:, :, 0] + self.c_offset
        x, z = x0.copy(), z0.copy()
        kappa = options.kappa
        tau = options.boundary_fraction
        diag = np.arange(s.shape[1])
        converged = False
        iterations = 0
        newton = s.copy()
        for iterations in range(options.max_iterations + 1):
            r_z = z - (s @ x[:, :, None])[:, :, 0] - c
            xz = x * z
            converged = bool(np.abs(r_z).max() <= options.residual_tol
                             and np.abs(xz - kappa).max() <= options.central_rel_tol * kappa)
            if converged or iterations == options.max_iterations:
                break
            newton[:, diag, diag] = s[:, diag, diag] + z / x
            mu = xz.mean(axis=1, keepdims=True)
            if mu.max() > 10.0 * kappa:
                factors = _lu_factor(newton)  # one factorization for the predictor and the corrector
                dx_a = _lu_solve(factors, r_z - z)
                dz_a = (s @ dx_a[:, :, None])[:, :, 0] - r_z
                alpha_a = np.minimum(_boundary_step(x, dx_a, 1.0), _boundary_step(z, dz_a, 1.0))[:, None]
                mu_a = ((x + alpha_a * dx_a) * (z + alpha_a * dz_a)).mean(axis=1, keepdims=True)
                target = np.maximum(mu * (mu_a / mu) ** 3, kappa)
                r_c = xz - target + np.where(target > kappa, dx_a * dz_a, 0.0)
                dx = _lu_solve(factors, r_z - r_c / x)
            else:
                dx = np.linalg.solve(newton, (r_z - (xz - kappa) / x)[:, :, None])[:, :, 0]
            dz = (s @ dx[:, :, None])[:, :, 0] - r_z
            alpha = np.minimum(_boundary_step(x, dx, tau), _boundary_step(z, dz, tau))[:, None]
            x = x + alpha * dx
            z = z + alpha * dz
        q2 = (self.e_x @ x[:, :, None] + self.e_theta @ theta[:, :, None])[:, :, 0] + self.q_offset
        slacks = x @ self.slack_map.T
        if not sensitivities:
            return BatchSolution(x, z, q2, None, slacks, None, converged, iterations)
        newton[:, diag, diag] = s[:, diag, diag] + z / x
        # ∂x/∂θ = −(Z X⁻¹ + S)⁻¹ K_θ (explicit 24 × 24 inverses), ∂q₂/∂θ = E_θ + E_x ∂x/∂θ and
        # ∂σ/∂θ = L ∂x/∂θ.
        dx_dtheta = -_inverse(newton) @ self.k_theta
        chained = self.select @ dx_dtheta
        return BatchSolution(x, z, q2, self.e_theta + chained[:, :N_Q], slacks, chained[:, N_Q:], converged,
                             iterations, dx_dtheta)

    def predict(self, x: np.ndarray, z: np.ndarray, dx_dtheta: np.ndarray, dtheta: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """`tangent_start` for these knots."""
        return tangent_start(self.s, self.k_theta, x, z, dx_dtheta, dtheta)
