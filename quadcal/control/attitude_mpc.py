"""Mid-air attitude control with the reaction wheels alone: a shrinking-horizon MPC on the gyrostat.

Model (thesis eq. 2.9 with the Coriolis terms dropped as in eq. 2.14; joints locked, free fall, so no
external torque about the CoM). Wheel k spins about unit axis a_k (base frame) with spin inertia J_k;
its relative momentum ρ_k = J_k ω_rel,k and its motor torque τ_k act on the wheel and, reversed, on the body:
    I' ω̇ = −A τ,          A = [a_1 … a_n] (3×n),  I' = I_locked − Σ J_k a_k a_kᵀ
    ρ̇_k = τ_k − J_k a_kᵀ ω̇
    Θ̇ ≈ ω                  (small roll/pitch; Θ = (roll, pitch) error)
so with x = (Θ, ω, ρ) ∈ R^(2+2+n) restricted to the roll/pitch axes, ẋ = A_c x + B_c τ exactly linear;
its zero-order hold over dt is x⁺ = x + dt·ẋ + dt²/2 · (Θ̇ terms), exact because A_c is nilpotent (A_c² Θ-only).

Cost over N steps to the predicted touchdown (dt = T_remaining / N):
    Σ_k w_att ||Θ_k||² + w_tau ||τ_k||²  +  w_T_att ||Θ_N||² + w_T_rate ||ω_N||²
subject to |τ_k| ≤ τ_max and |ρ_k| ≤ h (spin inertia × max speed). Condensed to the inputs U (nN):
one OSQP problem, fixed sparsity; P, q, A's values and bounds are updated in place every tick.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from quadcal.robot import Command, SensorState
from quadcal.rotations import quat_wxyz_to_rpy
from quadcal.stop_signals import solve_passing_sigint

_INTERRUPTED = "interrupted"  # OSQP's status text for a solve it stopped on SIGINT
MIN_TIME_TO_GO_S = 0.02  # the horizon never shrinks below this: past the predicted touchdown, still plan ahead


@dataclass(frozen=True)
class AttitudeMpcConfig:
    inertia_base_kgm2: np.ndarray      # (3, 3) locked-robot inertia about the CoM, base axes
    wheel_axes_in_base: np.ndarray     # (n, 3)
    wheel_spin_inertia_kgm2: np.ndarray  # (n,)
    torque_max_nm: np.ndarray          # (n,)
    momentum_max_nms: np.ndarray       # (n,)
    horizon: int = 20
    w_attitude: float = 1.0
    w_torque: float = 1e-4
    w_terminal_attitude: float = 200.0
    w_terminal_rate: float = 100.0


@dataclass(frozen=True)
class AttitudeMpcResult:
    wheel_torque_nm: np.ndarray
    solve_ms: float
    status: str


def _csc_order(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of a dense mask's entries in CSC storage order (by column, then row)."""
    cols, rows = np.nonzero(mask.T)
    return rows, cols


