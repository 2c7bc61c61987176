"""Gait scheduler, swing references, foothold and the stance-force → joint-torque mapping."""

import numpy as np
import pytest

from quadcal.control.gait import GaitScheduler
from quadcal.control.leg_torques import leg_torques
from quadcal.control.swing import foothold_world, swing_reference, task_space_pd_torque
from quadcal.model.kinematics import RobotKinematics
from quadcal.profile import Gait, load_profile
from quadcal.rotations import quat_wxyz_to_matrix, rpy_to_quat_wxyz


@pytest.fixture(scope="module")
def kin() -> RobotKinematics:
    return RobotKinematics(load_profile("a1_rw").profile)


def test_trot_pairs_diagonals_and_duty() -> None:
    sched = GaitScheduler(Gait(period_s=0.3, duty=0.5, offsets=(0.0, 0.5, 0.5, 0.0)))
    times = np.linspace(0, 0.9, 901, endpoint=False)
    stance = np.array([sched.at(t).stance for t in times])
    assert np.array_equal(stance[:, 0], stance[:, 3]) and np.array_equal(stance[:, 1], stance[:, 2])
    assert not np.any(stance[:, 0] & stance[:, 1])
    assert abs(stance[:, 0].mean() - 0.5) < 0.01
    schedule = sched.contact_schedule(0.1, 20, 0.025)
    assert schedule.shape == (20, 4)
    assert np.array_equal(schedule[0], sched.at(0.1).stance)


def test_swing_reference_endpoints_apex_and_velocity() -> None:
    start = np.array([[0.0, 0.0, 0.02]])
    end = np.array([[0.1, 0.02, 0.05]])
    p0, _ = swing_reference(start, end, 0.08, np.array([0.0]), 0.15)
    p1, _ = swing_reference(start, end, 0.08, np.array([1.0]), 0.15)
    pm, _ = swing_reference(start, end, 0.08, np.array([0.5]), 0.15)
    np.testing.assert_allclose(p0, start, atol=1e-12)
    np.testing.assert_allclose(p1, end, atol=1e-12)
    assert pm[0, 2] == pytest.approx(0.05 + 0.08)
    # velocity is the time derivative of position (finite differences along progress)
    for u in (0.2, 0.4, 0.7, 0.9):
        h = 1e-6
        pa, _ = swing_reference(start, end, 0.08, np.array([u - h]), 0.15)
        pb, _ = swing_reference(start, end, 0.08, np.array([u + h]), 0.15)
        _, v = swing_reference(start, end, 0.08, np.array([u]), 0.15)
        np.testing.assert_allclose(v, (pb - pa) / (2 * h) / 0.15, rtol=1e-5, atol=1e-7)


def test_foothold_moves_with_velocity_eq_2_20() -> None:
    hips = np.zeros((4, 3))
    v = np.array([0.4, -0.2, 0.0])
    out = foothold_world(hips, v, v, stance_duration_s=0.15, k_velocity_s=0.03)
    np.testing.assert_allclose(out[:, 0:2], np.tile(v[0:2] * 0.075, (4, 1)))
    faster = foothold_world(hips, v, np.zeros(3), 0.15, 0.03)
    assert np.all(faster[:, 0] > out[:, 0])


def test_stance_mapping_matches_finite_difference_jacobian(kin: RobotKinematics) -> None:
    """The controller's stance torques τ = −Jᵀ Rᵀ f balance a world foot force f: by virtual work they equal
    −∂(f · R p(q))/∂q, with R a tilted base."""
    rng = np.random.default_rng(3)
    q = np.tile([0.05, 0.85, -1.7], 4) + rng.normal(0, 0.05, 12)
    rot = quat_wxyz_to_matrix(rpy_to_quat_wxyz(0.1, -0.2, 0.7))
    f = rng.normal(0, 40, (4, 3))
    legs, three = np.zeros((4, 3)), np.zeros(3)
    tau = np.empty(12)
    leg_torques(np.ones(4, bool), legs, legs, 0.0, np.zeros(4), 1.0, rot, three, three, three,
                kin.leg_jacobians_base(q), kin.foot_positions_base(q), legs, legs, three, three, f, tau,
                np.empty((4, 3)))
    eps = 1e-6
    for leg in range(4):
        fd = np.zeros(3)
        for j in range(3):
            dq = np.zeros(12)
            dq[3 * leg + j] = eps
            p_plus = rot @ kin.foot_positions_base(q + dq)[leg]
            p_minus = rot @ kin.foot_positions_base(q - dq)[leg]
            fd[j] = -f[leg] @ (p_plus - p_minus) / (2 * eps)
        np.testing.assert_allclose(tau[3 * leg:3 * leg + 3], fd, rtol=1e-6, atol=1e-6)


