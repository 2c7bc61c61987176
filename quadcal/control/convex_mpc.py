"""Convex MPC of thesis §2.5 (after Di Carlo et al. 2018), with the reaction-wheel (gyrostat) extension.

Sparse QP over z = [x_1 … x_N, u_0 … u_{N-1}] (x, u laid out as in `srb_model`):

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
matrix and new bounds (all of them computed in one compiled kernel, `mpc_kernels.tick_values`), then
warm-starts from the previous solution. The solution is projected onto the friction pyramid and the torque
limit (removing violations within the solver tolerance). A failed or non-finite solve falls back to the
previous plan's next step.

`MpcConfig.solver = "riccati_admm"` solves the same QP (same values, same equilibration) with
`riccati_admm` instead: OSQP's iteration on the stage form, dynamics exact, KKT solves by a Riccati
recursion; a tick it does not solve goes to OSQP, and only if OSQP fails too to the previous plan.
"""

import time
from dataclasses import dataclass, fields, replace

import numpy as np
import osqp
import scipy.sparse as sp

from quadcal.control import mpc_kernels as kernels
from quadcal.control import riccati_admm
from quadcal.control import srb_model as srb
from quadcal.errors import InputError
from quadcal.stop_signals import solve_passing_sigint

_OSQP_SETTINGS = dict(
    verbose=False,
    warm_starting=True,
    polishing=False,
    eps_abs=2e-2,
    eps_rel=1e-2,
    rho=0.07,
    alpha=1.5,  # relaxation; 1.6 (default) needs ~1 iteration more here
    check_termination=1,
    scaling=0,  # equilibrated once by _ScaledQp instead
    max_iter=250,  # about 5 ms; beyond that the tick falls back
)
_ACCEPTED = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
_INTERRUPTED = osqp.SolverStatus.OSQP_SIGINT
_INF = osqp.constant("OSQP_INFTY")  # OSQP's stand-in for an absent bound
SOLVERS = ("osqp", "riccati_admm")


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
    solver: str = "osqp"  # or "riccati_admm" (`riccati_admm`; OSQP then its fallback)

    def __post_init__(self) -> None:
        if self.horizon < 1 or self.dt_s <= 0.0 or self.mass_kg <= 0.0:
            raise InputError("MPC horizon, dt_s and mass_kg must be positive")
        if np.shape(self.inertia_base_kgm2) != (3, 3):
            raise InputError("MPC inertia_base_kgm2 must be 3×3")
        if np.shape(self.q_weights) != (self.nx,):
            raise InputError(f"MPC q_weights needs {self.nx} entries, got {np.size(self.q_weights)}")
        if not 0.0 <= self.fz_min_n <= self.fz_max_n:
            raise InputError("MPC needs 0 <= fz_min_n <= fz_max_n")
        if self.wheel is not None and (np.shape(self.wheel.momentum_max_nms) != (self.n_wheels,)
                                       or self.wheel.torque_max_nm <= 0.0):
            raise InputError("MPC wheels need a positive torque limit and one momentum limit per axis")
        if self.solver not in SOLVERS:
            raise InputError(f"MPC solver must be one of {', '.join(SOLVERS)}, got {self.solver!r}")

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


_Refs = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # x^ref's roll-pitch-yaw, CoM, ω, v (N, 3) each


@dataclass(frozen=True)
class _Plan:
    forces: np.ndarray
    wheel_torque: np.ndarray
    states: np.ndarray

    def shifted(self) -> "_Plan":
        """The plan one step later, holding its last step."""
        parts = (self.forces, self.wheel_torque, self.states)
        return _Plan(*(np.concatenate([a[1:], a[-1:]]) for a in parts))


