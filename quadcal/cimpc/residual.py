"""Time-stepping contact residual r(w; θ, κ) of the centroidal model (thesis eq. 3.9–3.18).

Unknowns w (18 + 12 n_c; 66 for four contacts), grouped so that complementarity pairs line up:

    w = [q₂ (18) | x = (γ (n_c), ψ (n_c), β (4 n_c)) | z = (s_φ (n_c), s_ψ (n_c), η (4 n_c))]

Data θ = [q₀, q₁ (18 each), u (12)], with v₁ = (q₁ − q₀)/h and v₂ = (q₂ − q₁)/h. Rows (forces in N,
so λ and u are forces, not the thesis' impulses; eq. 3.10 divided by h):

    dynamics  M (v₁ − v₂)/h − C(v₂) + B(q₂) u + Nᵀ γ + Dᵀ β = 0           (3.10)
    distance  s_φ − φ(q₂) = 0                                            (3.11)
    cone      s_ψ − (μ γ − Σ_j β_j) = 0                                   (3.12)
    MDP       η − D v₂ − E ψ = 0                                          (3.13)
    central   x ∘ z − κ 1 = 0,  x, z > 0                                 (3.14–3.18)

N stacks the contact normals and D the pyramid directions (t₁, t₂, −t₁, −t₂) at each contact's foot
columns; E repeats ψ of each contact over its four directions.
"""

from dataclasses import dataclass

import numpy as np

from quadcal.cimpc.model import N_Q, N_U, CentroidalModel, foot_slice
from quadcal.cimpc.surfaces import Environment

N_THETA = 2 * N_Q + N_U
THETA_Q0 = slice(0, N_Q)
THETA_Q1 = slice(N_Q, 2 * N_Q)
THETA_U = slice(2 * N_Q, N_THETA)


@dataclass(frozen=True)
class Layout:
    """Index layout of w and of the residual rows for n_c contacts."""

    n_contacts: int

    @property
    def n_pairs(self) -> int:
        return 6 * self.n_contacts

    @property
    def n_w(self) -> int:
        return N_Q + 2 * self.n_pairs

    @property
    def q2(self) -> slice:
        return slice(0, N_Q)

    @property
    def x(self) -> slice:
        return slice(N_Q, N_Q + self.n_pairs)

    @property
    def z(self) -> slice:
        return slice(N_Q + self.n_pairs, self.n_w)

    @property
    def gamma(self) -> slice:
        return slice(N_Q, N_Q + self.n_contacts)

    @property
    def psi(self) -> slice:
        return slice(N_Q + self.n_contacts, N_Q + 2 * self.n_contacts)

    @property
    def beta(self) -> slice:
        return slice(N_Q + 2 * self.n_contacts, N_Q + self.n_pairs)

    @property
    def s_phi(self) -> slice:
        start = N_Q + self.n_pairs
        return slice(start, start + self.n_contacts)

    @property
    def s_psi(self) -> slice:
        start = N_Q + self.n_pairs + self.n_contacts
        return slice(start, start + self.n_contacts)

    @property
    def eta(self) -> slice:
        return slice(N_Q + self.n_pairs + 2 * self.n_contacts, self.n_w)

    @property
    def dynamics_rows(self) -> slice:
        return slice(0, N_Q)

    @property
    def linear_rows(self) -> slice:
        """Rows kept (linearized) in eq. 3.28: dynamics, distance, cone and MDP rows."""
        return slice(0, N_Q + self.n_pairs)

    @property
    def central_rows(self) -> slice:
        return slice(N_Q + self.n_pairs, self.n_w)


