"""Primal-dual interior point for complementarity residuals (thesis §3.2.2, eq. 3.21–3.24).

Solves r(w; κ) = 0 where the last rows are the central-path rows x ∘ z − κ 1 (x = w[x_index],
z = w[z_index], both kept strictly positive) and the other rows are equalities. Mehrotra
predictor-corrector: the affine step (κ = 0) gives μ_aff, the centring target is κ_c = max(σ μ, κ_target)
with σ = (μ_aff / μ)³, and the corrector adds Δx_aff ∘ Δz_aff while κ_c > κ_target. Steps are cut by the
fraction-to-boundary rule (x + α Δx ≥ (1 − τ) x) and a backtracking (Armijo) line search on the
equality rows ‖r_eq(w)‖₂, which do not depend on κ (a merit that includes the central rows moves with
κ_c and was seen to stall the search on the contact problems).

Converged when ‖equality rows‖∞ ≤ residual_tol and max |x ∘ z − κ_target| ≤ central_tol. A solve that
does not converge returns status != "converged"; `IPResult.require` turns that into SolverFailed, and
callers that use the solution must call it (the simulator does).
"""

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from quadcal.errors import SolverFailed


@dataclass(frozen=True)
class IPOptions:
    """Interior-point settings; κ_target = 0 asks for hard contact."""

    kappa_target: float = 0.0
    residual_tol: float = 1e-8
    central_tol: float = 1e-8
    max_iterations: int = 100
    boundary_fraction: float = 0.995
    max_backtracks: int = 12
    armijo: float = 1e-4
    merit_floor: float = 1e-9


@dataclass
class IPResult:
    """Solution and status of one interior-point solve."""

    w: np.ndarray
    status: str
    iterations: int
    residual_inf: float
    central_error: float

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    def require(self, what: str) -> "IPResult":
        """Return self if converged, else raise SolverFailed naming `what`."""
        if not self.converged:
            raise SolverFailed(f"{what}: interior point {self.status} after {self.iterations} iterations "
                               f"(residual {self.residual_inf:.2e}, complementarity error {self.central_error:.2e})")
        return self


@dataclass(frozen=True)
class ComplementarityProblem:
    """r(w, κ), ∂r/∂w(w) and the positions of the complementarity pairs and central rows."""

    residual: Callable[[np.ndarray, float], np.ndarray]
    jacobian: Callable[[np.ndarray], np.ndarray]
    x_index: slice
    z_index: slice
    central_rows: slice


def fraction_to_boundary(v: np.ndarray, dv: np.ndarray, tau: float) -> float:
    """Largest α ≤ 1 with v + α dv ≥ (1 − τ) v for v > 0."""
    negative = dv < 0.0
    if not np.any(negative):
        return 1.0
    return float(min(1.0, np.min(-tau * v[negative] / dv[negative])))


def solve(problem: ComplementarityProblem, w0: np.ndarray, options: IPOptions = IPOptions()) -> IPResult:
    """Mehrotra predictor-corrector from w0 (its x and z parts must be > 0)."""
    w = np.array(w0, dtype=float)
    xs, zs, central = problem.x_index, problem.z_index, problem.central_rows
    kappa_t = options.kappa_target
    eq_mask = np.ones(w.size, dtype=bool)
    eq_mask[central] = False
    if np.any(w[xs] <= 0.0) or np.any(w[zs] <= 0.0):
        raise ValueError("interior point needs x > 0 and z > 0 at the start")
    for iteration in range(options.max_iterations + 1):
        r = problem.residual(w, kappa_t)
        if not np.all(np.isfinite(r)):
            return IPResult(w, "nonfinite", iteration, float("inf"), float("inf"))
        residual_inf = float(np.max(np.abs(r[eq_mask])))
        central_err = float(np.max(np.abs(r[central])))
        if residual_inf <= options.residual_tol and central_err <= options.central_tol:
            return IPResult(w, "converged", iteration, residual_inf, central_err)
        if iteration == options.max_iterations:
            break
        lu = sla.lu_factor(problem.jacobian(w), check_finite=False)
        x, z = w[xs], w[zs]
        mu = float(np.mean(x * z))
        r_target = r
        kappa_c = kappa_t
        if mu > kappa_t:
            r_aff = r.copy()
            r_aff[central] += kappa_t
            d_aff = -sla.lu_solve(lu, r_aff, check_finite=False)
            dx_a, dz_a = d_aff[xs], d_aff[zs]
            alpha_aff = min(fraction_to_boundary(x, dx_a, 1.0), fraction_to_boundary(z, dz_a, 1.0))
            mu_aff = float(np.mean((x + alpha_aff * dx_a) * (z + alpha_aff * dz_a)))
            sigma = (mu_aff / mu) ** 3
            kappa_c = max(sigma * mu, kappa_t)
            r_target = r.copy()
            r_target[central] += kappa_t - kappa_c
            if kappa_c > kappa_t:
                r_corr = r_target.copy()
                r_corr[central] += dx_a * dz_a
                d = -sla.lu_solve(lu, r_corr, check_finite=False)
            else:
                d = -sla.lu_solve(lu, r_target, check_finite=False)
        else:
            d = -sla.lu_solve(lu, r, check_finite=False)
        tau = options.boundary_fraction
        alpha = min(fraction_to_boundary(x, d[xs], tau), fraction_to_boundary(z, d[zs], tau))
        merit = float(np.linalg.norm(r[eq_mask]))
        for _ in range(options.max_backtracks):
            merit_trial = float(np.linalg.norm(problem.residual(w + alpha * d, kappa_t)[eq_mask]))
            if merit_trial <= max((1.0 - options.armijo * alpha) * merit, options.merit_floor):
                break
            alpha *= 0.5
        w = w + alpha * d
    return IPResult(w, "max_iterations", options.max_iterations, residual_inf, central_err)
