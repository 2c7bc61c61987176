"""Structured MPC solver: its stage model against the numpy ZOH model, its Riccati recursion against a dense KKT
solve, its ADMM against OSQP at tight tolerance, infeasibility detection, and the OSQP fallback."""

from dataclasses import replace

import numpy as np
import pytest

from quadcal.control import convex_mpc
from quadcal.control import riccati_admm as ra
from quadcal.control import srb_model as srb
from quadcal.control.convex_mpc import ConvexMpc, MpcConfig, MpcInput, WheelModel

N = 20
DT_S = 0.025
FEET_REL_COM_M = np.array([[0.18, -0.13, -0.28], [0.18, 0.13, -0.28], [-0.18, -0.13, -0.28], [-0.18, 0.13, -0.28]])
TROT = np.array([[True, False, False, True] if (k // 6) % 2 == 0 else [False, True, True, False] for k in range(N)])


def make_config(wheels: bool = True, **overrides) -> MpcConfig:
    """An A1-sized MPC (the weights of test_convex_mpc), two wheels (roll, pitch) or none."""
    wheel = WheelModel(axes_in_base=np.eye(3)[:2], torque_max_nm=5.0, momentum_max_nms=np.array([0.75, 2.1]))
    q = [10.0, 10.0, 2.0, 1.0, 1.0, 50.0, 0.2, 0.2, 0.5, 2.0, 2.0, 1.0] + ([0.5, 0.5] if wheels else [])
    cfg = MpcConfig(mass_kg=18.3, inertia_base_kgm2=np.diag([0.116, 0.349, 0.399]), q_weights=np.array(q),
                    r_force=1e-5, r_wheel_torque=1e-3, wheel=wheel if wheels else None)
    return replace(cfg, **overrides)


def make_input(n_wheels: int = 2, contact: np.ndarray = TROT, **overrides) -> MpcInput:
    """Trotting at 0.3 m/s and turning at 0.2 rad/s, away from the origin."""
    yaw0, steps = 0.4, DT_S * np.arange(1, N + 1)
    inp = MpcInput(
        rpy_rad=np.array([0.02, -0.01, yaw0]), com_world_m=np.array([1.5, -0.7, 0.27]),
        ang_vel_world_rad_s=np.array([0.1, -0.05, 0.2]), lin_vel_world_m_s=np.array([0.3, 0.0, 0.0]),
        wheel_momentum_nms=np.full(n_wheels, 0.1), feet_rel_com_world_m=FEET_REL_COM_M, contact_schedule=contact,
        ref_rpy_rad=np.column_stack([np.zeros(N), np.zeros(N), yaw0 + 0.2 * steps]),
        ref_com_world_m=np.column_stack([1.5 + 0.3 * steps, np.full(N, -0.7), np.full(N, 0.28)]),
        ref_ang_vel_world=np.tile([0.0, 0.0, 0.2], (N, 1)), ref_lin_vel_world=np.tile([0.3, 0.0, 0.0], (N, 1)))
    return replace(inp, **overrides)

TIGHT = ra.AdmmSettings(eps_abs=1e-9, eps_rel=1e-9, max_iter=50000)


def _a_matrices(a_off: np.ndarray, nx: int, scale: float = 1.0) -> np.ndarray:
    """I + scale N_k, dense, from the off-diagonal values."""
    a = np.repeat(np.eye(nx)[None], len(a_off), axis=0)
    a[:, ra.A_OFF_ROWS, ra.A_OFF_COLS] += scale * a_off
    return a


@pytest.mark.parametrize("n_wheels", [0, 2, 3])
def test_stage_dynamics_are_the_numpy_zoh_model(n_wheels):
    """A_k = I + N_k, the compact B_k columns (stance feet's forces in leg order, then the wheel torques) and
    c_k (c_0 with A_0 x_0) equal `SrbModel.discrete` at random yaw, feet, wheel axes and gait."""
    rng = np.random.default_rng(11)
    axes = rng.normal(size=(n_wheels, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    inertia = np.diag([0.11, 0.35, 0.4]) + 0.01 * np.ones((3, 3))
    model = srb.SrbModel(17.0, inertia, axes)
    nx = model.nx
    yaw, feet, x0 = rng.uniform(-np.pi, np.pi, N), rng.uniform(-0.4, 0.4, (N, 4, 3)), rng.normal(size=nx)
    contact = rng.uniform(size=(N, 4)) < 0.6
    contact[0] = True
    work = ra.Workspace.zeros(N, n_wheels)
    bt, bt_t, c = work.b[ra.B_BT], work.t[ra.T_BT], work.x[ra.X_C]
    ra.stage_model(yaw, feet, contact, 0.025, np.linalg.inv(inertia), axes.reshape(n_wheels, 3), 17.0, 9.81, x0,
                   work.a_off, bt, bt_t, c, work.ints)
    idx, n_in, legs, n_legs = work.index_views()
    ad, bd, cd = model.discrete(yaw, feet, 0.025)
    np.testing.assert_allclose(_a_matrices(work.a_off, nx), ad, rtol=0, atol=1e-15)
    for k in range(N):
        stance = np.flatnonzero(contact[k])
        np.testing.assert_array_equal(legs[k, :n_legs[k]], stance)
        expected_idx = np.r_[(3 * stance[:, None] + np.arange(3)).ravel(), 12 + np.arange(n_wheels)]
        np.testing.assert_array_equal(idx[k, :n_in[k]], expected_idx)
        np.testing.assert_allclose(bt[k, :n_in[k], :nx], bd[k][:, expected_idx].T, rtol=1e-12, atol=1e-16)
        assert not bt[k, n_in[k]:].any() and not bt[k, :, nx:].any()
        np.testing.assert_array_equal(bt_t[k], bt[k].T)
    expected_c = cd.copy()
    expected_c[0] += ad[0] @ x0
    np.testing.assert_allclose(c[:, :nx], expected_c, rtol=1e-12, atol=1e-15)
    assert not c[:, nx:].any()


@pytest.mark.parametrize("width", ra.INPUT_WIDTHS)
def test_riccati_recursion_equals_a_dense_kkt_solve(width):
    """Random stage LQR (time-varying A = I + N, dense random input columns of B, dense PD input weights, 0 to
    `width` inputs per step), each compiled input width: X, U and the costates ν (ν = −λ of the dense KKT
    [[H, Dᵀ], [D, 0]] with D w = c) agree; nothing is written past the width."""
    rng = np.random.default_rng(4)
    n, nx = 7, 14
    a_off = rng.normal(0.0, 0.2, (n, 8))
    n_in = np.array([5, 14, 0, 8, 16, 3, 11], dtype=np.intp)  # a step without inputs (flight, no wheels)
    n_in = np.minimum(n_in, width)
    n_in[1] = width  # a step using the whole width
    bt = np.zeros((n, ra.MU, ra.NXP))
    for k in range(n):
        bt[k, :n_in[k], :nx] = rng.normal(0.0, 0.2, (n_in[k], nx))
    bt_t = np.ascontiguousarray(np.swapaxes(bt, 1, 2))
    c = np.zeros((n, ra.NXP))
    c[:, :nx] = rng.normal(size=(n, nx))
    q_diag = np.zeros((n, ra.NXP))
    q_diag[:, :nx] = rng.uniform(0.1, 3.0, (n, nx))
    m = rng.normal(size=(n, ra.MU, ra.MU))
    r_mat = m @ np.swapaxes(m, 1, 2) + 0.1 * np.eye(ra.MU)
    chol, gain = np.zeros((n, ra.MU, ra.MU)), np.zeros((n, ra.MU, ra.NXP))
    gain_t, pc = np.zeros((n, ra.NXP, ra.MU)), np.zeros((n, ra.NXP))
    factorize, riccati_solve = ra.RICCATI_KERNELS[width]
    assert factorize(a_off, bt, bt_t, n_in, c, q_diag, r_mat, chol, gain, gain_t, pc)
    q_lin, r_lin = np.zeros((n, ra.NXP)), rng.normal(size=(n, ra.MU))
    q_lin[:, :nx] = rng.normal(size=(n, nx))
    w, x, u, costate = np.zeros((n, ra.MU)), np.zeros((n, ra.NXP)), np.zeros((n, ra.MU)), np.zeros((n, ra.NXP))
    r_lin[np.arange(ra.MU) >= n_in[:, None]] = 0.0  # the contract: 0 past n_in
    u[:] = np.nan  # past the width the sweep leaves its output as it was
    riccati_solve(a_off, bt, bt_t, n_in, c, q_diag, q_lin, r_lin, chol, gain, gain_t, pc, w, x, u, costate)
    assert np.isnan(u[:, width:]).all() and not np.isnan(u[:, :width]).any()
    u[:, width:] = 0.0

    a = _a_matrices(a_off, nx)
    cols = [(k, j) for k in range(n) for j in range(n_in[k])]
    n_x, n_v = n * nx, n * nx + len(cols)
    hess, grad = np.zeros((n_v, n_v)), np.zeros(n_v)
    hess[:n_x, :n_x], grad[:n_x] = np.diag(q_diag[:, :nx].ravel()), q_lin[:, :nx].ravel()
    dyn = np.zeros((n_x, n_v))
    for k in range(n):
        dyn[k * nx:(k + 1) * nx, k * nx:(k + 1) * nx] = np.eye(nx)
        if k:
            dyn[k * nx:(k + 1) * nx, (k - 1) * nx:k * nx] = -a[k]
    for i, (k, j) in enumerate(cols):
        grad[n_x + i] = r_lin[k, j]
        dyn[k * nx:(k + 1) * nx, n_x + i] = -bt[k, j, :nx]
        for e, (k2, j2) in enumerate(cols):
            if k2 == k:
                hess[n_x + i, n_x + e] = r_mat[k, j, j2]
    kkt = np.block([[hess, dyn.T], [dyn, np.zeros((n_x, n_x))]])
    sol = np.linalg.solve(kkt, np.r_[-grad, c[:, :nx].ravel()])
    np.testing.assert_allclose(x[:, :nx].ravel(), sol[:n_x], rtol=0, atol=1e-10 * np.abs(sol[:n_x]).max())
    np.testing.assert_allclose([u[k, j] for k, j in cols], sol[n_x:n_v], rtol=0,
                               atol=1e-10 * np.abs(sol[n_x:n_v]).max())
    assert not any(u[k, n_in[k]:].any() for k in range(n)) and not x[:, nx:].any()
    np.testing.assert_allclose(costate[:, :nx].ravel(), -sol[n_v:], rtol=0, atol=1e-10 * np.abs(sol[n_v:]).max())


def _random_problem(seed: int, wheels: bool, saturated: bool):
    """A random gait table (0-4 stance feet per step), state and references; with saturated, a roll rate the
    wheels cannot stop within their torque limit and momenta near or over their limits."""
    rng = np.random.default_rng(seed)
    cfg = make_config(wheels)
    contact = rng.uniform(size=(N, 4)) < 0.6
    contact[rng.integers(N)] = False  # a flight step
    feet = make_input().feet_rel_com_world_m + rng.uniform(-0.05, 0.05, (N, 4, 3))
    n_w = cfg.n_wheels
    momentum = rng.uniform(-0.5, 0.5, n_w) * (cfg.wheel.momentum_max_nms if wheels else 1.0)
    omega = rng.normal(0.0, 0.3, 3)
    if saturated:
        momentum = np.array([1.1, -0.9])[:n_w] * cfg.wheel.momentum_max_nms
        omega[0] = 3.0
    inp = make_input(n_w, contact=contact, feet_rel_com_world_m=feet, wheel_momentum_nms=momentum,
                     ang_vel_world_rad_s=omega, rpy_rad=np.r_[rng.normal(0.0, 0.05, 2), rng.uniform(-3, 3)],
                     lin_vel_world_m_s=rng.normal(0.0, 0.3, 3))
    return cfg, inp


@pytest.mark.parametrize("seed,wheels,saturated", [(1, True, False), (2, True, True), (3, False, False),
                                                    (4, True, True), (5, False, False), (6, True, False)])
def test_structured_solver_matches_tight_osqp_on_random_mpc_problems(seed, wheels, saturated, monkeypatch):
    """Both solvers at 1e-9 reach the same (unique: R > 0) optimum: forces within 1e-3 N over the horizon,
    states within 1e-6, wheel torques within 1e-5 N·m; saturated problems have torques at their limit."""
    cfg, inp = _random_problem(seed, wheels, saturated)
    _tight_osqp(monkeypatch)
    reference = ConvexMpc(cfg).solve(inp)
    mpc = ConvexMpc(replace(cfg, solver="riccati_admm"), TIGHT)
    res = mpc.solve(inp)
    assert reference.status == "solved" and res.status == "solved" and mpc.osqp_fallbacks == 0
    np.testing.assert_allclose(res.plan_forces, reference.plan_forces, rtol=0, atol=1e-3)
    np.testing.assert_allclose(res.plan_states, reference.plan_states, rtol=0, atol=1e-6)
    np.testing.assert_allclose(res.plan_wheel_torque, reference.plan_wheel_torque, rtol=0, atol=1e-5)
    assert not res.plan_forces[~inp.contact_schedule].any()
    if saturated:
        assert np.isclose(np.abs(reference.plan_wheel_torque[0]).max(), cfg.wheel.torque_max_nm, atol=1e-6)


def _tight_osqp(monkeypatch) -> None:
    monkeypatch.setitem(convex_mpc._OSQP_SETTINGS, "eps_abs", 1e-10)
    monkeypatch.setitem(convex_mpc._OSQP_SETTINGS, "eps_rel", 1e-10)
    monkeypatch.setitem(convex_mpc._OSQP_SETTINGS, "max_iter", 500000)


def test_default_settings_stay_near_the_optimum_over_ticks(monkeypatch):
    """Warm-started ticks at the default settings, the CoM moving and the gait shifting once: first-step forces
    within 0.3 N of a tight OSQP solve of each tick."""
    cfg, inp = make_config(), make_input()
    mpc = ConvexMpc(replace(cfg, solver="riccati_admm"))
    _tight_osqp(monkeypatch)
    tight = ConvexMpc(cfg)
    for k in range(30):
        tick = replace(inp, com_world_m=inp.com_world_m + [0.3e-3 * k, 0.0, 0.0],
                       contact_schedule=np.roll(inp.contact_schedule, -(k // 25), axis=0))
        err = np.abs(mpc.solve(tick).forces_world_n - tight.solve(tick).forces_world_n).max()
        assert err < 0.3
    assert mpc.failures == 0 and mpc.osqp_fallbacks == 0


def _admm(wheels: bool = True) -> tuple[ConvexMpc, ra.RiccatiAdmm]:
    mpc = ConvexMpc(replace(make_config(wheels), solver="riccati_admm"))
    return mpc, mpc._structured


def test_an_unreachable_momentum_bound_is_detected_as_primal_infeasible():
    """ρ_0 = 2 N·m·s with |τ| ≤ 5 N·m cannot reach |ρ_1| ≤ 0.5 within dt = 25 ms (ρ_1 ≥ 1.875): infeasible;
    the same problem with the bound at 1.9 is feasible and solved."""
    mpc, admm = _admm()
    inp = make_input()
    x0 = np.zeros(mpc.cfg.nx)
    x0[srb.N_BASE_STATES] = 2.0
    yaw, feet = np.zeros(N), np.tile(inp.feet_rel_com_world_m, (N, 1, 1))
    q_x = np.zeros((N, mpc.cfg.nx))
    hi = np.full((N, 2), 3.0)
    hi[0, 0] = 0.5
    status, _, _ = admm.solve(yaw, feet, x0, q_x, inp.contact_schedule, -hi, hi)
    assert status == ra.PRIMAL_INFEASIBLE
    hi[0, 0] = 1.9
    status, x, _ = admm.solve(yaw, feet, x0, q_x, inp.contact_schedule, -hi, hi)
    assert status == ra.SOLVED
    rho_1 = x[0, srb.N_BASE_STATES]
    assert 1.875 - 1e-3 <= rho_1 <= 1.9 + 1e-3


def test_a_failed_structured_solve_falls_back_to_osqp():
    """A structured solve that does not converge is solved by OSQP on the same tick (not the previous plan);
    the warm start goes back to the last accepted iterate."""
    mpc, admm = _admm()
    inp = make_input()
    good = mpc.solve(inp)
    iterate = admm._it.copy()
    admm._settings_f[0:2] = 1e-14, 0.0  # eps_abs, eps_rel: one iteration cannot meet them
    admm._settings_i[0] = 1  # max_iter
    res = mpc.solve(inp)
    assert not res.used_fallback and mpc.failures == 0 and mpc.osqp_fallbacks == 1
    assert res.status == "solved (osqp after riccati_admm: maximum iterations reached)"
    np.testing.assert_allclose(res.forces_world_n, good.forces_world_n, atol=2.0)
    np.testing.assert_array_equal(admm._it, iterate)


def test_solver_choice_is_validated():
    with pytest.raises(convex_mpc.InputError):
        make_config(solver="qpoases")


def test_flight_without_wheels_has_no_inputs_and_still_solves():
    """A horizon in flight (no stance feet, no wheels): no inputs at all, the plan is the ballistic rollout."""
    cfg = make_config(False, solver="riccati_admm")
    inp = make_input(0, contact=np.zeros((N, 4), bool))
    res = ConvexMpc(cfg, TIGHT).solve(inp)
    assert res.status == "solved" and not res.plan_forces.any()
    v_z = inp.lin_vel_world_m_s[2] - 9.81 * cfg.dt_s * np.arange(1, N + 1)
    np.testing.assert_allclose(res.plan_states[:, 11], v_z, atol=1e-9)


def test_three_wheels_match_tight_osqp(monkeypatch):
    """Three wheels (a module with a yaw wheel): the solver takes any n_w."""
    _tight_osqp(monkeypatch)
    cfg = make_config()
    q = np.r_[cfg.q_weights, 0.5]
    wheel = WheelModel(axes_in_base=np.eye(3), torque_max_nm=5.0, momentum_max_nms=np.array([0.75, 2.1, 1.0]))
    cfg3 = replace(cfg, q_weights=q, wheel=wheel, solver="riccati_admm")
    inp = make_input(3)
    res = ConvexMpc(cfg3, TIGHT).solve(inp)
    ref = ConvexMpc(replace(cfg3, solver="osqp")).solve(inp)
    assert res.status == "solved"
    np.testing.assert_allclose(res.plan_forces, ref.plan_forces, rtol=0, atol=1e-3)
    np.testing.assert_allclose(res.plan_wheel_torque, ref.plan_wheel_torque, rtol=0, atol=1e-5)


def test_profile_selects_the_solver(write_yaml):
    """`mpc.solver` in a profile reaches the locomotion controller's MPC; a misspelt one is a ProfileError
    naming the key."""
    from quadcal.control.locomotion import mpc_config
    from quadcal.errors import ProfileError
    from quadcal.model.kinematics import RobotKinematics
    from quadcal.profile import load_profile

    path = write_yaml("rw.yaml", "inherits: a1_rw\nname: rw\nmpc:\n  solver: riccati_admm\n")
    profile = load_profile(path).profile
    kin = RobotKinematics(profile)
    cfg = mpc_config(profile, kin, np.tile(profile.gains.stand_q_rad, 4), use_wheels=True)
    assert profile.mpc.solver == cfg.solver == "riccati_admm"
    assert load_profile("a1_rw").profile.mpc.solver == "osqp"
    with pytest.raises(ProfileError, match=r"mpc\.solver.*osqp, riccati_admm"):
        load_profile(write_yaml("bad.yaml", "inherits: a1_rw\nname: bad\nmpc:\n  solver: riccati\n"))