class ContactResidual:
    """r(w; θ, κ) of eq. 3.10–3.16 and its Jacobians ∂r/∂w, ∂r/∂θ for one model, environment and h."""

    def __init__(self, model: CentroidalModel, env: Environment, dt_s: float) -> None:
        self.model = model
        self.env = env
        self.dt_s = float(dt_s)
        nc = len(env.contacts)
        self.layout = lay = Layout(nc)
        self.friction_coefficient = model.params.friction_coefficient
        normals = np.zeros((nc, N_Q))
        directions = np.zeros((4 * nc, N_Q))
        for c, contact in enumerate(env.contacts):
            t1, t2, n = contact.surface.frame()
            cols = foot_slice(contact.foot)
            normals[c, cols] = n
            for j, d in enumerate((t1, t2, -t1, -t2)):
                directions[4 * c + j, cols] = d
        self.normal_map = normals
        self.direction_map = directions
        self.psi_expand = np.kron(np.eye(nc), np.ones((4, 1)))

        h = self.dt_s
        mu = self.friction_coefficient
        jac = np.zeros((lay.n_w, lay.n_w))
        dyn = lay.dynamics_rows
        jac[dyn, lay.gamma] = normals.T
        jac[dyn, lay.beta] = directions.T
        rows_phi, rows_psi, rows_eta = self._z_rows()
        jac[rows_phi, lay.s_phi] = np.eye(nc)
        jac[rows_psi, lay.s_psi] = np.eye(nc)
        jac[rows_psi, lay.gamma] = -mu * np.eye(nc)
        jac[rows_psi, lay.beta] = self.psi_expand.T
        jac[rows_eta, lay.eta] = np.eye(4 * nc)
        jac[rows_eta, lay.psi] = -self.psi_expand
        jac[rows_eta, lay.q2] = -directions / h
        self._jacobian_template = jac
        n_pairs = lay.n_pairs
        central = np.arange(lay.central_rows.start, lay.n_w)
        self._central_x_entries = (central, np.arange(lay.x.start, lay.x.start + n_pairs))
        self._central_z_entries = (central, np.arange(lay.z.start, lay.z.start + n_pairs))

    def _z_rows(self) -> tuple[slice, slice, slice]:
        nc = self.layout.n_contacts
        return slice(N_Q, N_Q + nc), slice(N_Q + nc, N_Q + 2 * nc), slice(N_Q + 2 * nc, N_Q + 6 * nc)

    def signed_distances(self, q: np.ndarray) -> np.ndarray:
        """φ(q) (n_c), m."""
        return np.array([c.surface.distance(q[foot_slice(c.foot)]) for c in self.env.contacts])

    def distance_jacobian(self, q: np.ndarray) -> np.ndarray:
        """∂φ/∂q (n_c, 18)."""
        out = np.zeros((self.layout.n_contacts, N_Q))
        for c, contact in enumerate(self.env.contacts):
            out[c, foot_slice(contact.foot)] = contact.surface.gradient(q[foot_slice(contact.foot)])
        return out

    def contact_forces_world(self, w: np.ndarray) -> np.ndarray:
        """Total contact force on each foot (4, 3), world, N: Σ_c (n γ + D β)."""
        lay = self.layout
        generalized = self.normal_map.T @ w[lay.gamma] + self.direction_map.T @ w[lay.beta]
        return generalized[6:].reshape(4, 3)

    def residual(self, w: np.ndarray, theta: np.ndarray, kappa: float) -> np.ndarray:
        """r(w; θ, κ) (n_w)."""
        lay = self.layout
        h = self.dt_s
        q0, q1, u = theta[THETA_Q0], theta[THETA_Q1], theta[THETA_U]
        q2 = w[lay.q2]
        x, z = w[lay.x], w[lay.z]
        v1 = (q1 - q0) / h
        v2 = (q2 - q1) / h
        model = self.model
        gamma, beta = w[lay.gamma], w[lay.beta]
        out = np.empty(lay.n_w)
        out[lay.dynamics_rows] = (model.mass_matrix @ (v1 - v2) / h - model.bias(v2)
                                  + model.apply_input(q2, u)
                                  + self.normal_map.T @ gamma + self.direction_map.T @ beta)
        rows_phi, rows_psi, rows_eta = self._z_rows()
        out[rows_phi] = w[lay.s_phi] - self.signed_distances(q2)
        out[rows_psi] = w[lay.s_psi] - self.friction_coefficient * gamma + self.psi_expand.T @ beta
        out[rows_eta] = w[lay.eta] - self.direction_map @ v2 - self.psi_expand @ w[lay.psi]
        out[lay.central_rows] = x * z - kappa
        return out

    def jacobian_w(self, w: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """∂r/∂w (n_w, n_w)."""
        lay = self.layout
        h = self.dt_s
        q1, u = theta[THETA_Q1], theta[THETA_U]
        q2 = w[lay.q2]
        v2 = (q2 - q1) / h
        model = self.model
        jac = self._jacobian_template.copy()
        jac[lay.dynamics_rows, lay.q2] = (-model.mass_matrix / h**2 - model.bias_velocity_jacobian(v2) / h
                                          + model.input_map_config_jacobian(q2, u))
        rows_phi = self._z_rows()[0]
        jac[rows_phi, lay.q2] = -self.distance_jacobian(q2)
        jac[self._central_x_entries] = w[lay.z]
        jac[self._central_z_entries] = w[lay.x]
        return jac

    def jacobian_theta(self, w: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """∂r/∂θ (n_w, 48) with θ = (q₀, q₁, u)."""
        lay = self.layout
        h = self.dt_s
        q1 = theta[THETA_Q1]
        q2 = w[lay.q2]
        v2 = (q2 - q1) / h
        model = self.model
        out = np.zeros((lay.n_w, N_THETA))
        dyn = lay.dynamics_rows
        out[dyn, THETA_Q0] = -model.mass_matrix / h**2
        out[dyn, THETA_Q1] = 2.0 * model.mass_matrix / h**2 + model.bias_velocity_jacobian(v2) / h
        out[dyn, THETA_U] = model.input_map(q2)
        out[self._z_rows()[2], THETA_Q1] = self.direction_map / h
        return out
