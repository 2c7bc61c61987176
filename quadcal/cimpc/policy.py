"""Linear contact-implicit MPC policy: Gauss-Newton trajectory optimization (thesis eq. 3.30, §3.2.5).

Over a horizon of H knots the plan is U = (u_0..u_{H−1}) and Q = (q_0..q_{H+1}) with (q_0, q_1) the
measured pair. The dynamics are the linearized contact-implicit dynamics q_{j+2} = s_j(q_j, q_{j+1}, u_j)
of eq. 3.28–3.29 about reference knot k+j (a circular buffer for periodic references). Cost:

    Σ_j ½‖W_q (q_{j+2} − q̄_{j+2})‖² + ½‖W_v ((q_{j+2} − q_{j+1})/h − v̄_{j+2})‖² + ½‖W_u (u_j − ū_j)‖²

Each Gauss-Newton iteration solves all H knots' LCPs at the current (Q, U) in one batch, linearizes
them with the IFT sensitivities δq_{j+2} = A0_j δq_j + A1_j δq_{j+1} + B_j δu_j, condenses the states
(multiple shooting: δq_{j+2} = Γ_j δU + ξ_j, ξ carrying the defects s_j − q_{j+2}), and takes the
Levenberg-Marquardt step of the normal equations. A step is kept only if the merit
(cost + ρ Σ‖defect‖₁) decreases; otherwise it is halved.

Time budget: the clock is checked after every iteration. If the budget runs out before the first
iteration is accepted, or a knot's LCP does not converge, the policy falls back to the previous plan's
next step. Overruns and fallbacks are counted.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from quadcal.cimpc.linearized import BatchSolution, LCPOptions, LinearizedTrajectory
from quadcal.cimpc.model import FEET, N_Q, N_U
from quadcal.cimpc.reference import Reference


def _default_q_weights() -> np.ndarray:
    return np.concatenate([[1.0, 1.0, 30.0], [10.0, 10.0, 10.0], np.tile([10.0, 10.0, 30.0], 4)])


def _default_v_weights() -> np.ndarray:
    return np.concatenate([[3.0, 3.0, 3.0], [1.0, 1.0, 1.0], np.tile([1.0, 1.0, 1.0], 4)])


@dataclass(frozen=True)
class PolicyOptions:
    """Horizon, Gauss-Newton and interior-point settings (weights are square roots of the cost diagonals)."""

    horizon: int = 2
    iterations: int = 2
    kappa: float = 1e-3
    q_weights: np.ndarray = field(default_factory=_default_q_weights)
    v_weights: np.ndarray = field(default_factory=_default_v_weights)
    u_weight: float = 0.03
    damping: float = 1e-6
    defect_penalty: float = 100.0
    time_budget_s: float = 0.010
    lcp_max_iterations: int = 30


@dataclass
class PolicyOutput:
    """What one policy call returns; forces in N, positions in m, world frame.

    u: input for this step (force of each leg on the body, 12).
    foot_force_world_n: F_i = −u_i, the force on each virtual foot mass for eq. 3.32 (4, 3).
    foot_position_target_m / foot_velocity_target_m_s: p^d, ṗ^d from the plan's next configuration (4, 3).
    contact_force_world_n: predicted contact force on each foot during this step (4, 3).
    status: "solved", "truncated" (budget hit after ≥ 1 accepted iteration) or "fallback".
    """

    u: np.ndarray
    foot_force_world_n: np.ndarray
    foot_position_target_m: np.ndarray
    foot_velocity_target_m_s: np.ndarray
    contact_force_world_n: np.ndarray
    plan_q: np.ndarray
    plan_u: np.ndarray
    status: str
    iterations: int
    solve_time_s: float


class CIMPCPolicy:
    """CI-MPC tracking a reference; call it with (q_prev, q_now, knot) each dt."""

    def __init__(self, reference: Reference, options: PolicyOptions = PolicyOptions(),
                 linearized: LinearizedTrajectory | None = None) -> None:
        self.reference = reference
        self.options = options
        self.linear = linearized if linearized is not None else reference.linearize()
        self.dt_s = reference.dt_s
        dyn = reference.dynamics()
        self._contact_map = np.vstack([dyn.residual.normal_map, dyn.residual.direction_map])[:, FEET]
        self._force_index = np.concatenate([np.arange(dyn.layout.n_contacts),
                                            np.arange(2 * dyn.layout.n_contacts, dyn.layout.n_pairs)])
        h = options.horizon
        self._lcp = LCPOptions(kappa=options.kappa, max_iterations=options.lcp_max_iterations)
        wq2 = np.tile(options.q_weights**2, h)
        wv2 = np.tile(options.v_weights**2, h) / self.dt_s**2
        # Hessian of the state cost in the stacked δ(q_2..q_{H+1}), including the velocity differences.
        diff = np.eye(h * N_Q) - np.eye(h * N_Q, k=-N_Q)
        self._state_hessian = np.diag(wq2) + diff.T @ np.diag(wv2) @ diff
        self._wq2, self._wv2 = wq2, wv2
        self._u_weight2 = options.u_weight**2
        self.solves = 0
        self.overruns = 0
        self.fallbacks = 0
        self._plan: _Plan | None = None

    def reset(self) -> None:
        """Forget the warm start (the next call starts from the reference)."""
        self._plan = None

    def knot_window(self, knot: int, count: int) -> tuple[np.ndarray, np.ndarray]:
        """Reference knot indices of knot..knot+count−1 and their configuration offsets (count, 18)."""
        ref = self.reference
        absolute = knot + np.arange(count)
        if ref.periodic:
            return absolute % ref.n_knots, np.outer(absolute // ref.n_knots, ref.shift())
        return np.minimum(absolute, ref.n_knots - 1), np.zeros((count, N_Q))

    def _targets(self, base: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """q̄ of the current knot and of the window's q_{j+2} ((H+1, 18)), v̄_{j+2} (H, 18), ū_j (H, 12)."""
        ref = self.reference
        q_ref = np.vstack([ref.q[base[0] + 1] + offsets[0], ref.q[base + 2] + offsets])
        v_ref = (ref.q[base + 2] - ref.q[base + 1]) / self.dt_s
        return q_ref, v_ref, ref.u[base], offsets

    def _warm_start(self, knot: int, q_prev: np.ndarray, q_now: np.ndarray, q_ref: np.ndarray,
                    u_ref: np.ndarray, base: np.ndarray) -> _Plan:
        """Previous plan shifted by one knot, else the reference shifted to start at q_now."""
        h = self.options.horizon
        q = np.empty((h + 2, N_Q))
        q[0], q[1] = q_prev, q_now
        plan = self._plan
        if plan is not None and plan.knot == knot - 1:
            q[2:h + 1] = plan.q[3:]
            q[h + 1] = q[h] + (q_ref[h] - q_ref[h - 1])
            return _Plan(knot, q, np.vstack([plan.u[1:], u_ref[-1:]]), _shift(plan.x), _shift(plan.z))
        q[2:] = q_ref[1:] + (q_now - q_ref[0])
        x, z = self.linear.reference_start(base, 1.0)
        return _Plan(knot, q, u_ref.copy(), x, z)

    def __call__(self, q_prev: np.ndarray, q_now: np.ndarray, knot: int) -> np.ndarray:
        """Policy signature used by `dynamics.simulate`: the input u for this step."""
        return self.solve(q_prev, q_now, knot).u

    def solve(self, q_prev: np.ndarray, q_now: np.ndarray, knot: int) -> PolicyOutput:
        """Plan from the measured pair (q_{k−1}, q_k) at reference knot k.

        Returns the last Gauss-Newton iterate (the accepted point plus its step), whose first input is
        exact for the linearized dynamics since q_0, q_1 are fixed.
        """
        start = time.perf_counter()
        opt = self.options
        base, offsets = self.knot_window(knot, opt.horizon)
        q_ref, v_ref, u_ref, offsets = self._targets(base, offsets)
        trial = self._warm_start(knot, q_prev, q_now, q_ref, u_ref, base)
        self.solves += 1
        accepted: tuple[float, _Plan, np.ndarray, np.ndarray] | None = None
        scale = 1.0
        iterations = 0
        for iterations in range(1, opt.iterations + 1):
            theta = np.concatenate([trial.q[:-2] - offsets, trial.q[1:-1] - offsets, trial.u], axis=1)
            sol = self.linear.solve(base, theta, trial.x, trial.z, self._lcp)
            if not sol.converged.all():
                break
            merit, errors = self._merit(trial, sol.q2 + offsets, q_ref[1:], v_ref, u_ref)
            if accepted is not None and merit > accepted[0]:
                scale *= 0.5
            else:
                delta_q, delta_u = self._gauss_newton_step(trial, sol, u_ref, errors)
                accepted = (merit, _Plan(knot, trial.q, trial.u, sol.x, sol.z), delta_q, delta_u)
                scale = 1.0
            _, point, delta_q, delta_u = accepted
            trial = _Plan(knot, point.q + scale * delta_q, point.u + scale * delta_u, point.x, point.z)
            if time.perf_counter() - start > opt.time_budget_s:
                break
        elapsed = time.perf_counter() - start
        overrun = elapsed > opt.time_budget_s
        self.overruns += int(overrun)
        if accepted is None:
            return self._fallback(q_now, knot, elapsed)
        self._plan = trial
        return self._output(trial, "truncated" if overrun else "solved", iterations, elapsed)

    def _merit(self, plan: _Plan, q2: np.ndarray, q_target: np.ndarray, v_target: np.ndarray,
               u_target: np.ndarray) -> tuple[float, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Cost + ρ Σ‖defect‖₁ and the errors (e_q, e_v in position units, defects)."""
        e_q = (plan.q[2:] - q_target).ravel()
        e_v = (plan.q[2:] - plan.q[1:-1] - v_target * self.dt_s).ravel()
        defects = q2 - plan.q[2:]
        cost = 0.5 * (self._wq2 @ e_q**2 + self._wv2 @ e_v**2 + self._u_weight2 * np.sum((plan.u - u_target) ** 2))
        return cost + self.options.defect_penalty * float(np.abs(defects).sum()), (e_q, e_v, defects)

    def _gauss_newton_step(self, plan: _Plan, sol: BatchSolution, u_target: np.ndarray,
                           errors: tuple[np.ndarray, np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Condensed Gauss-Newton step (δQ, δU) with δq_{j+2} = Γ_j δU + ξ_j."""
        h = self.options.horizon
        nu_all = h * N_U
        e_q, e_v, defects = errors
        a0 = sol.dq2_dtheta[:, :, :N_Q]
        a1 = sol.dq2_dtheta[:, :, N_Q:2 * N_Q]
        b = sol.dq2_dtheta[:, :, 2 * N_Q:]
        gamma = np.zeros((h + 2, N_Q, nu_all))
        xi = np.zeros((h + 2, N_Q))
        for j in range(h):
            gamma[j + 2] = a0[j] @ gamma[j] + a1[j] @ gamma[j + 1]
            gamma[j + 2, :, j * N_U:(j + 1) * N_U] += b[j]
            xi[j + 2] = defects[j] + a0[j] @ xi[j] + a1[j] @ xi[j + 1]
        g = gamma[2:].reshape(h * N_Q, nu_all)
        wv_e = self._wv2 * e_v
        grad_state = self._wq2 * e_q + wv_e - np.concatenate([wv_e[N_Q:], np.zeros(N_Q)])
        grad_state += self._state_hessian @ xi[2:].ravel()
        hg = self._state_hessian @ g
        hess = g.T @ hg
        hess[np.diag_indices(nu_all)] += self._u_weight2 + self.options.damping
        rhs = -(g.T @ grad_state + self._u_weight2 * (plan.u - u_target).ravel())
        delta_u = sla.cho_solve(sla.cho_factor(hess, check_finite=False), rhs, check_finite=False)
        delta_q = np.zeros_like(plan.q)
        delta_q[2:] = (g @ delta_u).reshape(h, N_Q) + xi[2:]
        return delta_q, delta_u.reshape(h, N_U)

    def _output(self, plan: _Plan, status: str, iterations: int, elapsed: float) -> PolicyOutput:
        u0 = plan.u[0]
        forces = (self._contact_map.T @ plan.x[0][self._force_index]).reshape(4, 3)
        return PolicyOutput(
            u=u0.copy(), foot_force_world_n=-u0.reshape(4, 3),
            foot_position_target_m=plan.q[2, FEET].reshape(4, 3),
            foot_velocity_target_m_s=((plan.q[2] - plan.q[1]) / self.dt_s)[FEET].reshape(4, 3),
            contact_force_world_n=forces, plan_q=plan.q, plan_u=plan.u, status=status,
            iterations=iterations, solve_time_s=elapsed)

    def _fallback(self, q_now: np.ndarray, knot: int, elapsed: float) -> PolicyOutput:
        """The previous plan's next step, or the reference input when there is no previous plan."""
        self.fallbacks += 1
        plan = self._plan
        if plan is not None and plan.knot == knot - 1:
            plan = _Plan(knot, _shift(plan.q), _shift(plan.u), _shift(plan.x), _shift(plan.z))
        else:
            base, offsets = self.knot_window(knot, self.options.horizon)
            q_ref, _, u_ref, _ = self._targets(base, offsets)
            x, z = self.linear.reference_start(base, 1.0)
            plan = _Plan(knot, np.vstack([q_now, q_ref]), u_ref.copy(), x, z)
        self._plan = plan
        return self._output(plan, "fallback", 0, elapsed)


@dataclass
class _Plan:
    """Plan of one solve: Q (H+2, 18), U (H, 12) and the knots' LCP variables x, z (H, 24)."""

    knot: int
    q: np.ndarray
    u: np.ndarray
    x: np.ndarray
    z: np.ndarray


def _shift(a: np.ndarray) -> np.ndarray:
    """Drop the first row and repeat the last."""
    return np.vstack([a[1:], a[-1:]])
