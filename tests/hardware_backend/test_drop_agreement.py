"""The drop test over the emulator (UDP + CAN, the robot held and let go) gives the MuJoCo backend's metrics."""

from __future__ import annotations

import json

import pytest

REL_TOL = 0.05


def test_drop_test_over_the_emulator_agrees_with_mujoco(cli, hw, hw_profile, emulator, tmp_path, write_yaml):
    # every answer waited for: the emulator takes about a period here. Its robot is the ideal plant, whose wheel
    # motors have no back-EMF limit: the profile says so, since a client's bound takes the robot's motor model
    # from it (quadcal.experiments.drop_test.bound_no_load_speed_rad_s)
    path = write_yaml("ideal_robot.yaml", f"inherits: {hw_profile(reply_wait_ms=10.0)}\n"
                                          "simulation: {wheel_motors: {no_load_speed_rad_s: null}}\n")
    code, out, err = cli(["drop-test", "--profile", str(path), "--sim", "ideal", "--json", "--out",
                          str(tmp_path / "mujoco")])
    assert code == 0, err
    sim = json.loads(out)["metrics"]
    em = emulator(path, "--start", "drop", "--height", "0.5", "--pitch", "0.6", "--release-after", "1.2")
    code, out, err = cli(["drop-test", *hw.hardware_args(path, em, tmp_path / "hardware"), "--json"])
    em.stop()
    assert code == 0, err
    real = json.loads(out)["metrics"]
    assert real["bound_no_load_speed_rad_s"] is None and sim["bound_no_load_speed_rad_s"] is None
    assert real["fraction_of_limit"]["pitch"] == pytest.approx(sim["fraction_of_limit"]["pitch"], rel=REL_TOL)
    assert real["touchdown_attitude_error_rad"]["pitch"] == pytest.approx(
        sim["touchdown_attitude_error_rad"]["pitch"], rel=REL_TOL)
    assert real["fall_time_s"] == pytest.approx(sim["fall_time_s"], rel=REL_TOL)
