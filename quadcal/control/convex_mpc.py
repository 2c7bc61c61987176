"""Convex MPC of thesis §2.5 (after Di Carlo et al. 2018), with the reaction-wheel (gyrostat) extension.

Sparse QP over z = [x_1 … x_N, û_0 … û_{N-1}] (x, u laid out as in `srb_model`, û = u / u_unit with forces in
body weights and wheel torques in units of their limit, which keeps OSQP's tolerances physically even):

    min  Σ_k ½ (x_{k+1} − x^ref_{k+1})ᵀ Q (x_{k+1} − x^ref_{k+1}) + ½ u_kᵀ R u_k              (2.17a)
    s.t. E_k x_{k+1} − F_k x_k − G_k u_k = h  (exact zero-order hold, `SrbModel.trapezoidal`)  (2.17b)
         f_z ∈ [f_min, f_max],  |f_x|, |f_y| ≤ μ f_z     on stance feet                     (2.8, 2.17c)
         f = 0                                             on swing feet, by bounds only      (2.17d)
         |τ_w| ≤ τ_max,  |ρ_{k+1}| ≤ ρ_max                 with wheels

Step k is linearized at the reference yaw of x_k (the measured yaw for k = 0) and the feet of step k.
Q = diag(q_weights) includes the wheel-momentum regularisation (ρ^ref = 0). Eq. 2.19: the roll reference is
raised by K_φ ρ_x, ρ_x the wheel momentum about the base x axis. Wheel sign convention: see `srb_model`
(τ_w acts on the wheels, the body gets −Wᵀ τ_w, W the wheel axes).

The QP is posed in local coordinates: Θ and r relative to the measured yaw and horizontal CoM position (the
dynamics are invariant to both offsets), so its numbers do not grow as the robot walks away from the origin.
The OSQP problem is set up once; each tick writes new values into the fixed CSC pattern of the constraint
matrix and new bounds, then warm-starts. The solution is projected onto the friction pyramid and the torque
limit (removing violations within the solver tolerance). A failed or non-finite solve falls back to the previous
plan's next step.
"""

import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from quadcal.control import srb_model as srb
from quadcal.errors import InputError

_OSQP_SETTINGS = dict(
    verbose=False,
    warm_starting=True,
    polishing=False,
    eps_abs=5e-3,
    eps_rel=5e-3,
    rho=0.1,
    check_termination=1,
    scaling=1,
    max_iter=4000,
)
_ACCEPTED = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
_INF = osqp.constant("OSQP_INFTY")  # OSQP's stand-in for an absent bound
_ROWS_PER_FOOT = 5  # f_z box, f_x ∓ μ f_z, f_y ∓ μ f_z


@dataclass(frozen=True)
class WheelModel:
    """Reaction wheels: spin axes (n_w, 3) in the base frame, torque limit and per-wheel momentum limit."""

    axes_in_base: np.ndarray
    torque_max_nm: float
    momentum_max_nms: np.ndarray  # spin inertia × max speed


@dataclass(frozen=True, kw_only=True)
class MpcConfig:
    """Horizon, model and weights. q_weights: diag Q on [Θ, r, ω, v] (+ ρ per wheel), length 12 + n_w."""

    horizon: int = 20
    dt_s: float = 0.025
    mass_kg: float
    inertia_base_kgm2: np.ndarray  # composite inertia about the CoM, base frame
    mu: float = 0.6
    fz_min_n: float = 0.0
    fz_max_n: float = 200.0
    q_weights: np.ndarray
    r_force: float
    r_wheel_torque: float
    wheel: WheelModel | None = None
    k_phi_rad_per_nms: float = 0.0  # eq. 2.19 gain

    def __post_init__(self) -> None:
        if self.horizon < 1 or self.dt_s <= 0.0 or self.mass_kg <= 0.0:
            raise InputError("MPC horizon, dt_s and mass_kg must be positive")
        if np.shape(self.inertia_base_kgm2) != (3, 3):
            raise InputError("MPC inertia_base_kgm2 must be 3×3")
        if np.shape(self.q_weights) != (self.nx,):
            raise InputError(f"MPC q_weights needs {self.nx} entries, got {np.size(self.q_weights)}")
        if not 0.0 <= self.fz_min_n <= self.fz_max_n:
            raise InputError("MPC needs 0 <= fz_min_n <= fz_max_n")

    @property
    def wheel_axes(self) -> np.ndarray:
        """(n_w, 3) spin axes in the base frame; (0, 3) without wheels."""
        return np.zeros((0, 3)) if self.wheel is None else np.asarray(self.wheel.axes_in_base, float)

    @property
    def n_wheels(self) -> int:
        return len(self.wheel_axes)

    @property
    def nx(self) -> int:
        return srb.N_BASE_STATES + self.n_wheels

    @property
    def nu(self) -> int:
        return srb.N_FORCES + self.n_wheels


