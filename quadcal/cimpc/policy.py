"""Linear contact-implicit MPC policy: Gauss-Newton trajectory optimization (thesis eq. 3.30, §3.2.5).

Over a horizon of H knots the plan is U = (u_0..u_{H−1}) and Q = (q_0..q_{H+1}) with (q_0, q_1) the
measured pair. The dynamics are the linearized contact-implicit dynamics q_{j+2} = s_j(q_j, q_{j+1}, u_j)
of eq. 3.28–3.29 about reference knot k+j (a circular buffer for periodic references). Cost:

    Σ_j ½‖W_q (q_{j+2} − q̄_{j+2})‖² + ½‖W_v ((q_{j+2} − q_{j+1})/h − v̄_{j+2})‖² + ½‖W_u (u_j − ū_j)‖²

Each Gauss-Newton iteration solves all H knots' LCPs at the current (Q, U) in one batch, linearizes
them with the IFT sensitivities δq_{j+2} = A0_j δq_j + A1_j δq_{j+1} + B_j δu_j, condenses the states
(multiple shooting: δq_{j+2} = Γ_j δU + ξ_j, ξ carrying the defects s_j − q_{j+2}), and takes the
Levenberg-Marquardt step of the normal equations. Every iteration evaluates one trial; a trial is
accepted only if the merit (cost + ρ Σ‖defect‖₁) does not increase, otherwise the step is halved.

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
from quadcal.cimpc.model import BODY_POS, FEET, N_Q, N_U
from quadcal.cimpc.reference import Reference


def _default_q_weights() -> np.ndarray:
    # body position, body rpy, feet relative to the body (each ~1/(acceptable error))
    return np.concatenate([[30.0, 30.0, 100.0], [30.0, 30.0, 30.0], np.tile([100.0, 100.0, 100.0], 4)])


def _default_v_weights() -> np.ndarray:
    return np.concatenate([[10.0, 10.0, 10.0], [2.0, 2.0, 2.0], np.tile([3.0, 3.0, 3.0], 4)])


@dataclass(frozen=True)
class PolicyOptions:
    """Horizon, Gauss-Newton and interior-point settings (weights are square roots of the cost diagonals)."""

    horizon: int = 2
    iterations: int = 2
    kappa: float = 1e-3
    q_weights: np.ndarray = field(default_factory=_default_q_weights)
    v_weights: np.ndarray = field(default_factory=_default_v_weights)
    u_weight: float = 0.01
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
        self._lcp = LCPOptions(kappa=options.kappa, max_iterations=options.lcp_max_iterations)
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

        Each iteration evaluates one trial (batched LCPs); the returned plan is the best evaluated trial,
        with q_2 replaced by its LCP solution so that u_0 and the foot targets are consistent.
        """
        start = time.perf_counter()
        opt = self.options
        base, offsets = self.knot_window(knot, opt.horizon)
        q_ref, v_ref, u_ref, offsets = self._targets(base, offsets)
        trial = self._warm_start(knot, q_prev, q_now, q_ref, u_ref, base)
        self.solves += 1
        best: tuple[float, _Plan, np.ndarray] | None = None
        step: tuple[np.ndarray, np.ndarray] = (np.zeros_like(trial.q), np.zeros_like(trial.u))
        scale = 1.0
        iterations = 0
        for iterations in range(1, opt.iterations + 1):
            theta = np.concatenate([trial.q[:-2] - offsets, trial.q[1:-1] - offsets, trial.u], axis=1)
            sol = self.linear.solve(base, theta, trial.x, trial.z, self._lcp)
            if not sol.converged.all():
                break
            q2 = sol.q2 + offsets
            merit, defects = self._merit(trial, q2, q_ref[1:], v_ref, u_ref)
            improved = best is None or merit <= best[0]
            if improved:
                best = (merit, _Plan(knot, trial.q, trial.u, sol.x, sol.z), q2[0])
            out_of_time = time.perf_counter() - start > opt.time_budget_s
            if iterations == opt.iterations or out_of_time:
                break
            if improved:
                step = self._gauss_newton_step(trial, sol, defects, q_ref[1:], v_ref, u_ref)
                scale = 1.0
            else:
                scale *= 0.5
            point = best[1]
            trial = _Plan(knot, point.q + scale * step[0], point.u + scale * step[1], point.x, point.z)
        elapsed = time.perf_counter() - start
        overrun = elapsed > opt.time_budget_s
        self.overruns += int(overrun)
        if best is None:
            return self._fallback(q_now, knot, elapsed)
        plan = best[1]
        plan.q = plan.q.copy()
        plan.q[2] = best[2]
        self._plan = plan
        return self._output(plan, "truncated" if overrun else "solved", iterations, elapsed)

    def _state_errors(self, q: np.ndarray, q_target: np.ndarray, v_target: np.ndarray) -> np.ndarray:
        """e (2, H, 18): W_q T (q_{j+2} − q̄_{j+2}) and W_v ((q_{j+2} − q_{j+1})/h − v̄_{j+2})."""
        opt = self.options
        return np.stack([opt.q_weights * _relative_feet(q[2:] - q_target),
                         opt.v_weights * ((q[2:] - q[1:-1]) / self.dt_s - v_target)])

    def _state_error_jacobian(self, gamma: np.ndarray) -> np.ndarray:
        """∂e/∂U (2, H, 18, 12H) for δq_{j+2} = Γ_j δU (δq_1 = 0)."""
        opt = self.options
        previous = np.concatenate([np.zeros_like(gamma[:1]), gamma[:-1]])
        return np.stack([opt.q_weights[:, None] * _relative_feet_rows(gamma),
                         opt.v_weights[:, None] * (gamma - previous) / self.dt_s])

    def _merit(self, plan: _Plan, q2: np.ndarray, q_target: np.ndarray, v_target: np.ndarray,
               u_target: np.ndarray) -> tuple[float, np.ndarray]:
        """Cost + ρ Σ‖defect‖₁, and the defects s_j − q_{j+2} (H, 18)."""
        errors = self._state_errors(plan.q, q_target, v_target)
        cost = 0.5 * (np.sum(errors**2) + self._u_weight2 * np.sum((plan.u - u_target) ** 2))
        defects = q2 - plan.q[2:]
        return cost + self.options.defect_penalty * float(np.abs(defects).sum()), defects

    def _gauss_newton_step(self, plan: _Plan, sol: BatchSolution, defects: np.ndarray, q_target: np.ndarray,
                           v_target: np.ndarray, u_target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Condensed Gauss-Newton step (δQ, δU) with δq_{j+2} = Γ_j δU + ξ_j."""
        h = self.options.horizon
        nu_all = h * N_U
        a0 = sol.dq2_dtheta[:, :, :N_Q]
        a1 = sol.dq2_dtheta[:, :, N_Q:2 * N_Q]
        b = sol.dq2_dtheta[:, :, 2 * N_Q:]
        gamma = np.zeros((h + 2, N_Q, nu_all))
        xi = np.zeros((h + 2, N_Q))
        for j in range(h):
            gamma[j + 2] = a0[j] @ gamma[j] + a1[j] @ gamma[j + 1]
            gamma[j + 2, :, j * N_U:(j + 1) * N_U] += b[j]
            xi[j + 2] = defects[j] + a0[j] @ xi[j] + a1[j] @ xi[j + 1]
        closed = plan.q + xi
        errors = self._state_errors(closed, q_target, v_target).ravel()
        jac = self._state_error_jacobian(gamma[2:]).reshape(-1, nu_all)
        hess = jac.T @ jac
        hess[np.diag_indices(nu_all)] += self._u_weight2 + self.options.damping
        rhs = -(jac.T @ errors + self._u_weight2 * (plan.u - u_target).ravel())
        delta_u = sla.cho_solve(sla.cho_factor(hess, check_finite=False), rhs, check_finite=False)
        delta_q = xi
        delta_q[2:] += (gamma[2:].reshape(h * N_Q, nu_all) @ delta_u).reshape(h, N_Q)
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


def _relative_feet(q: np.ndarray) -> np.ndarray:
    """T q for (..., 18) arrays: feet positions taken relative to the body position."""
    out = q.copy()
    out[..., FEET] -= np.tile(q[..., BODY_POS], 4)
    return out


def _relative_feet_rows(jac: np.ndarray) -> np.ndarray:
    """T J for (H, 18, n) Jacobians (T applied to the configuration rows)."""
    out = jac.copy()
    out[:, FEET, :] -= np.tile(jac[:, BODY_POS, :], (1, 4, 1))
    return out


def _shift(a: np.ndarray) -> np.ndarray:
    """Drop the first row and repeat the last."""
    return np.vstack([a[1:], a[-1:]])
