"""`quadcal identify-actuators`: the plan without a backend; one joint and the wheels end to end on the realistic
simulator (seed 7; the README's figures use 2001–2008), and each fitted profile run back through the simulator
(seed 8), its estimates compared with the first run's by `quadcal log compare`. The simulated robot's compute
charge is switched off (`timing.compute: none`): charged as measured, this process's compute time on a loaded
machine would add milliseconds to the latency being graded. The windows are the issue's targets (Coulomb friction
and strength 10 %, viscous friction 20 %, latency 0.5 ms, bearing friction 15 %)."""

from __future__ import annotations

import json

import pytest

from quadcal.cli.main import main
from quadcal.experiments.identify_actuators import IdentifyActuatorsParams, current_steps, plan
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
    steps = current_steps(load_profile("a1_rw").profile)
    total = sum(d for _, _, d in plan(IdentifyActuatorsParams(joints=("FL_thigh",), speeds_rad_s=(1.0, 2.0)), (),
                                      steps, 1e-3))
    assert lines[-1] == f"total {total:.1f} s of robot clock"


def test_all_joints_fit_the_issues_five_minutes():
    """12 joints and both wheels (the default speeds and range) within the issue's 5 minutes of robot clock."""
    a1_rw = load_profile("a1_rw").profile
    rows = plan(IdentifyActuatorsParams(), ("roll", "pitch"), current_steps(a1_rw), a1_rw.control.control_dt_s)
    assert sum(d for _, _, d in rows) <= 300.0


def test_bad_joint_and_range_are_usage_errors(capsys, write_yaml):
    narrow = write_yaml("narrow.yaml", "inherits: a1_rw\nname: narrow\nlimits:\n  hip_rad: [-0.2, 0.2]\n")
    for argv, needle in ((["--joint", "FR_knee"], "--joint"),
                         (["--profile", str(narrow), "--joint", "FR_hip", "--plan"], "--half-range")):
        with pytest.raises(SystemExit) as info:
            main(["identify-actuators", *argv])
        err = capsys.readouterr().err
        assert info.value.code == 2 and err.count("\n") == 1 and needle in err, err


def _identify(capsys, profile, seed: int, out, *selection: str) -> dict:
    """The realistic simulator's identify-actuators metrics (exit 0 asserted)."""
    with pytest.raises(SystemExit) as info:
        main(["identify-actuators", "--profile", str(profile), "--sim", "realistic", "--seed", str(seed), *selection,
              "--out", str(out), "--json", "--quiet"])
    captured = capsys.readouterr()
    assert info.value.code == 0, captured.err
    return json.loads(captured.out)["metrics"]


def _overlaps(capsys, first, second) -> dict[str, bool]:
    """`quadcal log compare FIRST SECOND`: per estimate, whether the second run's interval overlaps the first's."""
    with pytest.raises(SystemExit) as info:
        main(["log", "compare", str(first), str(second), "--json"])
    captured = capsys.readouterr()
    assert info.value.code == 0, captured.err
    return {row["key"]: row["overlaps_first"][1] for row in json.loads(captured.out)["rows"]
            if row["section"] == "estimate"}


def test_identify_one_joint_on_the_realistic_simulator(capsys, tmp_path, write_yaml):
    profile = write_yaml("no_compute.yaml", "inherits: a1_rw\nname: no_compute\n"
                                            "simulation:\n  timing:\n    compute: none\n")
    out = tmp_path / "run"
    m = _identify(capsys, profile, 7, out, "--joint", "RL_calf")
    assert m["failure"] is None
    strength, truth = m["motor_strength"]["RL_calf"], m["motor_strength_true"]["RL_calf"]
    assert abs(strength["value"] / truth - 1.0) <= 0.10
    coulomb = m["coulomb_friction_nm"]["RL_calf"]
    assert abs(coulomb["value"] / m["coulomb_friction_nm_true"]["RL_calf"] - 1.0) <= 0.10
    viscous = m["viscous_friction_nm_s_per_rad"]["RL_calf"]
    assert abs(viscous["value"] / m["viscous_friction_nm_s_per_rad_true"]["RL_calf"] - 1.0) <= 0.20
    assert abs(m["latency_s"]["RL_calf"]["value"] - m["latency_s_true"]) <= 0.5e-3
    assert (out / "identify_actuators_friction.png").is_file()
    calibrated = out / "calibrated_profile.yaml"
    written = load_profile(calibrated).profile
    assert written.simulation.joint_actuators.coulomb_friction_nm == pytest.approx(coulomb["value"])
    assert written.simulation.joint_actuators.strength_scale_range == pytest.approx((strength["value"],) * 2)
    assert written.simulation.timing.compute == "none"  # inherited
    assert "95 % interval" in written.provenance["simulation.joint_actuators.coulomb_friction_nm"]

    # The fitted profile run back through the simulator (another seed) reproduces the statistics it was fitted
    # to: each estimate's interval overlaps the first run's in `quadcal log compare`. The control: the same
    # profile with a Coulomb friction 5 % off (half the issue's target), which the comparison must catch.
    names = [f"{key}.RL_calf" for key in ("motor_strength", "coulomb_friction_nm", "viscous_friction_nm_s_per_rad",
                                          "latency_s")]
    _identify(capsys, calibrated, 8, tmp_path / "again", "--joint", "RL_calf")
    agree = _overlaps(capsys, out, tmp_path / "again")
    assert all(agree[name] for name in names), agree
    wrong = write_yaml("wrong_friction.yaml", f"inherits: {calibrated}\nname: wrong_friction\nsimulation:\n"
                                              "  joint_actuators:\n"
                                              f"    coulomb_friction_nm: {1.05 * coulomb['value']}\n")
    _identify(capsys, wrong, 8, tmp_path / "wrong", "--joint", "RL_calf")
    off = _overlaps(capsys, out, tmp_path / "wrong")
    assert not off["coulomb_friction_nm.RL_calf"], off


