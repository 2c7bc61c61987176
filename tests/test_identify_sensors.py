"""`quadcal identify-sensors` end to end on the realistic simulator (seeds 7 and 8; the README's figures use
2001–2010). A 30 s record: short enough for the suite, long enough that the white-noise terms the issue grades
(within 10 %) have intervals of about ±1 %, so a wrong unit, period or pooling fails here."""

from __future__ import annotations

import json
import math

import pytest

from quadcal.cli.main import main
from quadcal.profile import load_profile

AXES = ("x", "y", "z")


def _run(capsys, *args: str) -> dict:
    with pytest.raises(SystemExit) as info:
        main(["identify-sensors", "--sim", "realistic", "--json", "--quiet", *args])
    captured = capsys.readouterr()
    assert info.value.code == 0, captured.err
    return json.loads(captured.out)["metrics"]


def test_identify_sensors_recovers_the_simulated_imu_and_encoders(capsys, tmp_path):
    out = tmp_path / "run"
    m = _run(capsys, "--seed", "7", "--duration", "30", "--out", str(out))
    assert m["failure"] is None
    for name, unit in (("gyro", "rad_s"), ("acc", "m_s2")):
        density = m[f"{name}_noise_density_{unit}_per_sqrt_hz"]
        truth = m[f"{name}_noise_density_{unit}_per_sqrt_hz_true"]
        bias, bias_true = m[f"{name}_bias_{unit}"], m[f"{name}_bias_{unit}_true"]
        for axis in AXES:
            assert abs(density[axis]["value"] / truth[axis] - 1.0) <= 0.10, (name, axis)
            sigma = (bias[axis]["hi"] - bias[axis]["lo"]) / (2 * 1.96)
            assert abs(bias[axis]["value"] - bias_true[axis]) <= 3 * sigma, (name, axis)
        # the density is σ √τ₀: the per-sample σ the profile holds is density / √(control period)
        assert m[f"{name}_noise_std_{unit}"]["x"]["value"] == pytest.approx(
            density["x"]["value"] / math.sqrt(m["control_dt_s"]))
    drift = m["yaw_drift_rad_s"]
    assert abs(drift["value"] - m["yaw_drift_rad_s_true"]) <= 3 * (drift["hi"] - drift["lo"]) / (2 * 1.96)
    for section, keys in m["profile"].items():
        for key in ("gyro_noise_std_rad_s", "acc_noise_std_m_s2", "velocity_noise_std_rad_s",
                    "torque_noise_std_nm"):
            if key in keys:
                truth = m["profile_true"][section][key]
                assert abs(keys[key]["value"] / truth - 1.0) <= 0.10, key
                assert keys[key]["lo"] <= keys[key]["value"] <= keys[key]["hi"]
    assert (out / "identify_sensors_allan.png").is_file()

    written = load_profile(out / "calibrated_profile.yaml")
    sim = written.profile.simulation
    assert sim.imu.gyro_noise_std_rad_s == pytest.approx(m["profile"]["imu"]["gyro_noise_std_rad_s"]["value"])
    assert sim.encoders.torque_noise_std_nm == pytest.approx(m["profile"]["encoders"]["torque_noise_std_nm"]["value"])
    assert sim.imu.filter_gain_per_s == load_profile("a1_rw").profile.simulation.imu.filter_gain_per_s  # inherited
    prov = written.profile.provenance
    assert prov["command"] == "identify-sensors"
    assert "95 % interval" in prov["simulation.imu.gyro_noise_std_rad_s"]

    # The fitted profile run back through the simulator (another seed) reproduces the statistics it was fitted to.
    again = _run(capsys, "--profile", str(out / "calibrated_profile.yaml"), "--seed", "8", "--duration", "20",
                 "--out", str(tmp_path / "again"))
    for section, key in (("imu", "gyro_noise_std_rad_s"), ("imu", "acc_noise_std_m_s2"),
                         ("encoders", "velocity_noise_std_rad_s"), ("encoders", "torque_noise_std_nm")):
        first, second = m["profile"][section][key], again["profile"][section][key]
        assert abs(second["value"] / first["value"] - 1.0) <= 0.05, key


def test_identify_sensors_refuses_a_short_duration(capsys):
    with pytest.raises(SystemExit) as info:
        main(["identify-sensors", "--duration", "5"])
    err = capsys.readouterr().err
    assert info.value.code == 2
    assert err.count("\n") == 1 and "--duration" in err
