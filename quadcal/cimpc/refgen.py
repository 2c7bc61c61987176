"""Offline reference generation: trajectory optimization with the contact model (thesis §3.6.1).

Given a hand design (configurations and which contacts are loaded at each step), solve

    min  Σ_t ½‖W_q (q_t − q_t^design)‖² + ½ w_u² ‖u_t − ū_static‖² + ½ ‖W_f (f_t − f̄_t)‖²
    s.t. dynamics rows of eq. 3.10 at every step (contact force f = (β₁, β₂, γ) in the contact frame for
         loaded contacts, zero otherwise),
         loaded contacts: φ(q_{t+2}) = 0, no tangential motion t_k · (p(q_{t+2}) − p(q_{t+1})) = 0 and
         the friction pyramid |β₁| + |β₂| ≤ μ γ (four faces μγ ∓ β₁ ∓ β₂ ≥ 0, so γ ≥ 0),
         periodic: q_T = q_0 + stride, q_{T+1} = q_1 + stride; otherwise a static start (on its loaded
         surfaces) and a static end,

by Gauss-Newton SQP (sparse KKT) with a primal-dual log barrier for the pyramid faces g = A f ≥ 0:
face multipliers z with g z = ρ, the term Aᵀ diag(z/g) A in the KKT Hessian and Aᵀ ρ/g in its gradient,
fraction-to-boundary steps (99 %) for g and z, and ρ lowered to a tenth of the mean g z each time the
equality constraints are met to 1e-4, down to its floor; every iterate stays strictly inside the
pyramid. The KKT system is regularized for its redundant rows and the regularization's error removed by
iterative refinement with the same factorization. f̄ has no tangential part and shares the weight evenly
over the loaded contacts (or follows the design's normal targets); W_f weighs tangential forces more.
The contact schedule stands in for the complementarity constraints; the
result is then written as full step solutions w̄_t and checked against eq. 3.10–3.18 at κ = 0
(unilateral γ ≥ 0, the friction pyramid, φ ≥ 0 in flight) and against hard re-solves of each step.
"""

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sparse
import scipy.sparse.linalg as spla

from quadcal.cimpc import gaits
from quadcal.cimpc.dynamics import ContactDynamics
from quadcal.cimpc.model import N_Q, N_U, CentroidalModel, CentroidalParams, foot_slice
from quadcal.cimpc.reference import Reference, check_feasibility
from quadcal.cimpc.residual import THETA_Q0, THETA_Q1, THETA_U
from quadcal.cimpc.surfaces import Environment, box_step, flat_ground, wall
from quadcal.errors import SolverFailed

REFINEMENT_STEPS = 3
BARRIER_UPDATE_VIOLATION = 1e-4
BARRIER_REDUCTION = 0.1


@dataclass(frozen=True)
class TrajOptSettings:
    """Weights (square roots) and iteration limits of the reference optimization."""

    body_weight: float = 100.0
    angle_weight: float = 50.0
    foot_weight: float = 200.0
    input_weight: float = 0.03
    force_weight: float = 0.01
    tangential_force_weight: float = 0.3
    max_iterations: int = 30
    constraint_tol: float = 1e-8
    friction_barrier_start: float = 1.0
    friction_barrier_end: float = 1e-6


class _Variables:
    """Index map of y = [q_0..q_{T+1}, u_0..u_{T−1}, f of each loaded contact per step]."""

    def __init__(self, n_knots: int, active: np.ndarray) -> None:
        self.n_knots = n_knots
        self.q_start = 0
        self.u_start = (n_knots + 2) * N_Q
        self.f_start = self.u_start + n_knots * N_U
        self.force_slot = -np.ones(active.shape, dtype=int)
        slots = np.flatnonzero(active.ravel())
        self.force_slot.ravel()[slots] = self.f_start + 3 * np.arange(slots.size)
        self.size = self.f_start + 3 * slots.size

    def q(self, t: int) -> slice:
        return slice(t * N_Q, (t + 1) * N_Q)

    def u(self, t: int) -> slice:
        return slice(self.u_start + t * N_U, self.u_start + (t + 1) * N_U)


def _step_w(dyn: ContactDynamics, q2: np.ndarray, forces: np.ndarray) -> np.ndarray:
    """w with q₂ and the given (β₁, β₂, γ) per contact (others zero) — enough for the dynamics rows."""
    lay = dyn.layout
    w = np.zeros(lay.n_w)
    w[lay.q2] = q2
    w[lay.gamma] = forces[:, 2]
    beta = w[lay.beta].reshape(-1, 4)
    beta[:, 0], beta[:, 1] = forces[:, 0], forces[:, 1]
    w[lay.beta] = beta.ravel()
    return w


