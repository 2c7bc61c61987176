"""`quadcal identify-actuators`: the plan without a backend, and one joint end to end on the realistic simulator
(seed 7; the README's figures use 2001–2003). The simulated robot's compute charge is switched off
(`timing.compute: none`): charged as measured, this process's compute time on a loaded machine would add
milliseconds to the latency being graded. The windows are the issue's targets (Coulomb friction and strength 10 %,
viscous friction 20 %, latency 0.5 ms)."""

from __future__ import annotations

import json

import pytest

from quadcal.cli.main import main
from quadcal.experiments.identify_actuators import IdentifyActuatorsParams, plan
from quadcal.profile import load_profile


def test_plan_prints_the_plan_and_opens_no_backend(capsys):
    with pytest.raises(SystemExit) as info:
        main(["identify-actuators", "--plan", "--joint", "FL_thigh", "--speed", "1", "--speed", "2",
              "--backend", "hardware"])  # no robot answers here: a backend opened would fail
    out = capsys.readouterr().out
    assert info.value.code == 0
    lines = out.strip().splitlines()
    assert all(line.startswith("FL_thigh") for line in lines[:-1])
    assert sum("sweep" in line for line in lines) == 2 and sum("torque step" in line for line in lines) == 4
    total = sum(d for _, _, d in plan(IdentifyActuatorsParams(joints=("FL_thigh",), speeds_rad_s=(1.0, 2.0)), ()))
    assert lines[-1] == f"total {total:.1f} s of robot clock"


def test_all_joints_fit_the_issues_five_minutes():
    """12 joints and both wheels (the default speeds and range) within the issue's 5 minutes of robot clock."""
    assert sum(d for _, _, d in plan(IdentifyActuatorsParams(), ("roll", "pitch"))) <= 300.0


def test_bad_joint_and_range_are_usage_errors(capsys, write_yaml):
    narrow = write_yaml("narrow.yaml", "inherits: a1_rw\nname: narrow\nlimits:\n  hip_rad: [-0.2, 0.2]\n")
    for argv, needle in ((["--joint", "FR_knee"], "--joint"),
                         (["--profile", str(narrow), "--joint", "FR_hip", "--plan"], "--half-range")):
        with pytest.raises(SystemExit) as info:
            main(["identify-actuators", *argv])
        err = capsys.readouterr().err
        assert info.value.code == 2 and err.count("\n") == 1 and needle in err, err


def test_identify_one_joint_on_the_realistic_simulator(capsys, tmp_path, write_yaml):
    profile = write_yaml("no_compute.yaml", "inherits: a1_rw\nname: no_compute\n"
                                            "simulation:\n  timing:\n    compute: none\n")
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as info:
        main(["identify-actuators", "--profile", str(profile), "--sim", "realistic", "--seed", "7",
              "--joint", "RL_calf", "--out", str(out), "--json", "--quiet"])
    captured = capsys.readouterr()
    assert info.value.code == 0, captured.err
    m = json.loads(captured.out)["metrics"]
    assert m["failure"] is None
    strength, truth = m["motor_strength"]["RL_calf"], m["motor_strength_true"]["RL_calf"]
    assert abs(strength["value"] / truth - 1.0) <= 0.10
    coulomb = m["coulomb_friction_nm"]["RL_calf"]
    assert abs(coulomb["value"] / m["coulomb_friction_nm_true"]["RL_calf"] - 1.0) <= 0.10
    viscous = m["viscous_friction_nm_s_per_rad"]["RL_calf"]
    assert abs(viscous["value"] / m["viscous_friction_nm_s_per_rad_true"]["RL_calf"] - 1.0) <= 0.20
    assert abs(m["latency_s"]["RL_calf"]["value"] - m["latency_s_true"]) <= 0.5e-3
    assert (out / "identify_actuators_friction.png").is_file()
    written = load_profile(out / "calibrated_profile.yaml").profile
    assert written.simulation.joint_actuators.coulomb_friction_nm == pytest.approx(coulomb["value"])
    assert written.simulation.joint_actuators.strength_scale_range == pytest.approx((strength["value"],) * 2)
    assert written.simulation.timing.compute == "none"  # inherited
    assert "95 % interval" in written.provenance["simulation.joint_actuators.coulomb_friction_nm"]


def test_spin_down_recovers_the_bearing_friction(capsys, tmp_path, write_yaml):
    """Both a1_rw wheels coast together (about 16 s of robot clock): each bearing friction within the issue's 15 %
    and inside its interval; the profile gets their mean."""
    profile = write_yaml("no_compute.yaml", "inherits: a1_rw\nname: no_compute\n"
                                            "simulation:\n  timing:\n    compute: none\n")
    out = tmp_path / "wheels"
    with pytest.raises(SystemExit) as info:
        main(["identify-actuators", "--profile", str(profile), "--sim", "realistic", "--seed", "7",
              "--wheel", "roll", "--wheel", "pitch", "--out", str(out), "--json", "--quiet"])
    captured = capsys.readouterr()
    assert info.value.code == 0, captured.err
    m = json.loads(captured.out)["metrics"]
    assert m["joints"] == [] and m["wheels"] == ["roll", "pitch"]
    for wheel in ("roll", "pitch"):
        est, truth = m["bearing_friction_nm"][wheel], m["bearing_friction_nm_true"][wheel]
        assert abs(est["value"] / truth - 1.0) <= 0.15, wheel
        assert est["lo"] <= truth <= est["hi"], wheel
    written = load_profile(out / "calibrated_profile.yaml").profile
    mean = (m["bearing_friction_nm"]["roll"]["value"] + m["bearing_friction_nm"]["pitch"]["value"]) / 2
    assert written.simulation.wheel_motors.bearing_friction_nm == pytest.approx(mean)
