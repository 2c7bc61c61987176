"""The standing start on flat ground, for every simulated start (experiments and the emulator).

With a stance q, the base at height h = −min_i z_i(q) + r_foot above a surface puts the lowest foot sphere on
it, where z_i is foot i's centre in the base frame (level base); the standing start uses the profile's stand
pose and the ground z = 0, plus a clearance.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from quadcal.robot import StartPose
from quadcal.profile import Profile

if TYPE_CHECKING:
    from quadcal.model.kinematics import RobotKinematics

FOOT_RADIUS_M = 0.02  # the foot spheres of models/a1.xml
DROP_ATTITUDE_RANGE_RAD = (-1.2, 1.2)  # the roll and pitch a drop may start from (drop-test, the emulator's drop)


def base_height_m(kin: "RobotKinematics", q_joint_rad: np.ndarray) -> float:
    """Height of a level base above the surface its lowest foot sphere rests on, in stance q."""
    return float(-kin.foot_positions_base(q_joint_rad)[:, 2].min() + FOOT_RADIUS_M)


def standing_start(profile: Profile, clearance_m: float = 0.0) -> StartPose:
    """Level, in the profile's stand pose, the lowest foot `clearance_m` above flat ground."""
    from quadcal.model.kinematics import RobotKinematics

    q = np.tile(profile.gains.stand_q_rad, 4)
    height_m = base_height_m(RobotKinematics(profile), q) + clearance_m
    return StartPose(base_pos_world_m=(0.0, 0.0, height_m), q_joint_rad=tuple(q))