def _sample_rows(model: srb.SrbModel, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """E, F, G (2, ·, ·) of `SrbModel.trapezoidal` at two random linearization points (feet within ±0.4 m).

    Their union of non-zeros is the structural pattern (an entry zero at both generic points is zero at all),
    and the first point supplies representative magnitudes for the equilibration.
    """
    rng = np.random.default_rng(0)
    yaw, feet = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-0.4, 0.4, (2, srb.N_LEGS, 3))
    e, f, g, _ = model.trapezoidal(yaw, feet, dt_s)
    return e, f, g


class _QpLayout:
    """Index bookkeeping of the sparse QP: variable columns, constraint rows, the CSC pattern of its matrix."""

    def __init__(self, cfg: MpcConfig, e_samples: np.ndarray, f_samples: np.ndarray,
                 g_samples: np.ndarray) -> None:
        n, nx, nu, n_w = cfg.horizon, cfg.nx, cfg.nu, cfg.n_wheels
        self.n_state_vars = n * nx
        self.n_vars = n * (nx + nu)
        k = np.arange(n)[:, None]

        def x_col(step: np.ndarray, j: np.ndarray) -> np.ndarray:
            """Column of x_{step+1}[j]."""
            return step * nx + j

        def u_col(step: np.ndarray, j: np.ndarray) -> np.ndarray:
            """Column of u_step[j]."""
            return self.n_state_vars + step * nu + j

        self.mask_e, self.mask_f, self.mask_g = (np.nonzero(np.any(samples != 0.0, axis=0))
                                                 for samples in (e_samples, f_samples, g_samples))
        rows, cols, vals = [], [], []

        def add(r: np.ndarray, c: np.ndarray, v: np.ndarray) -> None:
            r, c = np.broadcast_arrays(r, c)
            rows.append(r.ravel())
            cols.append(c.ravel())
            vals.append(np.broadcast_to(v, r.shape).ravel())

        # Dynamics rows, nx per step: E_k x_{k+1} − F_k x_k − G_k u_k = h (x_0 terms go to the bounds).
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
        foot_row0 = self.force_row0 + kernels.ROWS_PER_FOOT * (k[:, :, None] * srb.N_LEGS + foot)
        add(foot_row0 + local_row, u_col(k[:, :, None], 3 * foot + local_axis), coef)

        # Wheel torque rows on u_k, then wheel momentum rows on x_{k+1}.
        self.torque_row0 = self.force_row0 + n * srb.N_LEGS * kernels.ROWS_PER_FOOT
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
        self.dynamic_flat_idx = tuple(i * m.shape[1] + j for (i, j), m in  # the same entries, flat per step
                                      zip((self.mask_e, self.mask_f, self.mask_g), (e_samples[0], f_samples[0],
                                                                                    g_samples[0])))
        pattern.data = np.concatenate(vals)[entry_at]
        self.matrix = pattern


def _equilibrate(p_diag: np.ndarray, a: sp.csc_matrix, var_unit: np.ndarray, row_unit: np.ndarray,
                 iterations: int = 10) -> tuple[np.ndarray, np.ndarray, float]:
    """Ruiz equilibration of the KKT matrix [[P, Aᵀ], [A, 0]] in the ∞-norm (P diagonal), from D = var_unit.

    Rows with a finite row_unit keep E = 1/row_unit, so a residual tolerance on them reads in that unit; the
    other rows (NaN) are equilibrated. Returns D (per variable), E (per row) and the cost scale c: the scaled
    QP has P̃ = c D P D, q̃ = c D q, Ã = E A D, l̃ = E l, ũ = E u, and its solution maps back as z = D z̃.
    """
    abs_a = abs(a)
    fixed = np.isfinite(row_unit)
    d, e = np.array(var_unit, float), np.where(fixed, 1.0 / row_unit, 1.0)
    for _ in range(iterations):
        scaled = sp.diags(e) @ abs_a @ sp.diags(d)
        col_norm = np.maximum(d * d * np.abs(p_diag), scaled.max(axis=0).toarray().ravel())
        row_norm = np.where(fixed, 1.0, scaled.max(axis=1).toarray().ravel())
        d /= np.sqrt(np.clip(col_norm, 1e-4, 1e4))
        e /= np.sqrt(np.clip(row_norm, 1e-4, 1e4))
    cost_scale = 1.0 / float(np.clip(np.mean(d * d * np.abs(p_diag)), 1e-4, 1e4))
    return d, e, cost_scale


