"""The hardware soft start ramps the joint gains, not the feed-forward torques: a standing robot under the
convex MPC (stance legs all feed-forward, −Jᵀf) is carried from the first tick, so the MPC stand over the
emulator matches the MuJoCo backend (which has no soft start). Ramping the feed-forward let the robot sag for
the first second: peak pitch ×5 and the wheels spun ×3 faster to catch the body."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from quadcal.backends.base import Command
from quadcal.backends.hardware.backend import null_sensor_state
from quadcal.profile import load_profile
from quadcal.safety import SafetyLayer

REL_TOL = 0.10  # a few replies late under load put a tick's delay into the emulator run
STAND = ["run-mpc", "--duration", "0.6", "--speed", "0", "0", "0", "--json"]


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


def test_mpc_stand_over_the_emulator_agrees_with_mujoco(cli, hw, hw_profile, emulator, tmp_path):
    path = hw_profile()
    code, out, err = cli([*STAND, "--profile", str(path), "--out", str(tmp_path / "mujoco")])
    assert code == 0, err
    sim = json.loads(out)["metrics"]
    em = emulator(path, "--start", "stand")
    code, out, err = cli([*STAND, *hw.hardware_args(path, em, tmp_path / "hardware")])
    em.stop()
    assert code == 0, err
    real = json.loads(out)["metrics"]
    assert not sim["fell"] and not real["fell"]
    assert real["wheel_speed_max_rpm"] == pytest.approx(sim["wheel_speed_max_rpm"], rel=REL_TOL)
    assert real["peak_pitch_error_rad"] == pytest.approx(sim["peak_pitch_error_rad"], rel=REL_TOL)
