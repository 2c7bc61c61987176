"""Linear contact-implicit MPC policy: Gauss-Newton trajectory optimization (thesis eq. 3.30, §3.2.5).

Over a horizon of H knots the plan is U = (u_0..u_{H−1}) and Q = (q_0..q_{H+1}) with (q_0, q_1) the
measured pair. The dynamics are the linearized contact-implicit dynamics q_{j+2} = s_j(q_j, q_{j+1}, u_j)
of eq. 3.28–3.29 about reference knot k+j (a circular buffer for periodic references). Cost:

    Σ_j ½‖W_q (q_{j+2} − q̄_{j+2})‖² + ½‖W_v ((q_{j+2} − q_{j+1})/h − v̄_{j+2})‖² + ½‖W_u (u_j − ū_j)‖²

Each Gauss-Newton iteration solves all H knots' LCPs at the current (Q, U) in one batch, linearizes
them with the IFT sensitivities δq_{j+2} = A0_j δq_j + A1_j δq_{j+1} + B_j δu_j, condenses the states
(multiple shooting: δq_{j+2} = Γ_j δU + ξ_j, ξ carrying the defects s_j − q_{j+2}), and takes the
damped Gauss-Newton step of the normal equations. The contacts that carry load in this solve keep their
normal force γ and the faces μγ ± f₁ ± f₂ of the friction pyramid (f the net tangential force) positive:
a log barrier −ρ_b Σ log σ on these slacks σ (linearized by the same sensitivities) enters the step,
and the input step is cut so that the predicted σ keep a fraction of their value (without this the
linear model, which cannot see lift-off or slip, asks for forces outside the pyramid). Every iteration
evaluates one trial; a trial is accepted only if the merit (cost + barrier + ρ Σ‖defect‖₁) does not
increase, otherwise the step is halved. A trial's LCPs start from the tangent prediction
x + ∂x/∂θ Δθ of the plan it steps from (same convergence tests, fewer interior-point iterations).

Time indexing: at knot k the measured pair (q_prev, q_now) stands for (q̄_k, q̄_{k+1}); advance k by one
every h = reference.dt_s (past the end, periodic references wrap with their stride, others hold).

Time budget: the clock is checked after every evaluation. If it runs out after the first evaluation
(the warm start, i.e. the previous plan shifted by one knot), that plan's next step is returned with
status "fallback"; if it runs out later, the best evaluated plan is returned as "truncated". A first
evaluation whose LCPs do not converge also falls back (to the shifted previous plan, or the reference).
Solves over budget (`overruns`), fallbacks and evaluations whose batched LCPs did not converge
(`lcp_failures`, interior-point failures) are counted.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import blas, lapack

from quadcal.cimpc.linearized import BatchSolution, KnotWindow, LCPOptions, LinearizedTrajectory
from quadcal.cimpc.model import BODY_POS, FEET, N_Q, N_U
from quadcal.cimpc.reference import Reference
from quadcal.errors import SolverFailed


def _default_q_weights() -> np.ndarray:
    # body position, body rpy, feet relative to the body (each ~1/(acceptable error)). The body's horizontal
    # position weighs as much as its height and the feet: at 30 a realistic trot in place drifted sideways
    # (an IMU bias leans it), 0.04–0.24 m in 10 s on seeds 0–4; at 100, 0.02–0.12 m
    return np.concatenate([[100.0, 100.0, 100.0], [30.0, 30.0, 30.0], np.tile([100.0, 100.0, 100.0], 4)])


def _default_v_weights() -> np.ndarray:
    return np.concatenate([[10.0, 10.0, 10.0], [2.0, 2.0, 2.0], np.tile([3.0, 3.0, 3.0], 4)])


@dataclass(frozen=True)
class PolicyOptions:
    """Horizon, Gauss-Newton and interior-point settings. Weights are square roots of cost diagonals;
    q weights act on (body position, rpy, feet relative to the body), u_weight on N. kappa is the
    central-path parameter (N·m, as γ ∘ s_φ) at which the linearized LCPs are solved and differentiated.
    iterations counts evaluations (batched LCP solves), so iterations − 1 Gauss-Newton steps."""

    horizon: int = 2
    iterations: int = 3
    kappa: float = 1e-2
    q_weights: np.ndarray = field(default_factory=_default_q_weights)
    v_weights: np.ndarray = field(default_factory=_default_v_weights)
    u_weight: float = 0.01
    damping: float = 1e-6
    defect_penalty: float = 1e4
    slack_barrier: float = 0.05
    loaded_force_n: float = 2.0
    boundary_fraction: float = 0.9
    time_budget_s: float = 0.010
    lcp_max_iterations: int = 30


@dataclass
class PolicyOutput:
    """What one policy call returns; forces in N, positions in m, world frame.

    u: input for this step (force of each leg on the body, 12).
    foot_force_world_n: F_i = −u_i, the force on each virtual foot mass for eq. 3.32 (4, 3).
    foot_position_target_m / foot_velocity_target_m_s: p^d, ṗ^d from the plan's next configuration (4, 3).
    contact_force_world_n: predicted contact force on each foot during this step (4, 3).
    status: "solved", "truncated" (budget hit after ≥ 1 Gauss-Newton step) or "fallback" (the previous
    plan's next step, or the reference when there is none).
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


@dataclass
class _Plan:
    """Plan of one solve: Q (H+2, 18), U (H, 12), the knots' LCP variables x, z (H, 24) and, within a
    solve, the tangent (θ (H, 48), ∂x/∂θ (H, 24, 48)) from which the LCPs of a Gauss-Newton trial from
    this plan start (`KnotWindow.predict`)."""

    knot: int
    q: np.ndarray
    u: np.ndarray
    x: np.ndarray
    z: np.ndarray
    tangent: tuple[np.ndarray, np.ndarray] | None = None


@dataclass
class _Window:
    """Targets of one solve: q̄_{j+1} (H+1, 18; row 0 is the current knot), v̄_{j+2}, ū_j, the knots'
    configuration offsets (H, 18), their LCP data and the mask of loaded-contact slacks (H, 5 n_c),
    set at the first evaluation."""

    base: np.ndarray
    lcp: KnotWindow
    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    offsets: np.ndarray
    loaded: np.ndarray | None = None


class CIMPCPolicy:
    """CI-MPC tracking a reference; call it with (q_prev, q_now, knot) each dt."""

    def __init__(self, reference: Reference, options: PolicyOptions = PolicyOptions(),
                 linearized: LinearizedTrajectory | None = None) -> None:
        self.reference = reference
        self.options = options
        self.linear = linearized if linearized is not None else reference.linearize()
        self.dt_s = reference.dt_s
        dyn = reference.dynamics()
        nc = dyn.layout.n_contacts
        self._contact_map = np.vstack([dyn.residual.normal_map, dyn.residual.direction_map])[:, FEET]
        self._force_index = np.concatenate([np.arange(nc), np.arange(2 * nc, dyn.layout.n_pairs)])
        self._lcp = LCPOptions(kappa=options.kappa, max_iterations=options.lcp_max_iterations)
        self._central = self.linear.central_path(self._lcp)
        if not self._central.converged:
            raise SolverFailed(f"CI-MPC: the reference's linearized LCPs do not converge at κ = {options.kappa:g}")
        self._u_weight2 = options.u_weight**2
        # State-error rows as matrices: W_q T (T takes the feet relative to the body) and W_v / h.
        relative = np.eye(N_Q)
        relative[FEET, BODY_POS] = -np.tile(np.eye(3), (4, 1))
        self._q_error_map = options.q_weights[:, None] * relative
        self._v_error_map = np.diag(options.v_weights / self.dt_s)
        self.solves = 0
        self.overruns = 0
        self.fallbacks = 0
        self.lcp_failures = 0
        self._plan: _Plan | None = None
        self._lcp_windows: dict[tuple[int, ...], KnotWindow] = {}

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

    def _window(self, knot: int) -> _Window:
        ref = self.reference
        base, offsets = self.knot_window(knot, self.options.horizon)
        q_ref = np.vstack([ref.q[base[0] + 1] + offsets[0], ref.q[base + 2] + offsets])
        v_ref = (ref.q[base + 2] - ref.q[base + 1]) / self.dt_s
        key = tuple(base)
        if key not in self._lcp_windows:
            self._lcp_windows[key] = self.linear.window(base)
        return _Window(base, self._lcp_windows[key], q_ref, v_ref, ref.u[base], offsets)

    def _warm_start(self, knot: int, q_prev: np.ndarray, q_now: np.ndarray, win: _Window) -> _Plan:
        """Previous plan shifted by one knot, else the reference shifted to start at q_now."""
        h = self.options.horizon
        q = np.empty((h + 2, N_Q))
        q[0], q[1] = q_prev, q_now
        plan = self._plan
        if plan is not None and plan.knot == knot - 1:
            q[2:h + 1] = plan.q[3:]
            q[h + 1] = q[h] + (win.q[h] - win.q[h - 1])
            u = np.vstack([plan.u[1:], win.u[-1:]])
            x, z = _shift(plan.x), _shift(plan.z)
            # The new last knot has no previous solution: its start is the tangent prediction from the
            # knot's own central-path solution at θ̄. (Predicting the other knots from the previous
            # solve, whose pair the measurement replaces, was seen to cost iterations.)
            theta_last = np.concatenate([q[h - 1] - win.offsets[-1], q[h] - win.offsets[-1], u[-1]])
            x_last, z_last = self.linear.predict(win.base[-1:], self._central, theta_last[None])
            x[-1], z[-1] = x_last[0], z_last[0]
            return _Plan(knot, q, u, x, z)
        q[2:] = win.q[1:] + (q_now - win.q[0])
        x, z = self.linear.reference_start(win.base, 1.0)
        return _Plan(knot, q, win.u.copy(), x, z)

    def __call__(self, q_prev: np.ndarray, q_now: np.ndarray, knot: int) -> np.ndarray:
        """Policy signature used by `dynamics.simulate`: the input u for this step."""
        return self.solve(q_prev, q_now, knot).u

    def solve(self, q_prev: np.ndarray, q_now: np.ndarray, knot: int) -> PolicyOutput:
        """Plan from the measured pair (q_prev, q_now), standing for (q̄_k, q̄_{k+1}) of reference knot k.

        Each iteration evaluates one trial (batched LCPs); the returned plan is the best evaluated trial,
        with q_2 replaced by its LCP solution so that u_0 and the foot targets are consistent.
        """
        start = time.perf_counter()
        opt = self.options
        win = self._window(knot)
        trial = self._warm_start(knot, q_prev, q_now, win)
        self.solves += 1
        best: tuple[float, _Plan, np.ndarray] | None = None
        step: tuple[np.ndarray, np.ndarray] = (np.zeros_like(trial.q), np.zeros_like(trial.u))
        scale = 1.0
        iterations = 0
        out_of_time = False
        for iterations in range(1, opt.iterations + 1):
            theta = np.concatenate([trial.q[:-2] - win.offsets, trial.q[1:-1] - win.offsets, trial.u], axis=1)
            start_xz = (trial.x, trial.z)
            if trial.tangent is not None:  # tangent warm start of the LCPs
                start_xz = win.lcp.predict(trial.x, trial.z, trial.tangent[1], theta - trial.tangent[0])
            sol = win.lcp.solve(theta, *start_xz, self._lcp, sensitivities=iterations < opt.iterations)
            if not sol.converged:
                self.lcp_failures += 1
                break
            if win.loaded is None:
                nc = self.linear.n_contacts
                loaded = sol.slacks[:, :nc] > opt.loaded_force_n
                win.loaded = np.concatenate([loaded, np.repeat(loaded, 4, axis=1)], axis=1)
            q2 = sol.q2 + win.offsets
            merit, defects = self._merit(trial, sol, q2, win)
            improved = best is None or merit <= best[0]
            if improved:
                dx_dtheta = sol.dx_dtheta if sol.dx_dtheta is not None else (
                    trial.tangent[1] if trial.tangent is not None else None)
                tangent = None if dx_dtheta is None else (theta, dx_dtheta)
                best = (merit, _Plan(knot, trial.q, trial.u, sol.x, sol.z, tangent), q2[0])
            out_of_time = time.perf_counter() - start > opt.time_budget_s
            if iterations == opt.iterations or out_of_time:
                break
            if improved:
                step = self._gauss_newton_step(trial, sol, defects, win)
                scale = 1.0
            else:
                scale *= 0.5
            assert best is not None  # set on the first iteration, which always improves on none
            point = best[1]
            trial = _Plan(knot, point.q + scale * step[0], point.u + scale * step[1], point.x, point.z,
                          point.tangent)
        elapsed = time.perf_counter() - start
        self.overruns += int(elapsed > opt.time_budget_s)
        if best is None:
            return self._fallback(q_now, knot, elapsed)
        plan = best[1]
        plan.q = plan.q.copy()
        plan.q[2] = best[2]
        self._plan = plan
        if out_of_time and iterations == 1:
            # Only the warm start (the previous plan's next step) was evaluated.
            self.fallbacks += 1
            return self._output(plan, "fallback", iterations, elapsed)
        return self._output(plan, "truncated" if out_of_time else "solved", iterations, elapsed)

    def _state_errors(self, q: np.ndarray, win: _Window) -> np.ndarray:
        """e (2, H, 18): W_q T (q_{j+2} − q̄_{j+2}) and W_v ((q_{j+2} − q_{j+1})/h − v̄_{j+2})."""
        opt = self.options
        return np.stack([(q[2:] - win.q[1:]) @ self._q_error_map.T,
                         opt.v_weights * ((q[2:] - q[1:-1]) / self.dt_s - win.v)])

    def _merit(self, plan: _Plan, sol: BatchSolution, q2: np.ndarray, win: _Window) -> tuple[float, np.ndarray]:
        """Cost − ρ_b Σ log σ_loaded + ρ Σ‖defect‖₁, and the defects s_j − q_{j+2} (H, 18)."""
        opt = self.options
        errors = self._state_errors(plan.q, win)
        cost = 0.5 * (np.sum(errors**2) + self._u_weight2 * np.sum((plan.u - win.u) ** 2))
        barrier = -opt.slack_barrier * float(np.sum(np.log(sol.slacks[win.loaded])))
        defects = q2 - plan.q[2:]
        return cost + barrier + opt.defect_penalty * float(np.abs(defects).sum()), defects

    def _gauss_newton_step(self, plan: _Plan, sol: BatchSolution, defects: np.ndarray,
                           win: _Window) -> tuple[np.ndarray, np.ndarray]:
        """Condensed, barrier-augmented Gauss-Newton step (δQ, δU) with δq_{j+2} = Γ_j δU + ξ_j.

        All residual rows are stacked, R = [W_q T Γ; W_v (Γ_{j+2} − Γ_{j+1})/h; √c Dσ ∂θ/∂U] with
        c = ρ_b / σ² for the loaded slacks, and the normal matrix RᵀR + (w_u² + damping) I is formed as one
        symmetric rank-k update (upper triangle) and solved by Cholesky."""
        opt = self.options
        h = opt.horizon
        nu_all = h * N_U
        # solved with sensitivities: every iteration but the last, and the last takes no step
        assert sol.dq2_dtheta is not None and sol.dslacks_dtheta is not None
        step_pair = sol.dq2_dtheta[:, :, :2 * N_Q]  # [A0_j A1_j]: ∂q_{j+2}/∂(q_j, q_{j+1})
        gamma = np.zeros((h + 2, N_Q, nu_all))
        xi = np.zeros((h + 2, N_Q))
        # pairs[j] = [Γ_j; Γ_{j+1}] (36, 12H), a view of gamma's consecutive rows.
        pairs = np.lib.stride_tricks.as_strided(gamma, (h, 2 * N_Q, nu_all), gamma.strides, writeable=False)
        for j in range(h):
            c = N_U * j  # q_{j+1} depends on u_0..u_{j−1} only (Γ is block lower triangular)
            if j > 0:
                gamma[j + 2, :, :c] = step_pair[j] @ pairs[j, :, :c]
            gamma[j + 2, :, c:c + N_U] = sol.dq2_dtheta[j, :, 2 * N_Q:]
            xi[j + 2] = defects[j] + step_pair[j] @ xi[j:j + 2].ravel()
        errors = self._state_errors(plan.q + xi, win)
        # Loaded slacks σ + Δσ, Δσ = Dσ (δθ_ξ + ∂θ/∂U δU) with θ_j = (q_j, q_{j+1}, u_j).
        d_slack = sol.dslacks_dtheta
        j_slack = d_slack[:, :, :2 * N_Q] @ pairs
        j_slack.reshape(h, -1, h, N_U)[np.arange(h), :, np.arange(h)] += d_slack[:, :, 2 * N_Q:]
        xi_pairs = np.concatenate([xi[:-2], xi[1:-1]], axis=1)
        shift_slack = (d_slack[:, :, :2 * N_Q] @ xi_pairs[:, :, None])[:, :, 0]
        mask = win.loaded
        slack, j_slack, shift_slack = sol.slacks[mask], j_slack[mask], shift_slack[mask]
        root = np.sqrt(opt.slack_barrier) / slack
        rows = np.concatenate([(self._q_error_map @ gamma[2:]).reshape(-1, nu_all),
                               (self._v_error_map @ (gamma[2:] - gamma[1:-1])).reshape(-1, nu_all),
                               root[:, None] * j_slack])
        residual = np.concatenate([errors[0].ravel(), errors[1].ravel(),
                                   root * shift_slack - np.sqrt(opt.slack_barrier)])
        hess = blas.dsyrk(1.0, rows.T)  # upper triangle of RᵀR (rows.T is Fortran-ordered: no copy)
        hess[np.diag_indices(nu_all)] += self._u_weight2 + opt.damping
        rhs = -(rows.T @ residual + self._u_weight2 * (plan.u - win.u).ravel())
        _, delta_u, info = lapack.dposv(hess, rhs)
        if info != 0:  # RᵀR + (w_u² + damping) I is positive definite unless the data are not finite
            raise SolverFailed(f"CI-MPC Gauss-Newton normal matrix not positive definite (LAPACK info {info})")
        # The defect-closing part ξ is kept whole; the input step is cut so that the predicted loaded
        # slacks keep a fraction (1 − τ) of their values after ξ.
        base = np.maximum(slack + shift_slack, 0.0)
        change = j_slack @ delta_u
        shrinking = change < 0.0
        alpha = 1.0
        if np.any(shrinking):
            alpha = min(1.0, float(np.min(opt.boundary_fraction * base[shrinking] / -change[shrinking])))
        delta_q = xi
        delta_q[2:] += alpha * (gamma[2:].reshape(h * N_Q, nu_all) @ delta_u).reshape(h, N_Q)
        return delta_q, alpha * delta_u.reshape(h, N_U)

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
            win = self._window(knot)
            x, z = self.linear.reference_start(win.base, 1.0)
            plan = _Plan(knot, np.vstack([q_now, win.q]), win.u.copy(), x, z)
        self._plan = plan
        return self._output(plan, "fallback", 0, elapsed)


def _shift(a: np.ndarray) -> np.ndarray:
    """Drop the first row and repeat the last."""
    return np.vstack([a[1:], a[-1:]])