class _ScaledQp:
    """The QP inside OSQP, equilibrated once here and driven through OSQP's compiled solver object.

    OSQP's own scaling is recomputed at every matrix update, which costs time and leaves the warm start in a
    stale scaling; its Python wrapper's per-call bookkeeping costs about as much as a tick's arithmetic.
    Everything passed in and out is unscaled.
    """

    def __init__(self, p_diag: np.ndarray, a: sp.csc_matrix, dynamic_pos: np.ndarray, l: np.ndarray,
                 u: np.ndarray, var_unit: np.ndarray, row_unit: np.ndarray) -> None:
        """var_unit: typical magnitude of each variable; row_unit: unit of each row's tolerance (NaN: free)."""
        d, e, cost_scale = _equilibrate(p_diag, a, var_unit, row_unit)
        self._col, self._row, self._cost_col = d, e, cost_scale * d
        self.var_scale, self.row_scale, self.cost_scale = d, e, cost_scale
        csc_cols = np.repeat(np.arange(a.shape[1]), np.diff(a.indptr))
        self._dynamic_scale = (e[a.indices] * d[csc_cols])[dynamic_pos]
        self._dynamic_idx = dynamic_pos.astype(np.int32)
        self._osqp = osqp.OSQP()
        self._osqp.setup(sp.diags(cost_scale * d * d * p_diag, format="csc"), np.zeros(a.shape[1]),
                         sp.csc_matrix(sp.diags(e) @ a @ sp.diags(d)), l * e, u * e, **_OSQP_SETTINGS)
        self._solver = self._osqp._solver
        self.reset()

    def reset(self) -> None:
        """Warm-start the next solve from zero."""
        self._x_good, self._y_good = np.zeros(len(self._col)), np.zeros(len(self._row))
        self._solver.warm_start(self._x_good, self._y_good)

    def update(self, q: np.ndarray, l: np.ndarray, u: np.ndarray, dynamic_values: np.ndarray) -> bool:
        """New cost vector, bounds and matrix values at the dynamic positions; False if OSQP rejects them."""
        scaled_values = dynamic_values * self._dynamic_scale
        return (self._solver.update_data_vec(q * self._cost_col, l * self._row, u * self._row) == 0
                and self._solver.update_data_mat(None, None, scaled_values, self._dynamic_idx) == 0)

    def solve(self) -> tuple[str, np.ndarray | None]:
        """Solve from the warm start: (status, z). z is None if the status is not a solve or z is not finite;
        the warm start then goes back to the last accepted solution."""
        status_val, status, x, y = self._run()
        if status_val not in _ACCEPTED or not np.isfinite(x).all():
            self._solver.warm_start(self._x_good, self._y_good)
            return status, None
        self._x_good, self._y_good = x, y
        return status, x * self._col

    def _solve_once(self) -> int:
        self._solver.solve()
        return self._solver.info.status_val

    def _run(self) -> tuple[int, str, np.ndarray, np.ndarray]:
        """One OSQP solve: status value and text, scaled primal and dual solution. A solve OSQP stopped for a
        Ctrl-C is not a failure: the Ctrl-C goes on to Python and the solve is run again."""
        solve_passing_sigint(self._solve_once, _INTERRUPTED.__eq__)
        info, solution = self._solver.info, self._solver.solution
        return info.status_val, info.status, solution.x, solution.y