def _fraction_to_boundary(value: np.ndarray, change: np.ndarray, keep: float = 0.99) -> float:
    """Largest α ≤ 1 with value + α change ≥ (1 − keep) value (value > 0)."""
    closing = change < 0.0
    return min(1.0, keep * float(np.min(-value[closing] / change[closing], initial=np.inf)))


def optimize(dyn: ContactDynamics, design: gaits.Design, settings: TrajOptSettings = TrajOptSettings()
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Solve the schedule-constrained problem; returns q (T+2, 18), u (T, 12), forces (T, n_c, 3)."""
    n_knots = design.active.shape[0]
    n_c = dyn.layout.n_contacts
    var = _Variables(n_knots, design.active)
    params = dyn.residual.model.params
    u_static = np.tile([0.0, 0.0, params.body_mass_kg * params.gravity_m_s2 / 4.0], 4)
    frames = [c.surface.frame() for c in dyn.residual.env.contacts]
    shift = np.zeros(N_Q)
    shift[[0, 6, 9, 12, 15]] = design.stride_x_m

    # Linear least-squares part F(y) = W (y − y_design).
    q_w = np.concatenate([np.full(3, settings.body_weight), np.full(3, settings.angle_weight),
                          np.full(12, settings.foot_weight)])
    n_forces = (var.size - var.f_start) // 3
    f_w = np.tile([settings.tangential_force_weight, settings.tangential_force_weight, settings.force_weight],
                  n_forces)
    weights = np.concatenate([np.tile(q_w, n_knots + 2), np.full(n_knots * N_U, settings.input_weight), f_w])
    # Normal forces are pulled toward the design's targets, else an even share of the weight over the
    # loaded contacts of each step.
    if design.normal_targets_n is not None:
        targets = design.normal_targets_n
    else:
        weight_n = (params.body_mass_kg + 4 * params.foot_mass_kg) * params.gravity_m_s2
        targets = weight_n / np.maximum(design.active.sum(axis=1, keepdims=True), 1) * np.ones(design.active.shape)
    f_design = np.zeros((n_forces, 3))
    f_design[:, 2] = targets[design.active]
    y_design = np.concatenate([design.q.ravel(), np.tile(u_static, n_knots), f_design.ravel()])
    y = y_design.copy()

    def unpack(vec: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q = vec[: var.u_start].reshape(n_knots + 2, N_Q)
        u = vec[var.u_start: var.f_start].reshape(n_knots, N_U)
        f = np.zeros((n_knots, n_c, 3))
        for t, c in zip(*np.nonzero(design.active)):
            f[t, c] = vec[var.force_slot[t, c]: var.force_slot[t, c] + 3]
        return q, u, f

    def constraints(vec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q, u, f = unpack(vec)
        rows, jac_rows = [], []
        lay = dyn.layout
        for t in range(n_knots):
            theta = np.concatenate([q[t], q[t + 1], u[t]])
            w = _step_w(dyn, q[t + 2], f[t])
            r = dyn.residual.residual(w, theta, 0.0)[lay.dynamics_rows]
            jw = dyn.residual.jacobian_w(w, theta)[lay.dynamics_rows]
            jt = dyn.residual.jacobian_theta(w, theta)[lay.dynamics_rows]
            block = np.zeros((N_Q, var.size))
            block[:, var.q(t)] = jt[:, THETA_Q0]
            block[:, var.q(t + 1)] = jt[:, THETA_Q1]
            block[:, var.u(t)] = jt[:, THETA_U]
            block[:, var.q(t + 2)] = jw[:, lay.q2]
            for c in np.flatnonzero(design.active[t]):
                col = var.force_slot[t, c]
                block[:, col] = jw[:, lay.beta.start + 4 * c]
                block[:, col + 1] = jw[:, lay.beta.start + 4 * c + 1]
                block[:, col + 2] = jw[:, lay.gamma.start + c]
            rows.append(r)
            jac_rows.append(block)
            for c in np.flatnonzero(design.active[t]):
                contact = dyn.residual.env.contacts[c]
                feet = foot_slice(contact.foot)
                block = np.zeros((3, var.size))
                block[0, var.q(t + 2).start + feet.start: var.q(t + 2).start + feet.stop] = \
                    contact.surface.gradient(q[t + 2, feet])
                slip = q[t + 2, feet] - q[t + 1, feet]
                for k in range(2):
                    tangent = frames[c][k]
                    block[1 + k, var.q(t + 2).start + feet.start: var.q(t + 2).start + feet.stop] = tangent
                    block[1 + k, var.q(t + 1).start + feet.start: var.q(t + 1).start + feet.stop] = -tangent
                rows.append(np.array([contact.surface.distance(q[t + 2, feet]), frames[c][0] @ slip,
                                      frames[c][1] @ slip]))
                jac_rows.append(block)
        if design.periodic:
            ends = [(n_knots, 0), (n_knots + 1, 1)]
            for late, early in ends:
                block = np.zeros((N_Q, var.size))
                block[:, var.q(late)] = np.eye(N_Q)
                block[:, var.q(early)] = -np.eye(N_Q)
                rows.append(q[late] - q[early] - shift)
                jac_rows.append(block)
        else:
            for late, early in [(1, 0), (n_knots, n_knots - 1), (n_knots + 1, n_knots)]:
                block = np.zeros((N_Q, var.size))
                block[:, var.q(late)] = np.eye(N_Q)
                block[:, var.q(early)] = -np.eye(N_Q)
                rows.append(q[late] - q[early])
                jac_rows.append(block)
            for c in np.flatnonzero(design.active[0]):  # the static start touches its loaded surfaces
                contact = dyn.residual.env.contacts[c]
                feet = foot_slice(contact.foot)
                block = np.zeros((1, var.size))
                block[0, var.q(1).start + feet.start: var.q(1).start + feet.stop] = \
                    contact.surface.gradient(q[1, feet])
                rows.append(np.array([contact.surface.distance(q[1, feet])]))
                jac_rows.append(block)
        return np.concatenate(rows), np.vstack(jac_rows)

    w2 = weights**2
    mu = dyn.residual.friction_coefficient
    faces = np.array([[-s1, -s2, mu] for s1 in (1.0, -1.0) for s2 in (1.0, -1.0)])
    pyramid = sparse.kron(sparse.eye(n_forces), faces, format="csr")  # g = A f ≥ 0, f = y[f_start:]
    barrier = settings.friction_barrier_start
    face_force = barrier / (pyramid @ y[var.f_start:])  # the faces' multipliers z, g z = ρ on the central path
    for _ in range(settings.max_iterations):
        c_val, c_jac = constraints(y)
        if np.abs(c_val).max() <= settings.constraint_tol and barrier <= settings.friction_barrier_end:
            break
        n_con = c_val.size
        jac = sparse.csr_matrix(c_jac)
        face_gap = pyramid @ y[var.f_start:]
        hessian = sparse.diags(w2) + sparse.block_diag([
            sparse.csr_matrix((var.f_start, var.f_start)),
            pyramid.T @ sparse.diags(face_force / face_gap) @ pyramid])
        kkt = sparse.bmat([[hessian, jac.T], [jac, None]], format="csc")
        # Dual regularization: no-slip rows chained over a stance and the periodicity rows are redundant.
        regularized = spla.splu((kkt + sparse.diags(np.concatenate([np.full(var.size, 1e-9),
                                                                      np.full(n_con, -1e-12)]))).tocsc())
        gradient = w2 * (y - y_design)
        gradient[var.f_start:] -= pyramid.T @ (barrier / face_gap)
        rhs = np.concatenate([-gradient, -c_val])
        step = regularized.solve(rhs)
        for _ in range(REFINEMENT_STEPS):  # the regularization's error, removed with the same factorization
            step += regularized.solve(rhs - kkt @ step)
        gap_step = pyramid @ step[var.f_start: var.size]
        force_step = barrier / face_gap - face_force - face_force / face_gap * gap_step
        y = y + _fraction_to_boundary(face_gap, gap_step) * step[: var.size]
        face_force = face_force + _fraction_to_boundary(face_force, force_step) * force_step
        if np.abs(c_val).max() <= BARRIER_UPDATE_VIOLATION:  # near the constraints: follow the path down
            barrier = max(BARRIER_REDUCTION * float(np.mean(face_force * (pyramid @ y[var.f_start:]))),
                          settings.friction_barrier_end)
    else:
        raise SolverFailed(f"reference optimization: constraints not met after {settings.max_iterations} "
                           f"iterations (max violation {np.abs(c_val).max():.2e})")
    return unpack(y)


def step_solutions(dyn: ContactDynamics, q: np.ndarray, forces: np.ndarray) -> np.ndarray:
    """Full step solutions w̄_t (T, n_w) at κ = 0 from the optimized motion and contact forces.

    Loaded contacts stick: β splits the tangential force into its positive parts, ψ = 0, η = D v₂,
    s_ψ = μ γ − Σβ. Unloaded contacts: γ = β = 0, s_φ = φ, ψ = max(0, −D v₂) so that η ≥ 0, s_ψ = 0.
    """
    lay = dyn.layout
    res = dyn.residual
    mu = res.friction_coefficient
    out = np.zeros((q.shape[0] - 2, lay.n_w))
    for t in range(out.shape[0]):
        w = out[t]
        w[lay.q2] = q[t + 2]
        f = forces[t]
        beta = np.stack([np.maximum(f[:, 0], 0), np.maximum(f[:, 1], 0),
                         np.maximum(-f[:, 0], 0), np.maximum(-f[:, 1], 0)], axis=1)
        w[lay.gamma] = f[:, 2]
        w[lay.beta] = beta.ravel()
        slip = (res.direction_map @ (q[t + 2] - q[t + 1]) / dyn.dt_s).reshape(-1, 4)
        loaded = np.abs(f).sum(axis=1) > 0.0
        psi = np.where(loaded, 0.0, np.maximum(0.0, -slip.min(axis=1)))
        w[lay.psi] = psi
        w[lay.eta] = (slip + psi[:, None]).ravel()
        w[lay.s_phi] = res.signed_distances(q[t + 2])
        w[lay.s_psi] = mu * f[:, 2] - beta.sum(axis=1)
    return out


def generate(name: str, design: gaits.Design, env: Environment, dt_s: float,
             params: CentroidalParams = CentroidalParams(), settings: TrajOptSettings = TrajOptSettings(),
             design_settings: dict | None = None) -> Reference:
    """Optimize a design into a Reference and verify it; raises SolverFailed when it is infeasible.
    The trajectory-optimization settings, `design_settings` and the feasibility report are stored in
    the reference's JSON settings."""
    dyn = ContactDynamics(CentroidalModel(params), env, dt_s)
    q, u, forces = optimize(dyn, design, settings)
    ref = Reference(name, dt_s, q, u, step_solutions(dyn, q, forces), env, params, design.periodic,
                    design.stride_x_m)
    report = check_feasibility(ref)
    ref.settings = {"design": design_settings or {}, "trajopt": dict(settings.__dict__),
                    "feasibility": report.to_dict()}
    if not report.ok():
        raise SolverFailed(f"reference {name!r} is not contact-feasible: {report.to_dict()}")
    return ref


def stand_reference(dt_s: float = 0.05, n_knots: int = 8, params: CentroidalParams = CentroidalParams()
                    ) -> Reference:
    """Standing still on flat ground."""
    return generate("stand", gaits.stand(n_knots), flat_ground(), dt_s, params,
                    design_settings={"n_knots": n_knots})


def trot_reference(dt_s: float = 0.05, cycle_s: float = 0.8, speed_m_s: float = 0.0,
                   params: CentroidalParams = CentroidalParams()) -> Reference:
    """Trot in place (speed 0) or slowly forward on flat ground (thesis §3.6.4: dt 0.05, 0.8 s cycle)."""
    return generate("trot", gaits.trot(dt_s, cycle_s, speed_m_s), flat_ground(), dt_s, params,
                    design_settings={"cycle_s": cycle_s, "speed_m_s": speed_m_s})


def box_climb_reference(dt_s: float = 0.05, step_height_m: float = 0.2, step_edge_x_m: float = 0.25,
                        params: CentroidalParams = CentroidalParams()) -> Reference:
    """Front feet onto the smooth box step, then lean onto it (thesis §3.6.5); non-periodic."""
    env = box_step(step_height_m, step_edge_x_m)
    return generate("box-climb", gaits.box_climb(step_height_m, step_edge_x_m), env, dt_s, params,
                    design_settings={"step_height_m": step_height_m, "step_edge_x_m": step_edge_x_m})


def wall_lean_reference(dt_s: float = 0.05, wall_x_m: float = 0.25,
                        params: CentroidalParams = CentroidalParams()) -> Reference:
    """Both front feet onto a wall, the CoM shifted back (thesis §3.6.6); non-periodic. The normal-force
    targets are tracked harder here so that the feet press the wall instead of hanging on it."""
    settings = TrajOptSettings(force_weight=0.3)
    weight_n = (params.body_mass_kg + 4 * params.foot_mass_kg) * params.gravity_m_s2
    return generate("wall-lean", gaits.wall_lean(wall_x_m, weight_n=weight_n), wall(wall_x_m), dt_s, params, settings,
                    design_settings={"wall_x_m": wall_x_m})


REFERENCES = {"stand": stand_reference, "trot": trot_reference, "box-climb": box_climb_reference,
              "wall-lean": wall_lean_reference}
"""Reference generators by name, each called as f(dt_s=..., params=...) with defaults for the rest."""
