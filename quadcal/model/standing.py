"""The standing start on flat ground, for every simulated start (experiments and the emulator).

With the profile's stand pose q_s, the base at height h = −min_i z_i(q_s) + r_foot + clearance puts the lowest
foot sphere clearance above the ground z = 0, where z_i is foot i's centre in the base frame (level base).
"""

from __future__ import annotations

import numpy as np

from quadcal.backends.base import StartPose
from quadcal.profile import Profile

FOOT_RADIUS_M = 0.02  # the foot spheres of models/a1.xml


def standing_start(profile: Profile, clearance_m: float = 0.0) -> StartPose:
    """Level, in the profile's stand pose, the lowest foot `clearance_m` above flat ground."""
    from quadcal.model.kinematics import RobotKinematics

    q = np.tile(profile.gains.stand_q_rad, 4)
    height_m = -RobotKinematics(profile).foot_positions_base(q)[:, 2].min() + FOOT_RADIUS_M + clearance_m
    return StartPose(base_pos_world_m=(0.0, 0.0, float(height_m)), q_joint_rad=tuple(q))
