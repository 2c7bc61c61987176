"""Leg IK reaches its targets; the compiled per-tick kinematics match Pinocchio; rotation conventions (ZYX
rpy, (w, x, y, z) quaternions) match scipy."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from quadcal.model.kinematics import RobotKinematics
from quadcal.rotations import cross, quat_wxyz_to_matrix, quat_wxyz_to_rpy, rpy_to_quat_wxyz


@pytest.fixture(scope="module", params=["a1", "a1_rw"])
def kin_and_profile(request):
    from quadcal.profile import load_profile

    profile = load_profile(request.param).profile
    return RobotKinematics(profile), profile


def _ranges(profile):
    lim = profile.limits
    lo = np.array([lim.hip_rad[0], lim.thigh_rad[0], lim.calf_rad[0]] * 4)
    hi = np.array([lim.hip_rad[1], lim.thigh_rad[1], lim.calf_rad[1]] * 4)
    return lo, hi


def test_leg_ik_reaches_random_targets_from_stand(kin_and_profile):
    kin, profile = kin_and_profile
    stand = np.tile(profile.gains.stand_q_rad, 4)
    lo, hi = _ranges(profile)
    rng = np.random.default_rng(11)
    for _ in range(20):
        q_true = np.clip(stand + rng.uniform(-0.35, 0.35, 12), lo + 0.05, hi - 0.05)
        target = kin.foot_positions_base(q_true)
        q = kin.leg_ik(target, stand)
        err = np.abs(kin.foot_positions_base(q) - target).max()
        assert err < 1e-4, err
    # the stand pose itself is a fixed point
    np.testing.assert_allclose(kin.leg_ik(kin.foot_positions_base(stand), stand), stand, atol=1e-12)


def test_leg_ik_moves_only_the_leg_whose_target_moved(kin_and_profile):
    kin, profile = kin_and_profile
    stand = np.tile(profile.gains.stand_q_rad, 4)
    target = kin.foot_positions_base(stand)
    target[2] += np.array([0.03, -0.02, 0.04])  # RR foot
    q = kin.leg_ik(target, stand)
    assert np.abs(kin.foot_positions_base(q) - target).max() < 1e-4
    moved = np.abs(q - stand) > 1e-9
    assert moved[6:9].any() and not moved[:6].any() and not moved[9:].any()


def test_leg_ik_unreachable_raises(kin_and_profile):
    kin, profile = kin_and_profile
    stand = np.tile(profile.gains.stand_q_rad, 4)
    target = kin.foot_positions_base(stand)
    target[0, 2] -= 1.0  # a metre below: the leg is 0.4 m long
    with pytest.raises(ValueError, match="did not converge"):
        kin.leg_ik(target, stand)


angles = st.floats(-np.pi + 1e-6, np.pi - 1e-6)
pitches = st.floats(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3)


@settings(max_examples=200, deadline=None)
@given(angles, pitches, angles)
def test_rpy_quaternion_round_trip_and_scipy(roll, pitch, yaw):
    quat = rpy_to_quat_wxyz(roll, pitch, yaw)
    assert np.linalg.norm(quat) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(quat_wxyz_to_rpy(quat), [roll, pitch, yaw], atol=1e-7)
    # R = Rz(yaw) Ry(pitch) Rx(roll): scipy's intrinsic ZYX
    ref = Rotation.from_euler("ZYX", [yaw, pitch, roll])
    x, y, z, w = ref.as_quat()
    ref_wxyz = np.array([w, x, y, z])
    assert min(np.abs(quat - ref_wxyz).max(), np.abs(quat + ref_wxyz).max()) < 1e-12
    np.testing.assert_allclose(quat_wxyz_to_matrix(quat), ref.as_matrix(), atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4))
def test_quat_to_matrix_matches_scipy(values):
    q = np.array(values)
    if np.linalg.norm(q) < 1e-3:
        return
    q /= np.linalg.norm(q)
    rot = quat_wxyz_to_matrix(q)
    ref = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()  # scipy is scalar-last
    np.testing.assert_allclose(rot, ref, atol=1e-12)
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(rot) == pytest.approx(1.0, abs=1e-12)
    # away from gimbal lock (|pitch| = pi/2, where roll and yaw are not separable), rpy reproduces the rotation
    if abs(rot[2, 0]) < 1.0 - 1e-6:
        np.testing.assert_allclose(quat_wxyz_to_matrix(rpy_to_quat_wxyz(*quat_wxyz_to_rpy(q))), rot, atol=1e-9)


def test_rotation_direction_convention():
    """A positive pitch turns the base x axis downward (nose down) and a positive roll lifts the left side."""
    x_axis = quat_wxyz_to_matrix(rpy_to_quat_wxyz(0.0, 0.3, 0.0))[:, 0]
    assert x_axis[2] == pytest.approx(-np.sin(0.3))
    y_axis = quat_wxyz_to_matrix(rpy_to_quat_wxyz(0.3, 0.0, 0.0))[:, 1]
    assert y_axis[2] == pytest.approx(np.sin(0.3))


def test_compiled_leg_state_equals_pinocchio(kin_and_profile):
    """The per-tick kinematics (compiled from the model's placements) agree with Pinocchio's own FK, frame
    Jacobians and CoM over the joint ranges."""
    kin, profile = kin_and_profile
    lo, hi = _ranges(profile)
    rng = np.random.default_rng(11)
    for _ in range(20):
        q = rng.uniform(lo, hi)
        feet, jac, com = kin.leg_state_base(q)
        np.testing.assert_allclose(feet, kin.foot_positions_base(q), atol=1e-14)
        np.testing.assert_allclose(jac, kin.leg_jacobians_base(q), atol=1e-14)
        np.testing.assert_allclose(com, kin.com_base(q), atol=1e-14)


def test_cross_equals_numpy_for_one_pair_and_for_rows():
    rng = np.random.default_rng(12)
    a, b = rng.normal(size=3), rng.normal(size=3)
    np.testing.assert_array_equal(cross(a, b), np.cross(a, b))
    rows_a, rows_b = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    np.testing.assert_allclose(cross(rows_a, rows_b), np.cross(rows_a, rows_b), rtol=0, atol=1e-15)