class AttitudeMpc:
    """Shrinking-horizon wheel-torque MPC for roll and pitch during a fall."""

    def __init__(self, cfg: AttitudeMpcConfig):
        import osqp

        self.cfg = cfg
        n_w, n = len(cfg.wheel_spin_inertia_kgm2), cfg.horizon
        self.n_w, self.nx, self.n_u = n_w, 4 + n_w, n_w * n
        axes = np.asarray(cfg.wheel_axes_in_base, dtype=float).T  # (3, n_w)
        spin = np.asarray(cfg.wheel_spin_inertia_kgm2, dtype=float)
        inertia_free = np.asarray(cfg.inertia_base_kgm2) - (axes * spin) @ axes.T
        g = -np.linalg.solve(inertia_free, axes)  # ω̇ = g τ (3, n_w)
        self._g_rp = g[0:2]
        self._rho_gain = np.eye(n_w) - (spin[:, None] * axes.T) @ g  # ρ̇ = K τ
        lower = np.tril(np.ones((n, n)))
        self._lower = lower
        self._lags = np.tril(np.subtract.outer(np.arange(n), np.arange(n)))  # (k − j) for j ≤ k
        a_mask = np.vstack([np.eye(self.n_u), np.kron(lower, np.ones((n_w, n_w)))]) > 0
        p_mask = np.triu(np.ones((self.n_u, self.n_u))) > 0
        self._a_idx, self._p_idx = _csc_order(a_mask), _csc_order(p_mask)
        n_con = a_mask.shape[0]
        ones_a = sp.csc_matrix((np.ones(len(self._a_idx[0])), self._a_idx), shape=a_mask.shape)
        ones_p = sp.csc_matrix((np.ones(len(self._p_idx[0])), self._p_idx), shape=p_mask.shape)
        self._solver = osqp.OSQP()
        self._solver.setup(P=ones_p + sp.eye(self.n_u, format="csc") * n, q=np.zeros(self.n_u), A=ones_a,
                           l=-np.ones(n_con), u=np.ones(n_con), verbose=False, warm_starting=True,
                           polishing=False, eps_abs=1e-6, eps_rel=1e-6, max_iter=4000)
        self.failures = 0

    def _prediction(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Stacked x_k = Φ_k x_0 + Γ_k U for k = 1..N: Φ (N·nx, nx), Γ (N·nx, n_u).

        A_d = I + dt·E with E mapping ω into Θ̇ (E² = 0), so A_d^m = I + m·dt·E and
        Γ_(k,j) = A_d^(k−j) B_d = B_d + (k−j)·dt·E B_d for j ≤ k.
        """
        n_w, n, nx = self.n_w, self.cfg.horizon, self.nx
        e = np.zeros((nx, nx))
        e[0:2, 2:4] = np.eye(2)
        b_d = np.zeros((nx, n_w))
        b_d[0:2] = 0.5 * dt * dt * self._g_rp
        b_d[2:4] = dt * self._g_rp
        b_d[4:] = dt * self._rho_gain
        phi = np.vstack([np.eye(nx) + (k + 1) * dt * e for k in range(n)])
        gamma = np.kron(self._lower, b_d) + np.kron(self._lags * dt, e @ b_d)
        return phi, gamma

    def solve(self, attitude_error_rad: np.ndarray, rate_rad_s: np.ndarray, wheel_momentum_nms: np.ndarray,
              time_to_go_s: float) -> AttitudeMpcResult:
        """Wheel torques now for roll/pitch error Θ (2,), body rates ω (2,), wheel momenta ρ (n_w,).

        A failed or non-finite solve returns zero torque (status says why) and counts in `failures`.
        """
        cfg, n, nx, n_w = self.cfg, self.cfg.horizon, self.nx, self.n_w
        t0 = time.perf_counter()
        dt = max(time_to_go_s, 1e-3) / n
        x0 = np.concatenate([attitude_error_rad, rate_rad_s, wheel_momentum_nms])
        phi, gamma = self._prediction(dt)
        weights = np.zeros((n, nx))
        weights[:, 0:2] = cfg.w_attitude
        weights[-1, 0:2] += cfg.w_terminal_attitude
        weights[-1, 2:4] += cfg.w_terminal_rate
        w = weights.ravel()
        free = phi @ x0
        hess = gamma.T @ (w[:, None] * gamma) + cfg.w_torque * np.eye(self.n_u)
        rho_rows = (np.arange(n)[:, None] * nx + 4 + np.arange(n_w)).ravel()
        a_dense = np.vstack([np.eye(self.n_u), gamma[rho_rows]])
        tau = np.tile(cfg.torque_max_nm, n)
        h = np.tile(cfg.momentum_max_nms, n)
        self._solver.update(Px=hess[self._p_idx], q=gamma.T @ (w * free), Ax=a_dense[self._a_idx],
                            l=np.concatenate([-tau, -h - free[rho_rows]]),
                            u=np.concatenate([tau, h - free[rho_rows]]))
        res = solve_passing_sigint(lambda: self._solver.solve(raise_error=False),  # a Ctrl-C OSQP took: passed on
                                   lambda r: str(r.info.status) == _INTERRUPTED)
        status = str(res.info.status)
        u = res.x
        elapsed_ms = (time.perf_counter() - t0) * 1e3
        if u is None or not np.all(np.isfinite(u)) or not status.startswith("solved"):
            self.failures += 1
            return AttitudeMpcResult(np.zeros(n_w), elapsed_ms, status)
        return AttitudeMpcResult(np.clip(u[:n_w], -cfg.torque_max_nm, cfg.torque_max_nm), elapsed_ms, status)


class AttitudeController:
    """A Controller (quadcal.control.controller) for the fall: the joints held by a fixed command, the wheels
    by the MPC over the time left to the predicted touchdown. `reset` marks the release (free fall detected);
    the touchdown is predicted `fall_time_s` after it. The error is roll and pitch from level (IMU)."""

    def __init__(self, mpc: AttitudeMpc, hold: Command, fall_time_s: float):
        self.mpc = mpc
        self.hold = hold
        self.fall_time_s = fall_time_s
        self.spin_kgm2 = np.asarray(mpc.cfg.wheel_spin_inertia_kgm2, dtype=float)
        self.t_release_s = 0.0

    def reset(self, state: SensorState) -> None:
        self.t_release_s = state.t_s

    def compute(self, state: SensorState, t_s: float) -> tuple[Command, AttitudeMpcResult]:
        rpy = quat_wxyz_to_rpy(state.imu_quat_wxyz)
        time_to_go_s = self.fall_time_s - (t_s - self.t_release_s)
        res = self.mpc.solve(rpy[0:2], state.imu_gyro_rad_s[0:2], self.spin_kgm2 * state.wheel_speed_rad_s,
                             max(time_to_go_s, MIN_TIME_TO_GO_S))
        h = self.hold
        cmd = Command(h.tau_joint_nm.copy(), h.q_des_rad, h.dq_des_rad_s, h.kp_nm_per_rad, h.kd_nm_s_per_rad,
                      res.wheel_torque_nm)
        return cmd, res
