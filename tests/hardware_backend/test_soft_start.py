"""The hardware soft start ramps the joint gains, not the feed-forward torques: a standing robot under the
convex MPC (stance legs all feed-forward, −Jᵀf) is carried from the first tick (test_trot_agreement runs the
stand over the emulator against MuJoCo, which has no soft start). Ramping the feed-forward let the robot sag
for the first second: peak pitch ×5 and the wheels spun ×3 faster to catch the body."""

from __future__ import annotations

import dataclasses

import numpy as np

from quadcal.robot import Command
from quadcal.backends.hardware.backend import null_sensor_state
from quadcal.profile import load_profile
from quadcal.safety import SafetyLayer


def test_soft_start_ramps_gains_and_passes_feed_forward(hw_profile):
    profile = load_profile(hw_profile()).profile
    layer = SafetyLayer(profile, soft_start_s=1.0)
    standing = null_sensor_state(profile)
    q = standing.q_joint_rad
    cmd = Command.joint_pd(q + 0.1, 40.0, 1.0, 2)
    cmd.tau_joint_nm[:] = np.array([1.0, -4.0, 8.0] * 4)
    cmd.tau_wheel_nm[:] = [0.5, -0.5]
    for t_s, fraction in ((0.0, 0.0), (0.25, 0.25), (2.0, 1.0)):
        out = layer.filter(cmd, dataclasses.replace(standing, t_s=t_s))
        np.testing.assert_allclose(out.kp_nm_per_rad, fraction * 40.0)
        np.testing.assert_allclose(out.kd_nm_s_per_rad, fraction * 1.0)
        np.testing.assert_allclose(out.tau_joint_nm, cmd.tau_joint_nm)
        np.testing.assert_allclose(out.tau_wheel_nm, cmd.tau_wheel_nm)
