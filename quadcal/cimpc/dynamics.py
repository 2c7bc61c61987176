"""Contact dynamics step q₂ = s(q₀, q₁, u) of the centroidal model, its sensitivities and a simulator.

`step` solves the residual of eq. 3.9–3.18 to hard contact (κ → 0) and raises SolverFailed when the
interior point does not converge. `step_with_sensitivities` solves at a fixed central-path parameter
κ > 0 (the smoothed dynamics of FACTS §6) and differentiates the solution by the implicit function
theorem, ∂w/∂θ = −(∂r/∂w)⁻¹ ∂r/∂θ (eq. 3.25–3.27), with θ = (q₀, q₁, u).
"""

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from quadcal.cimpc import interior_point as ip
from quadcal.cimpc.model import N_Q, N_U, CentroidalModel
from quadcal.cimpc.residual import THETA_Q0, THETA_Q1, THETA_U, ContactResidual
from quadcal.cimpc.surfaces import Environment

HARD_CONTACT = ip.IPOptions(kappa_target=0.0, residual_tol=1e-8, central_tol=1e-8)


@dataclass
class StepSolution:
    """Solved step: w = (q₂, γ, ψ, β, s_φ, s_ψ, η) and the interior-point record."""

    w: np.ndarray
    result: ip.IPResult
    q2: np.ndarray
    foot_contact_forces_world_n: np.ndarray


@dataclass
class Sensitivity:
    """∂w/∂θ (n_w, 48) and its q₂ blocks (18, 18), (18, 18), (18, 12)."""

    dw_dtheta: np.ndarray

    @property
    def dq2_dq0(self) -> np.ndarray:
        return self.dw_dtheta[:N_Q, THETA_Q0]

    @property
    def dq2_dq1(self) -> np.ndarray:
        return self.dw_dtheta[:N_Q, THETA_Q1]

    @property
    def dq2_du(self) -> np.ndarray:
        return self.dw_dtheta[:N_Q, THETA_U]


class ContactDynamics:
    """Nonlinear time-stepping contact dynamics for one model, environment and time step h."""

    def __init__(self, model: CentroidalModel, env: Environment, dt_s: float) -> None:
        self.residual = ContactResidual(model, env, dt_s)
        self.layout = self.residual.layout
        self.dt_s = float(dt_s)

    def theta(self, q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Problem data θ = (q₀, q₁, u)."""
        return np.concatenate([q0, q1, u])

    def initial_guess(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """Constant-velocity q₂ = 2 q₁ − q₀ and all complementarity variables at 1."""
        w = np.ones(self.layout.n_w)
        w[: N_Q] = 2.0 * q1 - q0
        return w

    def solve(self, q0: np.ndarray, q1: np.ndarray, u: np.ndarray, options: ip.IPOptions = HARD_CONTACT,
              w0: np.ndarray | None = None) -> ip.IPResult:
        """Interior-point solve of r(w; θ, κ_target) = 0; the caller must check the status."""
        theta = self.theta(q0, q1, u)
        res = self.residual
        problem = ip.ComplementarityProblem(
            residual=lambda w, kappa: res.residual(w, theta, kappa),
            jacobian=lambda w: res.jacobian_w(w, theta),
            x_index=self.layout.x, z_index=self.layout.z, central_rows=self.layout.central_rows)
        start = self.initial_guess(q0, q1) if w0 is None else w0
        return ip.solve(problem, start, options)

    def _solution(self, result: ip.IPResult) -> StepSolution:
        w = result.w
        return StepSolution(w, result, w[: N_Q].copy(), self.residual.contact_forces_world(w))

    def step(self, q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> StepSolution:
        """Hard-contact step; raises SolverFailed if the interior point does not converge."""
        result = self.solve(q0, q1, u).require("contact step")
        return self._solution(result)

    def step_with_sensitivities(self, q0: np.ndarray, q1: np.ndarray, u: np.ndarray,
                                kappa: float) -> tuple[StepSolution, Sensitivity]:
        """Smoothed step at central-path parameter κ and its IFT sensitivities (eq. 3.27)."""
        options = ip.IPOptions(kappa_target=kappa, residual_tol=1e-9, central_tol=1e-6 * kappa)
        result = self.solve(q0, q1, u, options).require("smoothed contact step")
        theta = self.theta(q0, q1, u)
        r_w = self.residual.jacobian_w(result.w, theta)
        r_theta = self.residual.jacobian_theta(result.w, theta)
        dw_dtheta = -sla.lu_solve(sla.lu_factor(r_w, check_finite=False), r_theta, check_finite=False)
        return self._solution(result), Sensitivity(dw_dtheta)


Policy = Callable[[np.ndarray, np.ndarray, int], np.ndarray]


@dataclass
class Rollout:
    """Simulated configurations q_0..q_{T+1} (T+2, 18), inputs (T, 12) and foot contact forces (T, 4, 3)."""

    q: np.ndarray
    u: np.ndarray
    foot_contact_forces_world_n: np.ndarray


def simulate(dynamics: ContactDynamics, policy: Policy, q0: np.ndarray, q1: np.ndarray, steps: int) -> Rollout:
    """Closed-loop rollout: u_t = policy(q_{t−1}, q_t, t), q_{t+1} = s(q_{t−1}, q_t, u_t) at hard contact."""
    q = np.zeros((steps + 2, N_Q))
    u = np.zeros((steps, N_U))
    forces = np.zeros((steps, 4, 3))
    q[0], q[1] = q0, q1
    for t in range(steps):
        u[t] = policy(q[t], q[t + 1], t)
        solution = dynamics.step(q[t], q[t + 1], u[t])
        q[t + 2] = solution.q2
        forces[t] = solution.foot_contact_forces_world_n
    return Rollout(q, u, forces)