def test_wheels_bearing_friction_and_current_loop(capsys, tmp_path, write_yaml):
    """Both a1_rw wheels together (about 18 s of robot clock): each bearing friction within the issue's 15 % and
    each current-loop bandwidth within 5 % (the lag's discretization, which its interval spans), both inside
    their intervals; the profile gets their means. Run back through the simulator on the roll wheel alone, the
    fitted profile reproduces both profile values."""
    profile = write_yaml("no_compute.yaml", "inherits: a1_rw\nname: no_compute\n"
                                            "simulation:\n  timing:\n    compute: none\n")
    out = tmp_path / "wheels"
    m = _identify(capsys, profile, 7, out, "--wheel", "roll", "--wheel", "pitch")
    assert m["joints"] == [] and m["wheels"] == ["roll", "pitch"]
    for wheel in ("roll", "pitch"):
        est, truth = m["bearing_friction_nm"][wheel], m["bearing_friction_nm_true"][wheel]
        assert abs(est["value"] / truth - 1.0) <= 0.15, wheel
        assert est["lo"] <= truth <= est["hi"], wheel
        est, truth = m["current_bandwidth_rad_s"][wheel], m["current_bandwidth_rad_s_true"][wheel]
        assert abs(est["value"] / truth - 1.0) <= 0.05, wheel
        assert est["lo"] <= truth <= est["hi"], wheel
    calibrated = out / "calibrated_profile.yaml"
    written = load_profile(calibrated).profile.simulation.wheel_motors
    for key in ("bearing_friction_nm", "current_bandwidth_rad_s"):
        mean = (m[key]["roll"]["value"] + m[key]["pitch"]["value"]) / 2
        assert getattr(written, key) == pytest.approx(mean), key
    # the profile holds one value for both wheels: the statistic to reproduce is the profile's (the wheels' mean
    # and its interval), against the roll wheel's own estimate in the run back
    _identify(capsys, calibrated, 8, tmp_path / "again", "--wheel", "roll")
    agree = _overlaps(capsys, out, tmp_path / "again")
    assert agree["profile.wheel_motors.bearing_friction_nm"], agree
    assert agree["profile.wheel_motors.current_bandwidth_rad_s"], agree


def test_a_negative_bearing_friction_is_left_out_of_the_profile(capsys, tmp_path):
    """The ideal plant's wheel has the MJCF's viscous damping, which stops a coasting wheel within the first
    window: the coasts fit a negative friction, which no bearing has. The run ends 0 with the profile written
    without it (keeping the input's value), the reason in the summary and one warning line on stderr."""
    out = tmp_path / "ideal"
    with pytest.raises(SystemExit) as info:
        main(["identify-actuators", "--sim", "ideal", "--wheel", "roll", "--out", str(out), "--json", "--quiet"])
    captured = capsys.readouterr()
    assert info.value.code == 0, captured.err
    m = json.loads(captured.out)["metrics"]
    assert m["bearing_friction_nm"]["roll"]["hi"] < 0.0
    assert "bearing_friction_nm" not in m["profile"]["wheel_motors"]
    assert "wheel_motors.bearing_friction_nm" in m["profile_left_out"]
    warnings = [line for line in captured.err.splitlines() if line.startswith("quadcal: warning: ")]
    assert len(warnings) == 1 and "simulation.wheel_motors.bearing_friction_nm not written" in warnings[0]
    written = load_profile(out / "calibrated_profile.yaml").profile.simulation.wheel_motors
    assert written.bearing_friction_nm == load_profile("a1_rw").profile.simulation.wheel_motors.bearing_friction_nm
    assert written.current_bandwidth_rad_s == pytest.approx(
        m["profile"]["wheel_motors"]["current_bandwidth_rad_s"]["value"])
