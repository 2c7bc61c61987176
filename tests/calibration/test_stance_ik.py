"""Stance IK: the joint angles put the feet where commanded (to 0.1 mm), for shifted and tilted bodies over
planted feet, and a stance out of the joints' reach is refused with the joint's name."""

from __future__ import annotations

import numpy as np
import pytest

from quadcal.calibration.stance import DIAGONALS, StanceKinematics
from quadcal.errors import InputError
from quadcal.model.kinematics import RobotKinematics


@pytest.fixture(scope="module")
def stance(a1_rw_profile_file):
    profile = a1_rw_profile_file.profile
    return StanceKinematics(RobotKinematics(profile), profile)


@pytest.mark.parametrize("shift_m, rpy_rad", [
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ((-0.03, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ((0.025, -0.01, 0.02), (0.0, 0.0, 0.0)),
    ((0.0, 0.0, 0.0), (0.0, 0.17, 0.0)),
    ((0.0, 0.0, 0.0), (-0.17, 0.0, 0.1)),
])
def test_ik_reaches_the_commanded_feet(stance, shift_m, rpy_rad):
    feet = stance.feet_for_body_pose(np.array(shift_m), np.array(rpy_rad))
    q = stance.solve(feet)
    assert np.max(np.abs(stance.kin.foot_positions_base(q) - feet)) < 1e-4


def test_body_pose_keeps_the_feet_on_the_ground(stance):
    """p' = Rᵀ (p − s): moving the body back by s and rotating it puts every foot where it was in the world."""
    shift, rpy = np.array([0.02, -0.01, 0.005]), np.array([0.05, -0.1, 0.2])
    from quadcal.rotations import quat_wxyz_to_matrix, rpy_to_quat_wxyz

    feet = stance.feet_for_body_pose(shift, rpy)
    rot = quat_wxyz_to_matrix(rpy_to_quat_wxyz(*rpy))
    assert np.allclose(feet @ rot.T + shift, stance.p_feet_stand_base_m)


def test_lifted_pair_rises_and_the_support_pair_stays(stance):
    support, lifted = DIAGONALS["FR-RL"]
    feet = stance.feet_for_body_pose(np.zeros(3))
    up = stance.lifted(feet, lifted, 0.04)
    q = stance.solve(up)
    reached = stance.kin.foot_positions_base(q)
    assert np.allclose(reached[list(lifted), 2] - feet[list(lifted), 2], 0.04, atol=1e-4)
    assert np.allclose(reached[list(support)], feet[list(support)], atol=1e-4)


def test_out_of_range_stance_names_the_joint(stance):
    with pytest.raises(InputError, match="outside its range"):
        stance.solve(stance.feet_for_body_pose(np.array([0.0, 0.0, -0.17])))