@dataclass(frozen=True)
class MpcInput:
    """Measured state and horizon references (N = horizon; legs FR, FL, RR, RL; world frame)."""

    rpy_rad: np.ndarray
    com_world_m: np.ndarray
    ang_vel_world_rad_s: np.ndarray
    lin_vel_world_m_s: np.ndarray
    wheel_momentum_nms: np.ndarray  # (n_w,), along each wheel's axis
    feet_rel_com_world_m: np.ndarray  # (4, 3) held over the horizon, or (N, 4, 3)
    contact_schedule: np.ndarray  # (N, 4) bool
    ref_rpy_rad: np.ndarray  # (N, 3), reference for x_1 … x_N
    ref_com_world_m: np.ndarray
    ref_ang_vel_world: np.ndarray
    ref_lin_vel_world: np.ndarray


@dataclass(frozen=True)
class MpcResult:
    """First-step command and the plan behind it. wheel_torque_nm acts on the wheels (body gets −Wᵀ τ)."""

    forces_world_n: np.ndarray  # (4, 3), zero on swing feet
    wheel_torque_nm: np.ndarray  # (n_w,)
    status: str
    used_fallback: bool
    build_ms: float
    solve_ms: float
    plan_forces: np.ndarray  # (N, 4, 3)
    plan_states: np.ndarray  # (N, nx), x_1 … x_N
    plan_wheel_torque: np.ndarray  # (N, n_w)


@dataclass(frozen=True)
class _Plan:
    forces: np.ndarray
    wheel_torque: np.ndarray
    states: np.ndarray

    def shifted(self) -> "_Plan":
        """The plan one step later, holding its last step."""
        return _Plan(*(np.concatenate([a[1:], a[-1:]]) for a in (self.forces, self.wheel_torque, self.states)))


def _sample_rows(model: srb.SrbModel, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """E, F, G (2, ·, ·) of `SrbModel.trapezoidal` at two random linearization points (feet within ±0.4 m).

    Their union of non-zeros is the structural pattern (an entry zero at both generic points is zero at all),
    and the first point supplies representative magnitudes for OSQP's setup-time scaling.
    """
    rng = np.random.default_rng(0)
    yaw, feet = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-0.4, 0.4, (2, srb.N_LEGS, 3))
    e, f, g, _ = model.trapezoidal(yaw, feet, dt_s)
    return e, f, g


