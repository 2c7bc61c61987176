"""Eq. 3.32 force tracking: the torque mapping against finite differences of the feet, the sign convention
against the locomotion controller, and the held targets between policy ticks."""

from __future__ import annotations

import numpy as np
import pytest

from quadcal.cimpc.force_tracking import FootTargets, ForceTrackingGains, joint_torques, tracking_torques
from quadcal.model.kinematics import RobotKinematics
from quadcal.rotations import quat_wxyz_to_matrix

STEP_RAD = 1e-6
Q_JOINT = np.array([0.1, 0.8, -1.6, -0.05, 0.85, -1.7, 0.12, 0.9, -1.5, 0.02, 0.7, -1.4])
QUAT = np.array([0.96, 0.05, -0.12, 0.2]) / np.linalg.norm([0.96, 0.05, -0.12, 0.2])
BASE_M = np.array([0.1, -0.2, 0.3])


@pytest.fixture(scope="module")
def kin(a1_profile_file) -> RobotKinematics:
    return RobotKinematics(a1_profile_file.profile)


def _feet_world(kin: RobotKinematics, q_joint: np.ndarray) -> np.ndarray:
    return kin.foot_positions_world(kin.q_pin(BASE_M, QUAT, q_joint))


def test_torques_are_the_transposed_finite_difference_jacobian_times_the_force(kin) -> None:
    force = np.random.default_rng(0).normal(0.0, 20.0, (4, 3))
    tau = joint_torques(kin.leg_jacobians_base(Q_JOINT), quat_wxyz_to_matrix(QUAT), force)
    jac = np.zeros((12, 12))  # ∂(feet world, stacked)/∂q_joint by central differences
    for j in range(12):
        dq = np.zeros(12)
        dq[j] = STEP_RAD
        jac[:, j] = (_feet_world(kin, Q_JOINT + dq) - _feet_world(kin, Q_JOINT - dq)).ravel() / (2 * STEP_RAD)
    for i in range(4):  # a foot moves with its own leg only
        others = np.delete(np.arange(12), np.arange(3 * i, 3 * i + 3))
        np.testing.assert_allclose(jac[3 * i:3 * i + 3, others], 0.0, atol=1e-8)
    np.testing.assert_allclose(tau, jac.T @ force.ravel(), atol=1e-6)


def test_planned_foot_force_matches_the_locomotion_ground_force_convention(kin) -> None:
    """F = −u on the foot mass gives τ = −Jᵀ Rᵀ u, the locomotion controller's map of a ground force u."""
    u = np.tile([1.0, -2.0, 35.0], (4, 1))
    jac, rot = kin.leg_jacobians_base(Q_JOINT), quat_wxyz_to_matrix(QUAT)
    targets = FootTargets(0.0, 0.05, np.zeros((4, 3)), np.zeros((4, 3)), -u)
    gains = ForceTrackingGains(np.full(3, 700.0), np.full(3, 20.0))
    bias = np.arange(12.0)
    tau = tracking_torques(targets, gains, 0.05, jac, rot, np.zeros((4, 3)), np.zeros((4, 3)), bias)
    locomotion = np.concatenate([-jac[i].T @ (rot.T @ u[i]) for i in range(4)])
    np.testing.assert_allclose(tau, locomotion + bias, atol=1e-12)


def test_position_target_follows_the_first_step_then_holds() -> None:
    end = np.full((4, 3), 0.1)
    velocity = np.full((4, 3), 0.4)
    targets = FootTargets(2.0, 0.05, end, velocity, np.zeros((4, 3)))
    np.testing.assert_allclose(targets.position_at(2.0), end - 0.05 * velocity)
    np.testing.assert_allclose(targets.position_at(2.025), end - 0.025 * velocity)
    np.testing.assert_allclose(targets.position_at(2.2), end)
