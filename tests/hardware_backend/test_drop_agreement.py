"""The drop test over the emulator (UDP + CAN, the robot held and let go) gives the MuJoCo backend's metrics."""

from __future__ import annotations

import json

import pytest

REL_TOL = 0.05


def test_drop_test_over_the_emulator_agrees_with_mujoco(cli, hw, hw_profile, emulator, tmp_path):
    path = hw_profile(reply_wait_ms=10.0)  # every answer waited for: the emulator takes about a period here
    code, out, err = cli(["drop-test", "--profile", str(path), "--sim", "ideal", "--json", "--out",
                          str(tmp_path / "mujoco")])
    assert code == 0, err
    sim = json.loads(out)["metrics"]
    em = emulator(path, "--start", "drop", "--height", "0.5", "--pitch", "0.6", "--release-after", "1.2")
    code, out, err = cli(["drop-test", *hw.hardware_args(path, em, tmp_path / "hardware"), "--json"])
    em.stop()
    assert code == 0, err
    real = json.loads(out)["metrics"]
    assert real["fraction_of_limit"]["pitch"] == pytest.approx(sim["fraction_of_limit"]["pitch"], rel=REL_TOL)
    assert real["touchdown_attitude_error_rad"]["pitch"] == pytest.approx(
        sim["touchdown_attitude_error_rad"]["pitch"], rel=REL_TOL)
    assert real["fall_time_s"] == pytest.approx(sim["fall_time_s"], rel=REL_TOL)