class _QpLayout:
    """Index bookkeeping of the sparse QP: variable columns, constraint rows and the CSC pattern of its matrix."""

    def __init__(self, cfg: MpcConfig, e_samples: np.ndarray, f_samples: np.ndarray, g_samples: np.ndarray) -> None:
        n, nx, nu, n_w = cfg.horizon, cfg.nx, cfg.nu, cfg.n_wheels
        self.n_state_vars = n * nx
        self.n_vars = n * (nx + nu)
        k = np.arange(n)[:, None]

        def x_col(step: np.ndarray, j: np.ndarray) -> np.ndarray:
            """Column of x_{step+1}[j]."""
            return step * nx + j

        def u_col(step: np.ndarray, j: np.ndarray) -> np.ndarray:
            """Column of û_step[j]."""
            return self.n_state_vars + step * nu + j

        self.mask_e, self.mask_f, self.mask_g = (np.nonzero(np.any(m != 0.0, axis=0)) for m in (e_samples, f_samples, g_samples))
        rows, cols, vals = [], [], []

        def add(r: np.ndarray, c: np.ndarray, v: np.ndarray) -> None:
            r, c = np.broadcast_arrays(r, c)
            rows.append(r.ravel())
            cols.append(c.ravel())
            vals.append(np.broadcast_to(v, r.shape).ravel())

        # Dynamics rows, nx per step: E_k x_{k+1} − F_k x_k − G_k û_k = h (x_0 terms go to the bounds).
        (ei, ej), (fi, fj), (gi, gj) = self.mask_e, self.mask_f, self.mask_g
        add(k * nx + ei, x_col(k, ej), e_samples[0][ei, ej])
        add(k[1:] * nx + fi, x_col(k[1:] - 1, fj), -f_samples[0][fi, fj])
        add(k * nx + gi, u_col(k, gj), -g_samples[0][gi, gj])
        n_dynamic = n * len(ei) + (n - 1) * len(fi) + n * len(gi)

        # Normal-force box and friction pyramid, 5 rows per foot and step: f_z, f_x ∓ μ f_z, f_y ∓ μ f_z.
        self.force_row0 = n * nx
        foot = np.arange(srb.N_LEGS)[None, :, None]
        local_row = np.array([0, 1, 1, 2, 2, 3, 3, 4, 4])
        local_axis = np.array([2, 0, 2, 0, 2, 1, 2, 1, 2])
        coef = np.array([1.0, 1.0, -cfg.mu, 1.0, cfg.mu, 1.0, -cfg.mu, 1.0, cfg.mu])
        foot_row0 = self.force_row0 + _ROWS_PER_FOOT * (k[:, :, None] * srb.N_LEGS + foot)
        add(foot_row0 + local_row, u_col(k[:, :, None], 3 * foot + local_axis), coef)

        # Wheel torque rows on û_k, then wheel momentum rows on x_{k+1}.
        self.torque_row0 = self.force_row0 + n * srb.N_LEGS * _ROWS_PER_FOOT
        self.momentum_row0 = self.torque_row0 + n * n_w
        self.n_rows = self.momentum_row0 + n * n_w
        wheel = np.arange(n_w)
        add(self.torque_row0 + k * n_w + wheel, u_col(k, srb.N_FORCES + wheel), np.ones(1))
        add(self.momentum_row0 + k * n_w + wheel, x_col(k, srb.N_BASE_STATES + wheel), np.ones(1))

        # CSC pattern; entry ids as data tell where each entry landed.
        rows_all, cols_all = np.concatenate(rows), np.concatenate(cols)
        ids = np.arange(len(rows_all))
        pattern = sp.csc_matrix((ids + 1.0, (rows_all, cols_all)), shape=(self.n_rows, self.n_vars))
        pattern.sort_indices()
        if pattern.nnz != len(rows_all):
            raise AssertionError("QP pattern has duplicate entries")
        entry_at = pattern.data.astype(np.intp) - 1
        csc_pos = np.empty_like(ids)
        csc_pos[entry_at] = np.arange(pattern.nnz)
        self.dynamic_pos = csc_pos[:n_dynamic]  # CSC positions of the E, −F, −G values, in that order
        pattern.data = np.concatenate(vals)[entry_at]
        self.matrix = pattern


