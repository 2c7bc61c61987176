"""The reaction-wheel attitude MPC: its condensed prediction is the discretised gyrostat, its solution keeps
torque and wheel-momentum bounds, it turns the right way, it converges in closed loop, and a failed solve
gives zero torque."""

from __future__ import annotations

import dataclasses
import os
import signal
import threading
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.linalg

from quadcal.control.attitude_mpc import AttitudeMpc, AttitudeMpcConfig
from quadcal.model.kinematics import RobotKinematics
from quadcal.stop_signals import raising_handlers


@pytest.fixture(scope="module")
def cfg(a1_rw_profile_file):
    profile = a1_rw_profile_file.profile
    inertia = RobotKinematics(profile).composite_inertia_base(np.tile(profile.gains.stand_q_rad, 4))
    ws = profile.wheels
    return AttitudeMpcConfig(
        inertia_base_kgm2=inertia, wheel_axes_in_base=np.array([w.axis_in_base for w in ws]),
        wheel_spin_inertia_kgm2=np.array([w.spin_inertia_kgm2 for w in ws]),
        torque_max_nm=np.array([w.torque_max_nm for w in ws]),
        momentum_max_nms=np.array([w.momentum_max_nms for w in ws]))


def _continuous(cfg):
    """ẋ = A x + B τ for x = (roll, pitch, ω_roll, ω_pitch, ρ_1..n), from the gyrostat equations:
    I' ω̇ = −A τ with I' = I − Σ J a aᵀ, and ρ̇ = τ − J aᵀ ω̇ (derived here independently of the MPC)."""
    axes = np.asarray(cfg.wheel_axes_in_base, float).T
    spin = np.asarray(cfg.wheel_spin_inertia_kgm2, float)
    n_w = len(spin)
    i_free = np.asarray(cfg.inertia_base_kgm2) - sum(spin[k] * np.outer(axes[:, k], axes[:, k]) for k in range(n_w))
    omega_dot = -np.linalg.inv(i_free) @ axes  # (3, n_w)
    nx = 4 + n_w
    a = np.zeros((nx, nx))
    a[0:2, 2:4] = np.eye(2)
    b = np.zeros((nx, n_w))
    b[2:4] = omega_dot[0:2]
    for k in range(n_w):
        b[4 + k] = np.eye(n_w)[k] - spin[k] * axes[:, k] @ omega_dot
    return a, b, omega_dot


def _zoh(a, b, dt):
    nx, nu = b.shape
    m = np.zeros((nx + nu, nx + nu))
    m[:nx, :nx], m[:nx, nx:] = a, b
    e = scipy.linalg.expm(m * dt)
    return e[:nx, :nx], e[:nx, nx:]


def _capture(mpc):
    """Wrap the OSQP solve to keep the whole input sequence of the last solve."""
    seen = {}
    solve = mpc._solver.solve

    def spy(*args, **kwargs):
        res = solve(*args, **kwargs)
        seen["x"] = None if res.x is None else np.array(res.x)
        return res

    mpc._solver.solve = spy
    return seen


@pytest.mark.parametrize("dt", [0.001, 0.015, 0.05])
def test_condensed_prediction_equals_step_by_step_rollout(cfg, dt):
    mpc = AttitudeMpc(cfg)
    a_d, b_d = _zoh(*_continuous(cfg)[:2], dt)
    phi, gamma = mpc._prediction(dt)
    n, nx, n_w = cfg.horizon, mpc.nx, mpc.n_w
    assert phi.shape == (n * nx, nx) and gamma.shape == (n * nx, n * n_w)
    rng = np.random.default_rng(0)
    for _ in range(3):
        x0 = rng.normal(size=nx)
        u = rng.normal(size=(n, n_w))
        x, rollout = x0.copy(), []
        for k in range(n):
            x = a_d @ x + b_d @ u[k]
            rollout.append(x)
        np.testing.assert_allclose(phi @ x0 + gamma @ u.ravel(), np.concatenate(rollout), rtol=1e-9, atol=1e-12)


def test_solution_respects_torque_and_momentum_bounds(cfg):
    tight = dataclasses.replace(cfg, momentum_max_nms=np.array([0.08, 0.12]))
    mpc = AttitudeMpc(tight)
    seen = _capture(mpc)
    rho0 = np.array([0.03, -0.05])
    dt_total = 0.5
    res = mpc.solve(np.array([0.4, -0.6]), np.array([0.2, 0.1]), rho0, dt_total)
    assert res.status.startswith("solved")
    u = seen["x"].reshape(cfg.horizon, 2)
    tol = 1e-4
    assert np.all(np.abs(u) <= tight.torque_max_nm + tol)
    np.testing.assert_allclose(res.wheel_torque_nm, np.clip(u[0], -tight.torque_max_nm, tight.torque_max_nm))
    # roll the plan through the discretised model: every predicted wheel momentum within ±h
    a_d, b_d = _zoh(*_continuous(tight)[:2], dt_total / tight.horizon)
    x = np.concatenate([[0.4, -0.6], [0.2, 0.1], rho0])
    rho = []
    for k in range(tight.horizon):
        x = a_d @ x + b_d @ u[k]
        rho.append(x[4:])
    rho = np.array(rho)
    assert np.all(np.abs(rho) <= tight.momentum_max_nms + 1e-3 * tight.momentum_max_nms.max())
    assert np.abs(rho).max(axis=0).max() > 0.9 * tight.momentum_max_nms.min()  # the bound was active


