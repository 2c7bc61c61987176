"""Convex MPC: QP rows against the linear model, contact and friction constraints, fallback on failure."""

import os
import signal
import threading
from dataclasses import replace

import numpy as np
import osqp
import pytest

from quadcal.control import mpc_kernels as kernels
from quadcal.control import srb_model as srb
from quadcal.control.convex_mpc import ConvexMpc, MpcConfig, MpcInput, WheelModel
from quadcal.errors import InputError

N = 20
DT_S = 0.025
MASS_KG = 18.3
FEET_REL_COM_M = np.array([[0.18, -0.13, -0.28], [0.18, 0.13, -0.28], [-0.18, -0.13, -0.28], [-0.18, 0.13, -0.28]])
TROT = np.array([[True, False, False, True] if (k // 6) % 2 == 0 else [False, True, True, False] for k in range(N)])


def make_config(wheels: bool = True, **overrides) -> MpcConfig:
    wheel = WheelModel(axes_in_base=np.eye(3)[:2], torque_max_nm=5.0, momentum_max_nms=np.array([0.75, 2.1]))
    q = [10.0, 10.0, 2.0, 1.0, 1.0, 50.0, 0.2, 0.2, 0.5, 2.0, 2.0, 1.0] + ([0.5, 0.5] if wheels else [])
    cfg = MpcConfig(mass_kg=MASS_KG, inertia_base_kgm2=np.diag([0.116, 0.349, 0.399]), q_weights=np.array(q),
                    r_force=1e-5, r_wheel_torque=1e-3, wheel=wheel if wheels else None)
    return replace(cfg, **overrides)


def make_input(n_wheels: int = 2, contact: np.ndarray = TROT, **overrides) -> MpcInput:
    yaw0 = 0.4
    inp = MpcInput(
        rpy_rad=np.array([0.02, -0.01, yaw0]),
        com_world_m=np.array([1.5, -0.7, 0.27]),
        ang_vel_world_rad_s=np.array([0.1, -0.05, 0.2]),
        lin_vel_world_m_s=np.array([0.3, 0.0, 0.0]),
        wheel_momentum_nms=np.full(n_wheels, 0.1),
        feet_rel_com_world_m=FEET_REL_COM_M,
        contact_schedule=contact,
        ref_rpy_rad=np.column_stack([np.zeros(N), np.zeros(N), yaw0 + 0.2 * DT_S * np.arange(1, N + 1)]),
        ref_com_world_m=np.column_stack([1.5 + 0.3 * DT_S * np.arange(1, N + 1), np.full(N, -0.7), np.full(N, 0.28)]),
        ref_ang_vel_world=np.tile([0.0, 0.0, 0.2], (N, 1)),
        ref_lin_vel_world=np.tile([0.3, 0.0, 0.0], (N, 1)),
    )
    return replace(inp, **overrides)


@pytest.mark.parametrize("wheels", [True, False])
def test_compiled_dynamics_values_equal_the_numpy_model(wheels):
    """The tick's kernel writes exactly the E, −F, −G entries of `SrbModel.trapezoidal` (random yaw and feet)."""
    cfg = make_config(wheels)
    rng = np.random.default_rng(5)
    yaw, feet = rng.uniform(-np.pi, np.pi, N), rng.uniform(-0.4, 0.4, (N, 4, 3))
    lay = ConvexMpc(cfg)._layout
    out, f_first = np.empty(len(lay.dynamic_pos)), np.empty((cfg.nx, cfg.nx))
    kernels.dynamics_values(yaw, feet, cfg.dt_s, np.linalg.inv(cfg.inertia_base_kgm2), cfg.wheel_axes, cfg.mass_kg,
                            *lay.dynamic_flat_idx, out, f_first)
    e, f, g, _ = srb.SrbModel(cfg.mass_kg, cfg.inertia_base_kgm2, cfg.wheel_axes).trapezoidal(yaw, feet, cfg.dt_s)
    (ei, ej), (fi, fj), (gi, gj) = lay.mask_e, lay.mask_f, lay.mask_g
    expected = np.concatenate([e[:, ei, ej].ravel(), -f[1:, fi, fj].ravel(), -g[:, gi, gj].ravel()])
    np.testing.assert_allclose(out, expected, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(f_first, f[0], rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("wheels", [True, False])
def test_dynamics_rows_reproduce_a_rollout_of_the_linear_model(wheels):
    """Any input sequence rolled out with the ZOH model A_d, B_d, c_d satisfies the QP's dynamics rows."""
    cfg = make_config(wheels)
    rng = np.random.default_rng(3)
    feet = FEET_REL_COM_M + rng.uniform(-0.05, 0.05, (N, 4, 3))  # feet moving over the horizon
    inp = make_input(cfg.n_wheels, feet_rel_com_world_m=feet)
    mpc = ConvexMpc(cfg)
    mpc.solve(inp)  # writes this tick's values into the QP
    u = rng.normal(0.0, 30.0, (N, cfg.nu))
    x0 = np.r_[inp.rpy_rad, inp.com_world_m, inp.ang_vel_world_rad_s, inp.lin_vel_world_m_s, inp.wheel_momentum_nms]
    yaw = np.r_[inp.rpy_rad[2], inp.ref_rpy_rad[:-1, 2]]
    ad, bd, cd = srb.SrbModel(cfg.mass_kg, cfg.inertia_base_kgm2, cfg.wheel_axes).discrete(yaw, feet, cfg.dt_s)
    xs = [x0]
    for k in range(N):
        xs.append(ad[k] @ xs[-1] + bd[k] @ u[k] + cd[k])
    origin = np.zeros(cfg.nx)
    origin[2:5] = x0[2:5]
    z = np.concatenate([(np.array(xs[1:]) - origin).ravel(), u.ravel()])

    lay = mpc._layout
    a_qp = lay.matrix.copy()  # the constant entries, and this tick's dynamics values where they change
    a_qp.data[lay.dynamic_pos] = mpc._dynamic
    dyn_rows = slice(0, N * cfg.nx)
    np.testing.assert_allclose((a_qp @ z)[dyn_rows], mpc._l[dyn_rows], atol=1e-9)
    np.testing.assert_array_equal(mpc._l[dyn_rows], mpc._u[dyn_rows])


def test_planned_states_follow_the_model_under_the_planned_inputs():
    """End to end through OSQP and its scaling: the plan is a rollout of its own inputs, within tolerance
    (after a few ticks, as in a running controller; a cold first solve is looser)."""
    cfg, inp = make_config(), make_input()
    mpc = ConvexMpc(cfg)
    for _ in range(3):
        res = mpc.solve(inp)
    x0 = np.r_[inp.rpy_rad, inp.com_world_m, inp.ang_vel_world_rad_s, inp.lin_vel_world_m_s, inp.wheel_momentum_nms]
    yaw = np.r_[inp.rpy_rad[2], inp.ref_rpy_rad[:-1, 2]]
    model = srb.SrbModel(cfg.mass_kg, cfg.inertia_base_kgm2, cfg.wheel_axes)
    ad, bd, cd = model.discrete(yaw, FEET_REL_COM_M, cfg.dt_s)
    u = mpc._solution[N * cfg.nx :].reshape(N, cfg.nu)
    x = x0
    for k in range(N):
        x = ad[k] @ x + bd[k] @ u[k] + cd[k]
        np.testing.assert_allclose(res.plan_states[k], x, atol=5e-3)


@pytest.mark.parametrize("wheels", [True, False])
def test_standing_carries_the_weight(wheels):
    cfg = make_config(wheels)
    still = make_input(2 if wheels else 0, contact=np.ones((N, 4), bool), ang_vel_world_rad_s=np.zeros(3),
                       lin_vel_world_m_s=np.zeros(3), rpy_rad=np.array([0.0, 0.0, 0.4]),
                       com_world_m=np.array([1.5, -0.7, 0.28]), wheel_momentum_nms=np.zeros(2 if wheels else 0),
                       ref_com_world_m=np.tile([1.5, -0.7, 0.28], (N, 1)), ref_ang_vel_world=np.zeros((N, 3)),
                       ref_lin_vel_world=np.zeros((N, 3)), ref_rpy_rad=np.tile([0.0, 0.0, 0.4], (N, 1)))
    res = ConvexMpc(cfg).solve(still)
    assert not res.used_fallback
    np.testing.assert_allclose(res.forces_world_n.sum(axis=0), [0.0, 0.0, MASS_KG * 9.81], atol=2.0)
    assert res.plan_states.shape == (N, cfg.nx) and res.plan_forces.shape == (N, 4, 3)
    if wheels:
        assert np.all(np.abs(res.wheel_torque_nm) < 0.1)


def test_swing_feet_get_no_force():
    mpc = ConvexMpc(make_config())
    res = mpc.solve(make_input())
    swing = ~TROT
    assert np.all(res.plan_forces[swing] == 0.0)
    assert np.all(res.forces_world_n[swing[0]] == 0.0)
    raw = mpc._solution[N * mpc.cfg.nx :].reshape(N, -1)[:, :12].reshape(N, 4, 3)
    assert np.abs(raw[swing]).max() < 1.0  # the bounds, not only the output masking, hold the swing feet


def test_friction_cone_holds_on_the_solution():
    """A hard lateral push makes the pyramid active; the raw solution is within tolerance, the output exact."""
    cfg = make_config(mu=0.3)
    mpc = ConvexMpc(cfg)
    res = mpc.solve(make_input(lin_vel_world_m_s=np.array([0.0, 1.5, 0.0]), ref_lin_vel_world=np.zeros((N, 3))))
    f = res.plan_forces
    stance = TROT
    assert np.all(np.abs(f[..., 0]) <= cfg.mu * f[..., 2] + 1e-12)
    assert np.all(np.abs(f[..., 1]) <= cfg.mu * f[..., 2] + 1e-12)
    assert np.all(f[stance][:, 2] >= cfg.fz_min_n) and np.all(f[..., 2] <= cfg.fz_max_n)
    assert np.max(np.abs(f[stance][:, 1]) / f[stance][:, 2]) > 0.99 * cfg.mu  # the cone is active
    raw = mpc._solution[N * cfg.nx :].reshape(N, -1)[:, :12].reshape(N, 4, 3)
    excess = np.abs(raw[..., :2]) - cfg.mu * raw[..., 2:3]
    assert excess.max() < 0.02 * MASS_KG * 9.81  # the solver tolerance


def test_wheels_alone_fight_a_roll_rate_in_flight_within_their_limits():
    """No foot on the ground: only the wheels act on the attitude, and they saturate at their limits."""
    cfg = make_config(wheel=WheelModel(np.eye(3)[:2], torque_max_nm=1.0, momentum_max_nms=np.array([0.1, 0.1])))
    res = ConvexMpc(cfg).solve(make_input(contact=np.zeros((N, 4), bool), wheel_momentum_nms=np.zeros(2),
                                          ang_vel_world_rad_s=np.array([1.0, -0.5, 0.0])))
    assert not res.used_fallback and np.all(res.plan_forces == 0.0)
    assert np.all(np.abs(res.plan_wheel_torque) <= 1.0)
    np.testing.assert_allclose(res.wheel_torque_nm, [1.0, -1.0], atol=0.01)  # saturated; −τ opposes the rates
    assert np.all(np.abs(res.plan_states[:, 12:]) <= 0.1 + 0.01)


def test_over_limit_wheel_momentum_stays_feasible():
    cfg = make_config()
    res = ConvexMpc(cfg).solve(make_input(wheel_momentum_nms=np.array([3.0, 0.0])))
    assert not res.used_fallback
    assert res.plan_states[-1, 12] < 3.0


def test_roll_wheel_momentum_feedback_raises_the_roll_reference():
    """Eq. 2.19: with K_φ > 0, stored roll-wheel momentum makes the plan roll further positive."""
    inp = make_input(wheel_momentum_nms=np.array([0.6, 0.0]))
    plain = ConvexMpc(make_config()).solve(inp)
    fed_back = ConvexMpc(make_config(k_phi_rad_per_nms=0.1)).solve(inp)
    assert fed_back.plan_states[-1, 0] > plain.plan_states[-1, 0] + 0.01


def test_injected_solver_failure_falls_back_to_the_previous_plans_next_step(monkeypatch):
    """OSQP reporting success with a NaN solution, then a non-converged status: both never reach the motors."""
    mpc = ConvexMpc(make_config())
    inp = make_input()
    good = mpc.solve(inp)
    real_run = mpc._qp._run

    def nan_run():
        status_val, status, x, y = real_run()
        return status_val, status, np.full_like(x, np.nan), y

    def stuck_run():
        _, _, x, y = real_run()
        return osqp.SolverStatus.OSQP_MAX_ITER_REACHED, "maximum iterations reached", x, y

    monkeypatch.setattr(mpc._qp, "_run", nan_run)
    first = mpc.solve(inp)
    monkeypatch.setattr(mpc._qp, "_run", stuck_run)
    second = mpc.solve(inp)
    assert first.used_fallback and second.used_fallback and mpc.failures == 2
    np.testing.assert_array_equal(first.forces_world_n, good.plan_forces[1] * TROT[0][:, None])
    np.testing.assert_array_equal(second.forces_world_n, good.plan_forces[2] * TROT[0][:, None])
    np.testing.assert_array_equal(first.wheel_torque_nm, good.plan_wheel_torque[1])
    assert np.isfinite(first.forces_world_n).all()
    assert first.status.startswith("fallback") and "maximum iterations" in second.status

    monkeypatch.setattr(mpc._qp, "_run", real_run)
    again = mpc.solve(inp)
    assert not again.used_fallback and mpc.failures == 2
    np.testing.assert_allclose(again.forces_world_n, good.forces_world_n, atol=2.0)


def test_failure_without_a_plan_shares_the_weight_and_non_finite_input_never_reaches_the_solver():
    mpc = ConvexMpc(make_config())
    res = mpc.solve(make_input(rpy_rad=np.array([np.nan, 0.0, 0.0])))
    assert res.used_fallback and mpc.failures == 1
    np.testing.assert_allclose(res.forces_world_n[:, 2], [MASS_KG * 9.81 / 2, 0, 0, MASS_KG * 9.81 / 2])
    assert not mpc.solve(make_input()).used_fallback
    mpc.reset()
    assert mpc.failures == 0


def test_config_is_validated():
    with pytest.raises(InputError):
        make_config(q_weights=np.ones(12))  # wheels need 14 weights
    with pytest.raises(InputError):
        make_config(fz_min_n=300.0)
    with pytest.raises(InputError):
        make_config(wheel=WheelModel(np.eye(3)[:2], torque_max_nm=5.0, momentum_max_nms=np.array([1.0])))


def test_a_ctrl_c_osqp_takes_inside_a_solve_reaches_python_and_the_tick_still_gets_a_solution(monkeypatch):
    """OSQP catches SIGINT while it iterates and returns 'interrupted'; the MPC must pass the Ctrl-C on (here to
    the runner's deferred handler) and not count a failure or fall back."""
    from quadcal.control import convex_mpc
    from quadcal.stop_signals import DeferredStop

    # every solve runs all its iterations (about 0.1 s here): a signal 20 ms into one lands inside it
    monkeypatch.setitem(convex_mpc._OSQP_SETTINGS, "max_iter", 4000)
    monkeypatch.setitem(convex_mpc._OSQP_SETTINGS, "check_termination", 0)
    mpc = ConvexMpc(make_config())
    statuses: list[int] = []
    solve_once = convex_mpc._ScaledQp._solve_once

    def signalled_solve(qp):
        if not statuses:  # the first solve gets a SIGINT 20 ms after it starts
            threading.Timer(0.02, os.kill, (os.getpid(), signal.SIGINT)).start()
        statuses.append(solve_once(qp))
        return statuses[-1]

    monkeypatch.setattr(convex_mpc._ScaledQp, "_solve_once", signalled_solve)
    with DeferredStop() as stop:
        res = mpc.solve(make_input())
    assert statuses == [osqp.SolverStatus.OSQP_SIGINT, osqp.SolverStatus.OSQP_SOLVED]
    assert stop.signum == signal.SIGINT
    assert not res.used_fallback and mpc.failures == 0 and res.status == "solved"