class ConvexMpc:
    """Convex MPC with one OSQP problem of fixed sparsity, updated in place and warm-started every tick (or the
    structured solver on the same QP, OSQP its fallback).

    build_ms: the QP's values (and, for OSQP, their update and refactorization); solve_ms: the solve (for
    riccati_admm its factorization too).
    """

    failures: int
    osqp_fallbacks: int

    def __init__(self, cfg: MpcConfig, admm_settings: riccati_admm.AdmmSettings = riccati_admm.AdmmSettings()) -> None:
        """admm_settings: the structured solver's (cfg.solver == "riccati_admm")."""
        self.cfg = cfg
        n, nx = cfg.horizon, cfg.nx
        self._roll_axis_components = cfg.wheel_axes[:, 0]  # ρ_x = Σ_j W_jx ρ_j
        self._model = srb.SrbModel(cfg.mass_kg, cfg.inertia_base_kgm2, cfg.wheel_axes)
        self._layout = lay = _QpLayout(cfg, *_sample_rows(self._model, cfg.dt_s))
        self._q_weights = np.asarray(cfg.q_weights, float)
        self._weight_n = -cfg.mass_kg * srb.GRAVITY_WORLD_M_S2[2]
        r_diag = np.r_[np.full(srb.N_FORCES, cfg.r_force), np.full(cfg.n_wheels, cfg.r_wheel_torque)]
        p_diag = np.concatenate([np.tile(self._q_weights, n), np.tile(r_diag, n)])

        self._q = np.zeros(lay.n_vars)
        self._x_ref, self._origin = np.zeros((n, nx)), np.zeros(nx)
        self._dynamic = lay.matrix.data[lay.dynamic_pos].copy()  # this tick's E, −F, −G values (unscaled)
        self._inertia_inv_base = np.linalg.inv(cfg.inertia_base_kgm2)
        self._wheel_axes = np.ascontiguousarray(cfg.wheel_axes, float)
        self._gravity_step = self._model.gravity_term * cfg.dt_s  # h of the dynamics rows
        self._l, self._u = np.zeros(lay.n_rows), np.zeros(lay.n_rows)
        self._l[: n * nx] = self._u[: n * nx] = np.tile(self._gravity_step, n)
        self._force_l = np.array([cfg.fz_min_n, -_INF, 0.0, -_INF, 0.0])
        self._force_u = np.array([cfg.fz_max_n, 0.0, _INF, 0.0, _INF])
        self._torque_max = 0.0 if cfg.wheel is None else float(cfg.wheel.torque_max_nm)
        self._momentum_max = np.zeros(0) if cfg.wheel is None else np.asarray(cfg.wheel.momentum_max_nms, float)
        self._momentum_drain = np.arange(1, n + 1) * cfg.dt_s * self._torque_max  # per step k: (k+1) dt τ_max
        self._l[lay.torque_row0 : lay.momentum_row0] = -self._torque_max
        self._u[lay.torque_row0 : lay.momentum_row0] = self._torque_max
        self._l[lay.momentum_row0 :] = -np.tile(self._momentum_max, n)
        self._u[lay.momentum_row0 :] = np.tile(self._momentum_max, n)
        # Scaling: forces start out in body weights and wheel torques in their limit (from newtons alone the
        # equilibration leaves the forces poorly resolved). The inequality rows keep physical units, so OSQP's
        # tolerance eps means eps × (a foot's share of the weight, the torque limit, the momentum limit).
        weight_n = self._weight_n
        torque_unit = self._torque_max or 1.0
        input_unit = np.r_[np.full(srb.N_FORCES, weight_n), np.full(cfg.n_wheels, torque_unit)]
        var_unit = np.concatenate([np.ones(lay.n_state_vars), np.tile(input_unit, n)])
        row_unit = np.full(lay.n_rows, np.nan)
        row_unit[lay.force_row0 : lay.torque_row0] = weight_n / srb.N_LEGS
        row_unit[lay.torque_row0 : lay.momentum_row0] = torque_unit
        if cfg.wheel is not None:
            row_unit[lay.momentum_row0 :] = np.tile(self._momentum_max, n)
        self._qp = _ScaledQp(p_diag, lay.matrix, lay.dynamic_pos, self._l, self._u, var_unit, row_unit)
        self._structured = None if cfg.solver == "osqp" else self._structured_solver(r_diag, admm_settings)
        self.osqp_fallbacks = 0  # ticks the structured solver failed and OSQP solved instead
        self._warm_up()
        self.reset()

    def _structured_solver(self, r_diag: np.ndarray, settings: riccati_admm.AdmmSettings) -> riccati_admm.RiccatiAdmm:
        """The Riccati ADMM on this QP, with OSQP's equilibration of it (so that eps means the same)."""
        cfg, lay, qp = self.cfg, self._layout, self._qp
        n, nx, n_w = cfg.horizon, cfg.nx, cfg.n_wheels
        d, e = qp.var_scale, qp.row_scale
        return riccati_admm.RiccatiAdmm(
            horizon=n, dt_s=cfg.dt_s, mass_kg=cfg.mass_kg, inertia_base_kgm2=cfg.inertia_base_kgm2,
            wheel_axes_in_base=cfg.wheel_axes, gravity_m_s2=-srb.GRAVITY_WORLD_M_S2[2], q_weights=self._q_weights,
            r_diag=r_diag, mu=cfg.mu, force_lo=np.where(self._force_l <= -_INF, -np.inf, self._force_l),
            force_hi=np.where(self._force_u >= _INF, np.inf, self._force_u), fz_min_n=cfg.fz_min_n,
            fz_max_n=cfg.fz_max_n, torque_max_nm=self._torque_max, momentum_max_nms=self._momentum_max,
            d_x=d[: lay.n_state_vars].reshape(n, nx), d_u=d[lay.n_state_vars :].reshape(n, cfg.nu),
            e_f=e[lay.force_row0 : lay.torque_row0].reshape(n, srb.N_LEGS, kernels.ROWS_PER_FOOT),
            e_t=e[lay.torque_row0 : lay.momentum_row0].reshape(n, n_w), e_m=e[lay.momentum_row0 :].reshape(n, n_w),
            cost_scale=qp.cost_scale, k_phi_rad_per_nms=cfg.k_phi_rad_per_nms, settings=settings)

    def _warm_up(self) -> None:
        """Load the compiled kernels (`quadcal.jit`) and run OSQP once, on a standing robot, so that the first
        control tick costs what every tick costs (a hardware watchdog counts it)."""
        n, zeros = self.cfg.horizon, np.zeros((self.cfg.horizon, 3))
        stance = np.ones((n, srb.N_LEGS), bool)
        feet = np.array([[0.18, -0.13, -0.3], [0.18, 0.13, -0.3], [-0.18, -0.13, -0.3], [-0.18, 0.13, -0.3]])
        standing = MpcInput(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(self.cfg.n_wheels),
                            np.tile(feet, (n, 1, 1)), stance, zeros, zeros, zeros, zeros)
        self.solve(standing)
        if self._structured is not None:  # its fallback too
            x0 = np.zeros(self.cfg.nx)
            self._tick_values(x0, standing.feet_rel_com_world_m, stance, (zeros,) * 4, 0.0)
            self._osqp_result(stance, x0, "warm-up", self._solve_osqp()[1], 0.0, 0.0)
        self._clip_to_cone(np.zeros((n, srb.N_LEGS, 3)), stance)  # the fallback's kernel

    def reset(self) -> None:
        """Forget the previous plan, the warm start and the failure count."""
        self.failures = 0
        self.osqp_fallbacks = 0
        self._plan: _Plan | None = None
        self._qp.reset()
        if self._structured is not None:
            self._structured.reset()

    def solve(self, inp: MpcInput) -> MpcResult:
        """One MPC tick: update the QP values, warm-start, solve; fall back on failure."""
        if self._structured is not None:
            return self._structured_tick(self._structured, inp)
        cfg = self.cfg
        t0 = time.perf_counter()
        x0 = np.concatenate([inp.rpy_rad, inp.com_world_m, inp.ang_vel_world_rad_s, inp.lin_vel_world_m_s,
                             np.reshape(inp.wheel_momentum_nms, cfg.n_wheels)])
        contact = np.asarray(inp.contact_schedule, bool)
        feet = self._feet_over_horizon(inp)
        refs = self._refs(inp)
        if not self._tick_values(x0, feet, contact, refs, self._roll_offset(x0)):
            return self._fallback(contact, x0, "non-finite input", 1e3 * (time.perf_counter() - t0), 0.0)
        accepted = self._qp.update(self._q, self._l, self._u, self._dynamic)
        t1 = time.perf_counter()
        status, z = self._qp.solve() if accepted else ("update rejected", None)
        return self._osqp_result(contact, x0, status, z, 1e3 * (t1 - t0), 1e3 * (time.perf_counter() - t1))

    def _feet_over_horizon(self, inp: MpcInput) -> np.ndarray:
        """The feet (N, 4, 3), float64, contiguous (a (4, 3) input held over the horizon)."""
        feet = np.asarray(inp.feet_rel_com_world_m, float)
        if feet.ndim == 2:
            feet = np.ascontiguousarray(np.broadcast_to(feet, (self.cfg.horizon,) + feet.shape))
        return feet

    @staticmethod
    def _refs(inp: MpcInput) -> _Refs:
        """The horizon's references as float64 arrays."""
        return (np.asarray(inp.ref_rpy_rad, float), np.asarray(inp.ref_com_world_m, float),
                np.asarray(inp.ref_ang_vel_world, float), np.asarray(inp.ref_lin_vel_world, float))

    def _roll_offset(self, x0: np.ndarray) -> float:
        """Eq. 2.19's K_φ ρ_x (0 without wheels)."""
        if self.cfg.wheel is None:
            return 0.0
        return self.cfg.k_phi_rad_per_nms * float(self._roll_axis_components @ x0[srb.N_BASE_STATES :])

    def _tick_values(self, x0: np.ndarray, feet: np.ndarray, contact: np.ndarray, refs: _Refs,
                     roll_offset: float) -> bool:
        """This tick's OSQP values (`kernels.tick_values`); False if an input is not finite."""
        cfg, lay = self.cfg, self._layout
        e_idx, f_idx, g_idx = lay.dynamic_flat_idx
        ref_rpy, ref_com, ref_ang_vel, ref_lin_vel = refs
        return bool(kernels.tick_values(
            x0, feet, contact, ref_rpy, ref_com, ref_ang_vel, ref_lin_vel, roll_offset, cfg.dt_s,
            self._inertia_inv_base, self._wheel_axes, cfg.mass_kg, e_idx, f_idx, g_idx, self._gravity_step,
            self._force_l, self._force_u, lay.force_row0,
            self._momentum_max, self._momentum_drain, lay.momentum_row0, self._q_weights, self._x_ref, self._origin,
            self._dynamic, self._l, self._u, self._q))

    def _osqp_result(self, contact: np.ndarray, x0: np.ndarray, status: str, z: np.ndarray | None, build_ms: float,
                     solve_ms: float) -> MpcResult:
        """The tick's result from OSQP's z (None: the fallback)."""
        if z is None:
            return self._fallback(contact, x0, status, build_ms, solve_ms)
        cfg = self.cfg
        self._solution = z  # [x_1 … x_N (local frame), u_0 … u_{N-1}] before the projection below
        n = cfg.horizon
        plan = _Plan(np.empty((n, srb.N_LEGS, 3)), np.empty((n, cfg.n_wheels)), np.empty((n, cfg.nx)))
        kernels.plan_from_solution(z, contact, cfg.mu, cfg.fz_min_n, cfg.fz_max_n, self._torque_max, self._origin,
                                   plan.forces, plan.wheel_torque, plan.states)
        self._plan = plan
        return _result(plan, contact[0], status, False, build_ms, solve_ms)

    def _structured_tick(self, solver: riccati_admm.RiccatiAdmm, inp: MpcInput) -> MpcResult:
        """The Riccati ADMM's tick (`riccati_admm.structured_tick`, inputs as they come when they are float64
        arrays); a tick it does not solve goes to OSQP."""
        t0 = time.perf_counter()
        cfg = self.cfg
        n = cfg.horizon
        if not all(type(v) is np.ndarray and v.dtype == np.float64 for v in (
                inp.rpy_rad, inp.com_world_m, inp.ang_vel_world_rad_s, inp.lin_vel_world_m_s, inp.wheel_momentum_nms,
                inp.ref_rpy_rad, inp.ref_com_world_m, inp.ref_ang_vel_world, inp.ref_lin_vel_world)):
            inp = MpcInput(*(np.asarray(getattr(inp, f.name), bool if f.name == "contact_schedule" else float)
                             for f in fields(MpcInput)))
        elif inp.contact_schedule.dtype != np.bool_:
            inp = replace(inp, contact_schedule=np.asarray(inp.contact_schedule, bool))
        feet = self._feet_over_horizon(inp)
        plan = _Plan(np.empty((n, srb.N_LEGS, 3)), np.empty((n, cfg.n_wheels)), np.empty((n, cfg.nx)))
        x0, first = np.empty(cfg.nx), np.empty((srb.N_LEGS, 3))
        t1 = time.perf_counter()
        code = solver.tick(inp, feet, x0, plan.forces, plan.wheel_torque, plan.states, first)
        t2 = time.perf_counter()
        contact = inp.contact_schedule
        if code == riccati_admm.SOLVED:
            self._plan = plan
            return MpcResult(first, plan.wheel_torque[0].copy(), "solved", False, 1e3 * (t1 - t0), 1e3 * (t2 - t1),
                             plan.forces, plan.states, plan.wheel_torque)
        if code == riccati_admm.NON_FINITE_INPUT:
            return self._fallback(contact, x0, "non-finite input", 1e3 * (t1 - t0), 1e3 * (t2 - t1))
        self.osqp_fallbacks += 1
        if not self._tick_values(x0, feet, contact, self._refs(inp), self._roll_offset(x0)):
            return self._fallback(contact, x0, "non-finite input", 1e3 * (t1 - t0), 1e3 * (t2 - t1))
        status, z = self._solve_osqp()
        why = f"{status} (osqp after riccati_admm: {riccati_admm.STATUS_TEXT[code]})"
        return self._osqp_result(contact, x0, why, z, 1e3 * (t1 - t0), 1e3 * (time.perf_counter() - t1))

    def _solve_osqp(self) -> tuple[str, np.ndarray | None]:
        """This tick's values into OSQP, then its solve: (status, z or None)."""
        if not self._qp.update(self._q, self._l, self._u, self._dynamic):
            return "update rejected", None
        return self._qp.solve()

    def _clip_to_cone(self, forces_n: np.ndarray, contact: np.ndarray) -> np.ndarray:
        """Forces within the friction pyramid and the normal-force box (0 on swing feet)."""
        out = np.empty_like(forces_n)
        kernels.clip_to_cone(forces_n, contact, self.cfg.mu, self.cfg.fz_min_n, self.cfg.fz_max_n, out)
        return out

    def _fallback(self, contact: np.ndarray, x0: np.ndarray, status: str, build_ms: float,
                  solve_ms: float) -> MpcResult:
        """Previous plan's next step; without one, the body weight shared by the stance feet of each step."""
        self.failures += 1
        if self._plan is None:
            cfg = self.cfg
            n_stance = np.maximum(contact.sum(axis=1, keepdims=True), 1)
            forces = np.zeros((cfg.horizon, srb.N_LEGS, 3))
            forces[:, :, 2] = contact * (self._weight_n / n_stance)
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
