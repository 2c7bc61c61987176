"""Linearized single-rigid-body (SRB) quadruped model with optional reaction wheels (thesis eq. 2.15).

State  x = [Θ (rpy, rad), r (CoM, world, m), ω (world, rad/s), v (CoM, world, m/s),
          ρ (wheel momenta along their axes, N·m·s)]
Input  u = [f_FR, f_FL, f_RR, f_RL (ground-reaction forces, world, N), τ_w (wheel torques, N·m)]

Continuous model, linearized about roll = pitch = 0 at yaw ψ, Coriolis terms dropped (eq. 2.14):

    Θ̇ = R_z(ψ)ᵀ ω                       ṙ = v
    ω̇ = I_W⁻¹ (Σ_i [p_i]× f_i − R_z(ψ) Wᵀ τ_w)     v̇ = Σ_i f_i / m + g
    ρ̇ = τ_w

with I_W = R_z I_B R_zᵀ, p_i the foot position minus the CoM (world) and W the (n_w, 3) wheel spin axes in
the base frame. Sign convention: τ_w is the torque the motor applies TO wheel j about its axis, so the wheel's
axial momentum grows as ρ̇_j = τ_w,j and the body receives the reaction −Wᵀ τ_w (base frame).

A² = 0 (only the Θ and r rows are non-zero and they depend only on ω and v), which makes the
zero-order-hold discretization a two-term series (`SrbModel.discrete`) and the trapezoidal rule exact
(`SrbModel.trapezoidal`).
"""

import numpy as np
from quadcal.constants import GRAVITY_M_S2

GRAVITY_WORLD_M_S2 = np.array([0.0, 0.0, -GRAVITY_M_S2])
N_LEGS = 4
N_BASE_STATES = 12
N_FORCES = 3 * N_LEGS

THETA = slice(0, 3)
POS = slice(3, 6)
OMEGA = slice(6, 9)
VEL = slice(9, 12)


def rot_z(yaw_rad: np.ndarray) -> np.ndarray:
    """Rotation matrices R_z(ψ) (..., 3, 3) taking yaw-frame vectors to the world frame."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    out = np.zeros(np.shape(yaw_rad) + (3, 3))
    out[..., 0, 0], out[..., 0, 1] = c, -s
    out[..., 1, 0], out[..., 1, 1] = s, c
    out[..., 2, 2] = 1.0
    return out


# Levi-Civita ε_{akb}: ([p]×)_{ab} = Σ_k ε_{akb} p_k, so row a of [p]× is p @ _LEVI_CIVITA[a].
_LEVI_CIVITA = np.zeros((3, 3, 3))
_LEVI_CIVITA[0, 1, 2] = _LEVI_CIVITA[1, 2, 0] = _LEVI_CIVITA[2, 0, 1] = 1.0
_LEVI_CIVITA[0, 2, 1] = _LEVI_CIVITA[1, 0, 2] = _LEVI_CIVITA[2, 1, 0] = -1.0


class SrbModel:
    """The continuous and discrete SRB model of one robot; constant entries are precomputed."""

    def __init__(self, mass_kg: float, inertia_base_kgm2: np.ndarray, wheel_axes_in_base: np.ndarray) -> None:
        """wheel_axes_in_base: (n_w, 3) unit spin axes, n_w = 0 without wheels."""
        axes = np.asarray(wheel_axes_in_base, float).reshape(-1, 3)
        self.n_wheels = len(axes)
        self.nx = N_BASE_STATES + self.n_wheels
        self.nu = N_FORCES + self.n_wheels
        self._inertia_inv_base = np.linalg.inv(inertia_base_kgm2)
        self._a_const = np.zeros((self.nx, self.nx))
        self._a_const[POS, VEL] = np.eye(3)
        self._b_const = np.zeros((self.nx, self.nu))
        self._b_const[VEL, :N_FORCES] = np.tile(np.eye(3) / mass_kg, N_LEGS)
        self._b_const[OMEGA, N_FORCES:] = -axes.T  # reaction torque on the base per N·m on each wheel
        self._b_const[N_BASE_STATES:, N_FORCES:] = np.eye(self.n_wheels)
        self.gravity_term = np.zeros(self.nx)
        self.gravity_term[VEL] = GRAVITY_WORLD_M_S2

    def continuous(
        self, yaw_rad: np.ndarray, feet_rel_com_world_m: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ẋ = A x + B u + c at N linearization points: yaw_rad (N,), feet (N, 4, 3) or (4, 3) for all N.

        Returns A (N, nx, nx), B (N, nx, nu) and the gravity term c (nx,). The ω rows are computed as
        R_z I_B⁻¹ T with T = [R_zᵀ [p_1]× … R_zᵀ [p_4]×, −Wᵀ], the torque map in the yaw frame.
        """
        n_steps = len(yaw_rad)
        rz = rot_z(yaw_rad)
        rz_t = np.swapaxes(rz, -1, -2)
        a = np.repeat(self._a_const[None], n_steps, axis=0)
        a[:, THETA, OMEGA] = rz_t
        b = np.repeat(self._b_const[None], n_steps, axis=0)
        feet = np.asarray(feet_rel_com_world_m)
        # [[p_1]× … [p_4]×], (N, 3, 12) or (3, 12)
        cross = (feet[..., None, :, :] @ _LEVI_CIVITA).reshape(feet.shape[:-2] + (3, N_FORCES))
        b[:, OMEGA, :N_FORCES] = rz_t @ cross
        b[:, OMEGA] = (rz @ self._inertia_inv_base) @ b[:, OMEGA]
        return a, b, self.gravity_term

    def discrete(
        self, yaw_rad: np.ndarray, feet_rel_com_world_m: np.ndarray, dt_s: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact zero-order hold x_{k+1} = A_d x_k + B_d u_k + c_d at N linearization points.

        A² = 0, so with M = [[A, B, c], [0, 0, 0]], M³ = 0 and exp(M dt) = I + M dt + M² dt²/2:
            A_d = I + A dt,   B_d = B dt + A B dt²/2,   c_d = c dt + A c dt²/2.
        Only the Θ and r rows of A are non-zero, so A B is formed for those rows alone.
        Returns A_d (N, nx, nx), B_d (N, nx, nu), c_d (N, nx).
        """
        a, b, c = self.continuous(yaw_rad, feet_rel_com_world_m)
        half_dt2 = 0.5 * dt_s * dt_s
        ad = dt_s * a + np.eye(self.nx)
        bd = dt_s * b
        bd[:, :6] += half_dt2 * (a[:, :6] @ b)
        cd = dt_s * c + half_dt2 * (a @ c)
        return ad, bd, cd

    def trapezoidal(
        self, yaw_rad: np.ndarray, feet_rel_com_world_m: np.ndarray, dt_s: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The zero-order-hold step in implicit form E x_{k+1} = F x_k + G u_k + h.

        E = I − A dt/2, F = I + A dt/2, G = B dt, h = c dt. Since A² = 0, E⁻¹ = I + A dt/2 and E⁻¹F, E⁻¹G,
        E⁻¹h are exactly A_d, B_d, c_d of `discrete`; E, F, G are sparser (no A B products), which is
        what a sparse QP wants. Returns E, F (N, nx, nx), G (N, nx, nu) and h (nx,).
        """
        a, b, c = self.continuous(yaw_rad, feet_rel_com_world_m)
        half_dt_a = 0.5 * dt_s * a
        eye = np.eye(self.nx)
        return eye - half_dt_a, eye + half_dt_a, dt_s * b, dt_s * c
