"""Centroidal quadruped: one rigid body plus four virtual point-mass feet (thesis §3.4, eq. 3.31).

Configuration q (18) = [p_body (world, m), θ_body (roll, pitch, yaw, rad), p_FR, p_FL, p_RR, p_RL (world, m)].
Input u (12) = [u_FR, u_FL, u_RR, u_RL]: u_i (world, N) is the force leg i exerts on the body, acting at
foot i, and the foot point mass receives the reaction −u_i (as in ContactImplicitMPC.jl's centroidal model).
So the eq. 3.32 force F_i on the point mass is −u_i, and in stance the ground force is λ_i ≈ u_i + m_f g.

Generalized forces (velocity v = q̇, Euler rates used as body angular velocity, i.e. the small roll/pitch
approximation of the reference model, so M is constant):

    M = diag(m_b I₃, I_b, m_f I₁₂)
    C(v) = [m_b g e_z;  ω × I_b ω;  m_f g e_z (×4)],  ω = v[3:6]
    B(q) u = [Σ u_i;  R(θ)ᵀ Σ (p_i − p_body) × u_i;  −u_FR; −u_FL; −u_RR; −u_RL]
"""

from dataclasses import dataclass, field

import numpy as np

from quadcal.rotations import cross, rpy_matrix_and_derivatives, skew
from quadcal.constants import GRAVITY_M_S2

N_Q = 18
N_U = 12
N_FEET = 4
FOOT_NAMES = ("FR", "FL", "RR", "RL")
BODY_POS = slice(0, 3)
BODY_RPY = slice(3, 6)
FEET = slice(6, 18)


def foot_slice(foot: int) -> slice:
    """Slice of foot `foot` (0..3, order FR, FL, RR, RL) in q."""
    return slice(6 + 3 * foot, 9 + 3 * foot)


def _default_inertia() -> np.ndarray:
    # ContactImplicitMPC.jl centroidal quadruped: A1 trunk inertia scaled by 10 (whole-robot stand-in).
    return np.diag([0.178533, 0.377999, 0.456542])


@dataclass(frozen=True)
class CentroidalParams:
    """Physical parameters of the centroidal model (defaults: ContactImplicitMPC.jl, FACTS §6)."""

    body_mass_kg: float = 13.5
    body_inertia_kgm2: np.ndarray = field(default_factory=_default_inertia)
    foot_mass_kg: float = 0.2
    gravity_m_s2: float = GRAVITY_M_S2
    friction_coefficient: float = 0.3


class CentroidalModel:
    """Mass matrix, bias and input map of eq. 3.31 with their derivatives."""

    def __init__(self, params: CentroidalParams | None = None) -> None:
        self.params = params or CentroidalParams()
        p = self.params
        self.inertia_kgm2 = np.asarray(p.body_inertia_kgm2, dtype=float)
        mass = np.zeros((N_Q, N_Q))
        mass[BODY_POS, BODY_POS] = p.body_mass_kg * np.eye(3)
        mass[BODY_RPY, BODY_RPY] = self.inertia_kgm2
        mass[FEET, FEET] = p.foot_mass_kg * np.eye(12)
        self.mass_matrix = mass
        gravity = np.zeros(N_Q)
        gravity[2] = p.body_mass_kg * p.gravity_m_s2
        gravity[8::3] = p.foot_mass_kg * p.gravity_m_s2
        self.gravity_force_n = gravity

    def bias(self, v: np.ndarray) -> np.ndarray:
        """C(v) (18): gravity plus the gyroscopic term ω × I ω."""
        out = self.gravity_force_n.copy()
        omega = v[BODY_RPY]
        out[BODY_RPY] = cross(omega, self.inertia_kgm2 @ omega)
        return out

    def bias_velocity_jacobian(self, v: np.ndarray) -> np.ndarray:
        """∂C/∂v (18, 18); only the rotational block [ω]× I − [I ω]× is non-zero."""
        out = np.zeros((N_Q, N_Q))
        omega = v[BODY_RPY]
        out[BODY_RPY, BODY_RPY] = skew(omega) @ self.inertia_kgm2 - skew(self.inertia_kgm2 @ omega)
        return out

    def apply_input(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """B(q) u (18) without forming B."""
        rot, _ = rpy_matrix_and_derivatives(q[BODY_RPY])
        u_feet = u.reshape(N_FEET, 3)
        arms_world_m = q[FEET].reshape(N_FEET, 3) - q[BODY_POS]
        out = np.empty(N_Q)
        out[BODY_POS] = u_feet.sum(axis=0)
        out[BODY_RPY] = rot.T @ cross(arms_world_m, u_feet).sum(axis=0)
        out[FEET] = -u
        return out

    def input_map(self, q: np.ndarray) -> np.ndarray:
        """B(q) (18, 12)."""
        rot, _ = rpy_matrix_and_derivatives(q[BODY_RPY])
        out = np.zeros((N_Q, N_U))
        for i in range(N_FEET):
            cols = slice(3 * i, 3 * i + 3)
            out[BODY_POS, cols] = np.eye(3)
            out[BODY_RPY, cols] = rot.T @ skew(q[foot_slice(i)] - q[BODY_POS])
            out[foot_slice(i), cols] = -np.eye(3)
        return out

    def input_map_config_jacobian(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """∂(B(q) u)/∂q (18, 18); only the torque rows τ = Rᵀ Σ (p_i − p_body) × u_i depend on q."""
        rot, d_rot = rpy_matrix_and_derivatives(q[BODY_RPY])
        u_feet = u.reshape(N_FEET, 3)
        arms_world_m = q[FEET].reshape(N_FEET, 3) - q[BODY_POS]
        moment_world = cross(arms_world_m, u_feet).sum(axis=0)
        out = np.zeros((N_Q, N_Q))
        for i in range(N_FEET):
            out[BODY_RPY, foot_slice(i)] = -rot.T @ skew(u_feet[i])
        out[BODY_RPY, BODY_POS] = rot.T @ skew(u_feet.sum(axis=0))
        out[BODY_RPY, BODY_RPY] = np.einsum("jab,a->bj", d_rot, moment_world)  # (∂R/∂θ_j)ᵀ m
        return out