def test_swing_torques_track_the_reference_in_the_base_frame(kin: RobotKinematics) -> None:
    """A swing leg gets eq. 2.21 on its Bezier reference moved into the (moving, rotating) base frame."""
    rng = np.random.default_rng(4)
    q = np.tile([0.0, 0.9, -1.8], 4)
    jac, feet_b = kin.leg_jacobians_base(q), kin.foot_positions_base(q)
    rot = quat_wxyz_to_matrix(rpy_to_quat_wxyz(0.05, 0.1, -0.4))
    pos, vel, omega = np.array([0.3, 0.1, 0.3]), np.array([0.4, -0.1, 0.05]), np.array([0.2, -0.3, 0.5])
    start, end = rng.normal(0, 0.2, (4, 3)), rng.normal(0, 0.2, (4, 3))
    progress, feet_vel_b = rng.uniform(0, 1, 4), rng.normal(0, 0.3, (4, 3))
    kp, kd = np.array([400.0, 500.0, 600.0]), np.array([8.0, 9.0, 10.0])
    tau, foot_des = np.empty(12), np.empty((4, 3))
    leg_torques(np.zeros(4, bool), start, end, 0.08, progress, 0.15, rot, pos, vel, omega, jac, feet_b, feet_vel_b,
                np.zeros((4, 3)), kp, kd, np.zeros((4, 3)), tau, foot_des)
    p_ref, v_ref = swing_reference(start, end, 0.08, progress, 0.15)
    np.testing.assert_allclose(foot_des, p_ref, atol=1e-15)
    for leg in range(4):
        p_des = rot.T @ (p_ref[leg] - pos)
        v_des = rot.T @ (v_ref[leg] - vel) - np.cross(omega, p_des)
        expected = jac[leg].T @ (kp * (p_des - feet_b[leg]) + kd * (v_des - feet_vel_b[leg]))
        np.testing.assert_allclose(tau[3 * leg:3 * leg + 3], expected, rtol=1e-12, atol=1e-12)


def test_task_space_pd_pulls_foot_toward_target(kin: RobotKinematics) -> None:
    q = np.tile([0.0, 0.9, -1.8], 4)
    jac = kin.leg_jacobians_base(q)[0]
    p = kin.foot_positions_base(q)[0]
    target = p + np.array([0.0, 0.0, 0.02])
    tau = task_space_pd_torque(jac, target, p, np.zeros(3), np.zeros(3), np.full(3, 500.0), np.zeros(3))
    # A small joint step along tau moves the foot toward the target (gradient direction).
    q2 = q.copy()
    q2[0:3] += 1e-4 * tau
    assert np.linalg.norm(kin.foot_positions_base(q2)[0] - target) < np.linalg.norm(p - target)


@pytest.mark.parametrize("rate_hz, every", [(500.0, 2), (250.0, 4), (1000.0, 1), (5000.0, 1), (300.0, 3)])
def test_the_mpc_solves_at_the_profiles_rate(rate_hz: float, every: int) -> None:
    """mpc.rate_hz in whole 1 ms ticks: 1/(rate·dt) rounded, at least every tick (test_run_mpc_cli counts a run's
    solves); an explicit mpc_every (run-mpc's --mpc-rate) wins."""
    import dataclasses

    from quadcal.control.locomotion import LocomotionController

    base = load_profile("a1").profile
    profile = dataclasses.replace(base, mpc=dataclasses.replace(base.mpc, rate_hz=rate_hz))
    ctrl = LocomotionController(profile, 1e-3, use_wheels=False)
    assert ctrl.mpc_every == every
    assert LocomotionController(profile, 1e-3, use_wheels=False, mpc_every=7).mpc_every == 7  # --mpc-rate's