@pytest.mark.parametrize("pitch_error", [0.3, -0.3])
def test_sign_of_pitch_correction(cfg, pitch_error):
    mpc = AttitudeMpc(cfg)
    res = mpc.solve(np.array([0.0, pitch_error]), np.zeros(2), np.zeros(2), 0.3)
    omega_dot = _continuous(cfg)[2] @ res.wheel_torque_nm
    assert np.sign(omega_dot[1]) == -np.sign(pitch_error)  # the body pitches back toward zero
    assert abs(omega_dot[1]) > 1.0
    assert abs(res.wheel_torque_nm[1]) > abs(res.wheel_torque_nm[0])


def test_sign_of_roll_correction(cfg):
    mpc = AttitudeMpc(cfg)
    res = mpc.solve(np.array([0.3, 0.0]), np.zeros(2), np.zeros(2), 0.3)
    assert (_continuous(cfg)[2] @ res.wheel_torque_nm)[0] < -1.0


def test_closed_loop_linear_model_converges(cfg):
    mpc = AttitudeMpc(cfg)
    a, b, _ = _continuous(cfg)
    control_dt, total = 0.005, 1.0
    a_d, b_d = _zoh(a, b, control_dt)
    x = np.array([0.3, -0.3, 0.0, 0.0, 0.0, 0.0])
    h = cfg.momentum_max_nms
    for k in range(int(round(total / control_dt))):
        t = k * control_dt
        res = mpc.solve(x[0:2], x[2:4], x[4:], max(total - t, 0.02))
        assert np.all(np.abs(res.wheel_torque_nm) <= cfg.torque_max_nm + 1e-9)
        x = a_d @ x + b_d @ res.wheel_torque_nm
        assert np.all(np.abs(x[4:]) <= h * 1.02)
    assert mpc.failures == 0
    assert np.abs(x[0:2]).max() < 0.01, x
    assert np.abs(x[2:4]).max() < 0.05, x


def test_solver_failure_gives_zero_torque(cfg, monkeypatch):
    mpc = AttitudeMpc(cfg)
    nan_result = SimpleNamespace(x=np.full(mpc.n_u, np.nan), info=SimpleNamespace(status="solved"))
    monkeypatch.setattr(mpc._solver, "solve", lambda *a, **k: nan_result)
    res = mpc.solve(np.array([0.0, 0.5]), np.zeros(2), np.zeros(2), 0.3)
    np.testing.assert_array_equal(res.wheel_torque_nm, [0.0, 0.0])
    assert mpc.failures == 1
    none_result = SimpleNamespace(x=None, info=SimpleNamespace(status="primal infeasible"))
    monkeypatch.setattr(mpc._solver, "solve", lambda *a, **k: none_result)
    res = mpc.solve(np.array([0.0, 0.5]), np.zeros(2), np.zeros(2), 0.3)
    np.testing.assert_array_equal(res.wheel_torque_nm, [0.0, 0.0])
    assert res.status == "primal infeasible" and mpc.failures == 2


def test_a_ctrl_c_osqp_takes_inside_a_solve_reaches_python_and_the_solve_is_redone(cfg):
    """OSQP returns 'interrupted' for a SIGINT during its iterations: without a handler of our own the Ctrl-C
    must still end the program (KeyboardInterrupt), not become a zero-torque failure."""
    mpc = AttitudeMpc(dataclasses.replace(cfg, horizon=120))  # a solve of ~0.1 s or more: long enough to land in
    solve = mpc._solver.solve
    statuses: list[str] = []

    def signalled_solve(**kwargs):
        threading.Timer(0.02, os.kill, (os.getpid(), signal.SIGINT)).start()
        res = solve(**kwargs)
        statuses.append(res.info.status)
        return res

    mpc._solver.solve = signalled_solve
    with raising_handlers(), pytest.raises(KeyboardInterrupt):
        mpc.solve(np.array([0.3, 0.2]), np.array([1.0, -1.0]), np.zeros(mpc.n_w), 0.3)
    assert statuses == ["interrupted"] and mpc.failures == 0
