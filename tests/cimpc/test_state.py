"""Robot state to centroidal configurations: Euler convention and Euler-rate kinematics."""

import numpy as np

from quadcal.rotations import quat_wxyz_to_matrix, quat_wxyz_to_rpy, rpy_matrix_and_derivatives
from quadcal.cimpc.state import configuration, euler_rates, previous_configuration


def _quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


QUAT = np.array([0.95, 0.1, -0.2, 0.22]) / np.linalg.norm([0.95, 0.1, -0.2, 0.22])


def test_euler_angles_reproduce_the_quaternion_rotation() -> None:
    rpy = quat_wxyz_to_rpy(QUAT)
    rot, _ = rpy_matrix_and_derivatives(rpy)
    np.testing.assert_allclose(rot, quat_wxyz_to_matrix(QUAT), atol=1e-12)


def test_euler_rates_match_a_small_body_rotation() -> None:
    omega_body = np.array([0.3, -0.5, 0.8])
    dt = 1e-6
    angle = np.linalg.norm(omega_body) * dt
    delta = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * omega_body / np.linalg.norm(omega_body)])
    rpy0 = quat_wxyz_to_rpy(QUAT)
    rpy1 = quat_wxyz_to_rpy(_quat_multiply(QUAT, delta))  # body-frame increment
    np.testing.assert_allclose(euler_rates(rpy0, omega_body), (rpy1 - rpy0) / dt, atol=1e-5)


def test_previous_configuration_steps_back_by_the_velocity() -> None:
    feet = np.arange(12.0).reshape(4, 3) * 0.01
    q = configuration(np.array([0.1, 0.0, 0.28]), np.array([1.0, 0.0, 0.0, 0.0]), feet)
    q_prev = previous_configuration(q, np.array([0.2, 0.0, 0.0]), np.zeros(3), np.zeros((4, 3)), 0.05)
    np.testing.assert_allclose(q - q_prev, np.concatenate([[0.01, 0, 0], np.zeros(15)]), atol=1e-15)
