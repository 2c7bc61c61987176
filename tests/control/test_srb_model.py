"""SRB model: exact zero-order hold against scipy.linalg.expm, and the physics of the continuous model."""

import numpy as np
import pytest
from scipy.linalg import expm

from quadcal.control import srb_model as srb

DT_S = 0.025
WHEEL_AXES = np.eye(3)[:2]  # roll wheel x, pitch wheel y


@pytest.fixture
def model() -> srb.SrbModel:
    inertia = np.array([[0.12, 0.002, -0.004], [0.002, 0.35, 0.001], [-0.004, 0.001, 0.40]])
    return srb.SrbModel(18.3, inertia, WHEEL_AXES)


@pytest.fixture
def linearization_points() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(1)
    return rng.uniform(-np.pi, np.pi, 5), rng.uniform(-0.4, 0.4, (5, 4, 3))


def test_a_is_nilpotent(model, linearization_points):
    a, _, _ = model.continuous(*linearization_points)
    assert np.all(a @ a == 0.0)


def test_zoh_matches_expm_of_augmented_matrix(model, linearization_points):
    a, b, c = model.continuous(*linearization_points)
    ad, bd, cd = model.discrete(*linearization_points, DT_S)
    nx, nu = model.nx, model.nu
    for k in range(len(a)):
        m = np.zeros((nx + nu + 1, nx + nu + 1))
        m[:nx, :nx], m[:nx, nx : nx + nu], m[:nx, -1] = a[k], b[k], c
        phi = expm(m * DT_S)
        np.testing.assert_allclose(ad[k], phi[:nx, :nx], atol=1e-13)
        np.testing.assert_allclose(bd[k], phi[:nx, nx : nx + nu], atol=1e-13)
        np.testing.assert_allclose(cd[k], phi[:nx, -1], atol=1e-13)


def test_discrete_step_matches_integrated_physics(model):
    """One held input integrated in closed form: gravity, Σf/m, and the angular impulse of p × f − wheel torque."""
    yaw = np.array([0.7])
    feet = np.array([[[0.2, -0.1, -0.3], [0.2, 0.1, -0.3], [-0.2, -0.1, -0.3], [-0.2, 0.1, -0.3]]])
    u = np.r_[[1.0, 2.0, 50.0] * 4, [0.5, -0.3]]
    ad, bd, cd = model.discrete(yaw, feet, DT_S)
    x1 = ad[0] @ np.zeros(model.nx) + bd[0] @ u + cd[0]

    forces = u[:12].reshape(4, 3)
    rz = srb.rot_z(yaw[0])
    torque_world = np.cross(feet[0], forces).sum(axis=0) - rz @ (WHEEL_AXES.T @ u[12:])
    inertia_world = rz @ np.array([[0.12, 0.002, -0.004], [0.002, 0.35, 0.001], [-0.004, 0.001, 0.40]]) @ rz.T
    ang_acc = np.linalg.solve(inertia_world, torque_world)
    lin_acc = forces.sum(axis=0) / 18.3 + srb.GRAVITY_WORLD_M_S2
    np.testing.assert_allclose(x1[srb.OMEGA], ang_acc * DT_S, rtol=1e-12)
    np.testing.assert_allclose(x1[srb.VEL], lin_acc * DT_S, rtol=1e-12)
    np.testing.assert_allclose(x1[srb.POS], lin_acc * DT_S**2 / 2, rtol=1e-12)
    np.testing.assert_allclose(x1[srb.THETA], rz.T @ ang_acc * DT_S**2 / 2, rtol=1e-12)
    np.testing.assert_allclose(x1[12:], u[12:] * DT_S, rtol=1e-12)


def test_wheel_torque_reacts_on_the_body(model):
    """A positive torque on the roll wheel spins the wheel up (+ρ_x) and the body the other way (−ω_x)."""
    yaw, feet = np.zeros(1), np.zeros((1, 4, 3))
    _, b, _ = model.continuous(yaw, feet)
    roll_wheel = srb.N_FORCES
    assert b[0, 12, roll_wheel] == 1.0
    assert b[0, 6, roll_wheel] < 0.0


def test_without_wheels_sizes():
    bare = srb.SrbModel(12.0, np.diag([0.1, 0.3, 0.3]), np.zeros((0, 3)))
    ad, bd, cd = bare.discrete(np.zeros(3), np.zeros((3, 4, 3)), DT_S)
    assert ad.shape == (3, 12, 12) and bd.shape == (3, 12, 12) and cd.shape == (3, 12)


def test_trapezoidal_form_is_the_zoh_step(model, linearization_points):
    ad, bd, cd = model.discrete(*linearization_points, DT_S)
    e, f, g, h = model.trapezoidal(*linearization_points, DT_S)
    e_inv = np.linalg.inv(e)
    np.testing.assert_allclose(e_inv @ f, ad, atol=1e-14)
    np.testing.assert_allclose(e_inv @ g, bd, atol=1e-14)
    np.testing.assert_allclose(e_inv @ h, cd, atol=1e-14)
