"""`--backend centroidal`: the centroidal model of a CI-MPC reference as a backend of the one runner.

The model has neither joints nor an IMU: its state is the pair (q_{t−1}, q_t) and its input the leg forces u,
so it reads `CentroidalState` and takes `CentroidalInput` (Backend[CentroidalState, CentroidalInput]), and it
is a Simulator (ground truth, wrenches at the CoM). One `advance()` is one step h of the reference,

    q_{t+1} = s(q_{t−1}, q_t, u_t)   (hard contact, quadcal.cimpc.dynamics).

An external force F and torque τ (world) on the body over a step enter the dynamics rows of eq. 3.10
as M (q₁ − q₀)/h² + (F, Rᵀ τ): exactly what the step sees with q₀ ← q₀ − h² M⁻¹ (F, Rᵀ τ) in the body rows.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from quadcal.backends.base import ClosingContext
from quadcal.cimpc.model import BODY_POS, BODY_RPY, FEET, N_FEET
from quadcal.cimpc.reference import Reference
from quadcal.errors import InputError
from quadcal.model.standing import FOOT_RADIUS_M
from quadcal.profile import Profile
from quadcal.robot import GroundTruth, StartPose
from quadcal.rotations import rpy_matrix_and_derivatives, rpy_to_quat_wxyz

CONTACT_FORCE_N = 1.0
CENTROIDAL_TOPIC = "/centroidal"


@dataclass(frozen=True)
class CentroidalState:
    """The model's state at t_s: configurations q_{t−1}, q_t (18 each) and the contact forces of the last step."""

    t_s: float
    q_prev: np.ndarray
    q_now: np.ndarray
    contact_force_world_n: np.ndarray
    TOPIC: ClassVar[str] = CENTROIDAL_TOPIC

    def message(self) -> dict[str, Any]:
        return {"t_s": self.t_s, "q_prev": self.q_prev, "q_now": self.q_now,
                "contact_force_world_n": self.contact_force_world_n.ravel()}


@dataclass(frozen=True)
class CentroidalInput:
    """The leg forces u (N, world) for one step."""

    u_n: np.ndarray

    def message(self) -> dict[str, Any]:
        return {"u_n": self.u_n}


def _euler_rate_matrix(rpy_rad: np.ndarray) -> np.ndarray:
    """E(θ) with ω_body = E θ̇ (Z-Y-X), as in quadcal.cimpc.state."""
    cr, sr, cp, sp = np.cos(rpy_rad[0]), np.sin(rpy_rad[0]), np.cos(rpy_rad[1]), np.sin(rpy_rad[1])
    return np.array([[1.0, 0.0, -sp], [0.0, cr, sr * cp], [0.0, -sr, cr * cp]])


class CentroidalBackend(ClosingContext):
    """The centroidal model of `reference`, simulated at its step h from its first pair (q̄_0, q̄_1).
    `profile` and `start` are the robot's (the model starts where the reference does)."""

    name = "centroidal"
    n_wheels = 0

    def __init__(self, profile: Profile, *, start: StartPose = StartPose(), reference: Reference) -> None:
        del profile, start
        self.dynamics = reference.dynamics()
        self.params = reference.params
        self.control_dt_s = reference.dt_s
        self.q_prev, self.q_now = np.array(reference.q[0], dtype=float), np.array(reference.q[1], dtype=float)
        self.steps = 0
        self.contact_forces_world_n = np.zeros((N_FEET, 3))
        self._wrench = np.zeros(6)
        self._u = np.zeros(3 * N_FEET)

    @property
    def t_s(self) -> float:
        """Model time, steps × h (a sum of h would drift below a run's end)."""
        return self.steps * self.control_dt_s

    def read_state(self) -> CentroidalState:
        return CentroidalState(self.t_s, self.q_prev.copy(), self.q_now.copy(), self.contact_forces_world_n.copy())

    def write_command(self, cmd: CentroidalInput) -> None:
        self._u = np.asarray(cmd.u_n, dtype=float)

    def advance(self) -> None:
        """One step h under u (and the applied wrench); raises SolverFailed if the contact step fails."""
        h = self.control_dt_s
        q0 = self.q_prev.copy()
        if self._wrench.any():
            rot, _ = rpy_matrix_and_derivatives(self.q_now[BODY_RPY])
            q0[BODY_POS] -= h**2 * self._wrench[:3] / self.params.body_mass_kg
            inertia = np.asarray(self.params.body_inertia_kgm2)
            q0[BODY_RPY] -= h**2 * np.linalg.solve(inertia, rot.T @ self._wrench[3:])
        solution = self.dynamics.step(q0, self.q_now, self._u)
        self.q_prev, self.q_now = self.q_now, solution.q2
        self.contact_forces_world_n = solution.foot_contact_forces_world_n
        self.steps += 1

    def truth(self) -> GroundTruth:
        """The model's state in the robot's world (raised by the foot radius); the base is the CoM."""
        q, h = self.q_now, self.control_dt_s
        radius = np.array([0.0, 0.0, FOOT_RADIUS_M])
        rpy_rate = (q[BODY_RPY] - self.q_prev[BODY_RPY]) / h
        com = q[BODY_POS] + radius
        return GroundTruth(
            t_s=self.t_s, base_pos_world_m=com, base_quat_wxyz=rpy_to_quat_wxyz(*q[BODY_RPY]),
            base_lin_vel_world_m_s=(q[BODY_POS] - self.q_prev[BODY_POS]) / h,
            base_ang_vel_base_rad_s=_euler_rate_matrix(q[BODY_RPY]) @ rpy_rate, com_world_m=com,
            foot_contact=np.linalg.norm(self.contact_forces_world_n, axis=1) > CONTACT_FORCE_N,
            non_foot_contact=False, foot_pos_world_m=q[FEET].reshape(N_FEET, 3) + radius)

    def apply_wrench(self, body: str, force_world_n: np.ndarray, torque_world_nm: np.ndarray,
                     point_in_body_m: np.ndarray | None = None) -> None:
        """A wrench on the body (any body name: the model has one) at its CoM, until changed."""
        if point_in_body_m is not None and np.any(point_in_body_m):
            raise InputError("the centroidal model takes wrenches at its CoM only")
        self._wrench = np.concatenate([force_world_n, torque_world_nm]).astype(float)

    def lock_joints(self, q_joint_rad: np.ndarray | None) -> None:
        raise InputError("the centroidal model has no joints to lock")

    def close(self) -> None:
        """Nothing to release."""
