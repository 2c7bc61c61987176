"""`quadcal calibrate-feet` end to end on the realistic simulator (seed 7, which the reported figures do not use):
the offsets and scales the sensor model drew are recovered within the issue's 3 %, the calibrated forces at rest
add up to the simulated weight, and the calibrated profile makes the consumers use the sensors; a CoM calibration
written on top of it inherits the foot calibration."""

from __future__ import annotations

import json

import pytest

from quadcal.calibration.calibrated_profile import provenance, write_calibrated_profile
from quadcal.cli.main import main
from quadcal.control.contact_force import ContactForces, ContactForceSource
from quadcal.profile import load_profile
from quadcal.robot import LEG_NAMES


def test_calibrate_feet_recovers_the_drawn_sensors(capsys, tmp_path):
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as info:
        main(["calibrate-feet", "--sim", "realistic", "--seed", "7", "--out", str(out), "--json", "--quiet"])
    captured = capsys.readouterr()
    assert info.value.code == 0, captured.err
    m = json.loads(captured.out)["metrics"]
    assert m["failure"] is None
    for foot in LEG_NAMES:
        true_k, k = m["foot_scale_true"][foot], m["foot_scale_raw_per_n"][foot]
        assert abs(k / true_k - 1.0) <= 0.03, foot
        standing_raw = true_k * m["weight_true_n"] / 4.0  # offsets are graded against the standing reading
        assert abs(m["foot_offset_raw"][foot] - m["foot_offset_true"][foot]) <= 0.03 * standing_raw, foot
        lo, hi = m["foot_scale_interval95"][foot]
        assert lo < k < hi
    assert abs(sum(m["check_forces_n"].values()) / m["weight_true_n"] - 1.0) <= 0.03
    assert (out / "calibrate_feet_lines.png").is_file()

    feet_file = load_profile(out / "calibrated_profile.yaml")
    cal = feet_file.profile.sensors.foot_force
    assert cal.scale_raw_per_n == pytest.approx([m["foot_scale_raw_per_n"][f] for f in LEG_NAMES])
    assert cal.offset_raw == pytest.approx([m["foot_offset_raw"][f] for f in LEG_NAMES])
    assert cal.valid_max_n == pytest.approx([m["foot_max_load_n"][f] for f in LEG_NAMES])
    assert ContactForces(feet_file.profile).source is ContactForceSource.CALIBRATION
    assert feet_file.profile.provenance["identified"] == "sensors.foot_force"

    com_path = tmp_path / "com" / "calibrated.yaml"
    com_file = write_calibrated_profile(
        com_path, feet_file, {"com_offset_in_base_m": [0.001, -0.002, 0.003]},
        provenance("calibrate-com", tmp_path / "com", feet_file, "mass_properties.com_offset_in_base_m", "-",
                   com_path))
    assert com_file.profile.sensors.foot_force == cal
    assert com_file.profile.mass_properties.com_offset_in_base_m == pytest.approx((0.001, -0.002, 0.003))