class ConvexMpc:
    """Convex MPC with one OSQP problem of fixed sparsity, updated in place and warm-started every tick."""

    failures: int

    def __init__(self, cfg: MpcConfig) -> None:
        self.cfg = cfg
        n, nx = cfg.horizon, cfg.nx
        self._model = srb.SrbModel(cfg.mass_kg, cfg.inertia_base_kgm2, cfg.wheel_axes)
        weight_n = -cfg.mass_kg * srb.GRAVITY_WORLD_M_S2[2]
        torque_unit = 1.0 if cfg.wheel is None else cfg.wheel.torque_max_nm
        self._u_unit = np.r_[np.full(srb.N_FORCES, weight_n), np.full(cfg.n_wheels, torque_unit)]
        e, f, g = _sample_rows(self._model, cfg.dt_s)
        self._layout = lay = _QpLayout(cfg, e, f, g * self._u_unit)
        self._q_weights = np.asarray(cfg.q_weights, float)
        r_diag = np.r_[np.full(srb.N_FORCES, cfg.r_force), np.full(cfg.n_wheels, cfg.r_wheel_torque)]
        p_diag = np.concatenate([np.tile(self._q_weights, n), np.tile(r_diag * self._u_unit**2, n)])

        self._ax = lay.matrix.data.copy()
        self._q = np.zeros(lay.n_vars)
        self._zero_momenta = np.zeros((n, cfg.n_wheels))
        self._l, self._u = np.zeros(lay.n_rows), np.zeros(lay.n_rows)
        self._l[:n * nx] = self._u[:n * nx] = np.tile(self._model.gravity_term * cfg.dt_s, n)
        self._force_l = np.array([cfg.fz_min_n / weight_n, -_INF, 0.0, -_INF, 0.0])
        self._force_u = np.array([cfg.fz_max_n / weight_n, 0.0, _INF, 0.0, _INF])
        if cfg.wheel is not None:
            self._l[lay.torque_row0 : lay.momentum_row0] = -1.0
            self._u[lay.torque_row0 : lay.momentum_row0] = 1.0
            self._momentum_max = np.asarray(cfg.wheel.momentum_max_nms, float)
            self._momentum_drain = np.arange(1, n + 1)[:, None] * cfg.dt_s * cfg.wheel.torque_max_nm
        self._qp = osqp.OSQP()
        self._qp.setup(sp.diags(p_diag, format="csc"), self._q, lay.matrix, self._l, self._u, **_OSQP_SETTINGS)
        self.reset()

    def reset(self) -> None:
        """Forget the previous plan, the warm start and the failure count."""
        self.failures = 0
        self._plan: _Plan | None = None
        self._z_good = np.zeros(self._layout.n_vars)
        self._y_good = np.zeros(self._layout.n_rows)
        self._qp.warm_start(x=self._z_good, y=self._y_good)

    def solve(self, inp: MpcInput) -> MpcResult:
        """One MPC tick: update the QP values, warm-start, solve; fall back on failure."""
        cfg, lay = self.cfg, self._layout
        n, nx, nu = cfg.horizon, cfg.nx, cfg.nu
        t0 = time.perf_counter()
        x0 = np.concatenate([inp.rpy_rad, inp.com_world_m, inp.ang_vel_world_rad_s, inp.lin_vel_world_m_s,
                             np.reshape(inp.wheel_momentum_nms, cfg.n_wheels)])
        contact = np.asarray(inp.contact_schedule, bool)
        feet = np.asarray(inp.feet_rel_com_world_m, float)
        x_ref = self._reference(inp, x0)
        if not np.isfinite(x0.sum() + feet.sum() + x_ref.sum()):  # a NaN or ±inf anywhere makes the sum non-finite
            return self._fallback(contact, x0, "non-finite input", 1e3 * (time.perf_counter() - t0), 0.0)
        origin = np.zeros(nx)  # of the local frame: measured yaw and horizontal CoM position
        origin[2:5] = x0[2:5]
        yaw = np.empty(n)  # linearization yaw of step k: that of x_k
        yaw[0], yaw[1:] = x0[2], x_ref[:-1, 2]

        e, f, g, _ = self._model.trapezoidal(yaw, feet, cfg.dt_s)
        g *= self._u_unit
        (ei, ej), (fi, fj), (gi, gj) = lay.mask_e, lay.mask_f, lay.mask_g
        self._ax[lay.dynamic_pos] = np.concatenate([e[:, ei, ej].ravel(), -f[1:, fi, fj].ravel(), -g[:, gi, gj].ravel()])
        self._l[:nx] = self._u[:nx] = self._model.gravity_term * cfg.dt_s + f[0] @ (x0 - origin)
        stance = contact[:, :, None]
        self._l[lay.force_row0 : lay.torque_row0] = np.where(stance, self._force_l, 0.0).ravel()
        self._u[lay.force_row0 : lay.torque_row0] = np.where(stance, self._force_u, 0.0).ravel()
        if cfg.wheel is not None:
            bound = np.maximum(self._momentum_max, np.abs(x0[srb.N_BASE_STATES :]) - self._momentum_drain).ravel()
            self._l[lay.momentum_row0 :], self._u[lay.momentum_row0 :] = -bound, bound
        self._q[: lay.n_state_vars] = ((origin - x_ref) * self._q_weights).ravel()
        self._qp.update(q=self._q, l=self._l, u=self._u, Ax=self._ax)
        t1 = time.perf_counter()
        res = self._qp.solve(raise_error=False)
        t2 = time.perf_counter()
        build_ms, solve_ms = 1e3 * (t1 - t0), 1e3 * (t2 - t1)

        z = res.x
        if res.info.status_val not in _ACCEPTED or not np.isfinite(z).all():
            self._qp.warm_start(x=self._z_good, y=self._y_good)
            return self._fallback(contact, x0, res.info.status, build_ms, solve_ms)
        self._z_good, self._y_good = z.copy(), res.y.copy()
        inputs = z[lay.n_state_vars :].reshape(n, nu)
        forces = self._clip_to_cone(inputs[:, : srb.N_FORCES].reshape(n, srb.N_LEGS, 3) * self._u_unit[0], contact)
        wheel_torque = np.minimum(np.maximum(inputs[:, srb.N_FORCES :], -1.0), 1.0) * self._u_unit[srb.N_FORCES :]
        self._plan = _Plan(forces, wheel_torque, z[: lay.n_state_vars].reshape(n, nx) + origin)
        return _result(self._plan, contact[0], res.info.status, False, build_ms, solve_ms)

    def _reference(self, inp: MpcInput, x0: np.ndarray) -> np.ndarray:
        """(N, nx) reference for x_1 … x_N: yaw unwrapped next to ψ_0, roll raised by K_φ ρ_x (eq. 2.19), ρ^ref = 0."""
        x_ref = np.concatenate([inp.ref_rpy_rad, inp.ref_com_world_m, inp.ref_ang_vel_world, inp.ref_lin_vel_world,
                                self._zero_momenta], axis=1)
        x_ref[:, 2] = x0[2] + (x_ref[:, 2] - x0[2] + np.pi) % (2 * np.pi) - np.pi
        if self.cfg.wheel is not None:
            x_ref[:, 0] += self.cfg.k_phi_rad_per_nms * (self.cfg.wheel_axes[:, 0] @ x0[srb.N_BASE_STATES :])
        return x_ref

    def _clip_to_cone(self, forces_n: np.ndarray, contact: np.ndarray) -> np.ndarray:
        """Remove the solver-tolerance violations: f_z into [f_min, f_max] (0 in swing), |f_x|, |f_y| ≤ μ f_z."""
        fz = np.minimum(np.maximum(forces_n[..., 2:], self.cfg.fz_min_n), self.cfg.fz_max_n) * contact[..., None]
        limit = self.cfg.mu * fz
        return np.concatenate([np.minimum(np.maximum(forces_n[..., :2], -limit), limit), fz], axis=-1)

    def _fallback(self, contact: np.ndarray, x0: np.ndarray, status: str, build_ms: float, solve_ms: float) -> MpcResult:
        """Previous plan's next step; without one, the body weight shared by the stance feet of each step."""
        self.failures += 1
        if self._plan is None:
            cfg = self.cfg
            n_stance = np.maximum(contact.sum(axis=1, keepdims=True), 1)
            forces = np.zeros((cfg.horizon, srb.N_LEGS, 3))
            forces[:, :, 2] = contact * (-cfg.mass_kg * srb.GRAVITY_WORLD_M_S2[2] / n_stance)
            x_hold = np.where(np.isfinite(x0), x0, 0.0)
            self._plan = _Plan(self._clip_to_cone(forces, contact), np.zeros((cfg.horizon, cfg.n_wheels)),
                               np.tile(x_hold, (cfg.horizon, 1)))
        else:
            self._plan = self._plan.shifted()
        return _result(self._plan, contact[0], f"fallback: {status}", True, build_ms, solve_ms)


def _result(plan: _Plan, stance_now: np.ndarray, status: str, used_fallback: bool, build_ms: float,
            solve_ms: float) -> MpcResult:
    """Result of a tick commanding the plan's first step, with zero force on the feet now in swing."""
    return MpcResult(
        forces_world_n=plan.forces[0] * stance_now[:, None],
        wheel_torque_nm=plan.wheel_torque[0].copy(),
        status=status,
        used_fallback=used_fallback,
        build_ms=build_ms,
        solve_ms=solve_ms,
        plan_forces=plan.forces,
        plan_states=plan.states,
        plan_wheel_torque=plan.wheel_torque,
    )
