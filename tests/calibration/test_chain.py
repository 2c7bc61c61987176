"""Calibrations compose: calibrate-feet, then calibrate-com from its profile, then excite-inertia from that one;
the last file carries all three results (each equal to its run's summary), inherits the chain by relative
paths, loads after the folder is moved, and names the earlier calibrations. `quadcal log compare` of two
calibration runs puts their estimates with their 95 % intervals side by side. Ideal plant, short settings: the
chain's mechanics, not its accuracy (graded on the realistic robot elsewhere)."""

from __future__ import annotations

import json
import shutil

import pytest
import yaml

from quadcal.cli.main import main
from quadcal.profile import load_profile
from quadcal.record.estimates import Estimate, estimates
from quadcal.robot import LEG_NAMES


def _run(capsys, *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as info:
        main(list(args))
    captured = capsys.readouterr()
    return info.value.code, captured.out, captured.err


def _metrics(capsys, *args: str) -> dict:
    code, out, err = _run(capsys, *args, "--json", "--quiet")
    assert code == 0, err
    return json.loads(out)["metrics"]


def test_feet_then_com_then_inertia(capsys, tmp_path):
    root = tmp_path / "robot"
    feet = _metrics(capsys, "calibrate-feet", "--sim", "ideal", "--average-s", "0.2", "--out", str(root / "feet"))
    feet_profile = str(root / "feet" / "calibrated_profile.yaml")
    com = _metrics(capsys, "calibrate-com", "--sim", "ideal", "--profile", feet_profile,
                   "--sim-payload", "1.5", "0.03", "-0.02", "0.02", "--tolerance-mm", "6", "--bounds-mm", "-24", "24",
                   "--t-thres", "0.3", "--tilt-deg", "8", "--out", str(root / "com"))
    assert com["contact_force_source"] == "foot sensor calibration"  # the CoM height used the calibrated pads
    inertia = _metrics(capsys, "excite-inertia", "--sim", "ideal", "--profile",
                       str(root / "com" / "calibrated_profile.yaml"), "--sim-payload", "1.5", "0.03", "-0.02", "0.02",
                       "--axis", "x", "--cycles", "4", "--out", str(root / "inertia"))

    moved = shutil.move(str(root), tmp_path / "elsewhere")  # the three run folders, e.g. to the robot's laptop
    last = load_profile(f"{moved}/inertia/calibrated_profile.yaml").profile
    ff = last.sensors.foot_force
    assert list(ff.scale_raw_per_n) == pytest.approx([feet["foot_scale_raw_per_n"][n] for n in LEG_NAMES], rel=1e-8)
    assert list(ff.offset_raw) == pytest.approx([feet["foot_offset_raw"][n] for n in LEG_NAMES], rel=1e-8, abs=1e-9)
    assert last.mass_properties.com_offset_in_base_m == pytest.approx(
        [com["com_offset_in_base_m"][a] for a in "xyz"], rel=1e-8)
    # the axis excited is the estimate; the others keep what the input profile believed
    assert last.mass_properties.inertia_kgm2 == pytest.approx(
        [inertia["inertia_estimate_kgm2"]["x"], inertia["inertia_believed_kgm2"]["y"],
         inertia["inertia_believed_kgm2"]["z"]], rel=1e-8)
    assert last.name == "a1_rw_calibrated"
    assert last.provenance["command"] == "excite-inertia"
    earlier = last.provenance["earlier"].split(" ← ")
    assert [e.split()[0] for e in earlier] == ["calibrate-com", "calibrate-feet"]

    chain = [yaml.safe_load((moved / step / "calibrated_profile.yaml").read_text())["inherits"]
             for step in ("inertia", "com", "feet")]
    assert chain == ["../com/calibrated_profile.yaml", "../feet/calibrated_profile.yaml", "a1_rw"]
    again = load_profile(moved / "inertia" / "calibrated_profile.yaml").profile  # round trip: the same values
    assert again.mass_properties == last.mass_properties and again.sensors == last.sensors


def test_compare_shows_estimates_with_intervals(capsys, tmp_path):
    runs = []
    for seed in ("1", "2"):
        out = tmp_path / f"inertia_{seed}"
        runs.append(_metrics(capsys, "excite-inertia", "--sim", "ideal", "--axis", "x", "--cycles", "4",
                             "--seed", seed, "--out", str(out)))
    code, text, err = _run(capsys, "log", "compare", str(tmp_path / "inertia_1"), str(tmp_path / "inertia_2"))
    assert code == 0, err
    row = next(line for line in text.splitlines() if line.startswith("estimate.inertia_kgm2.x"))
    for m in runs:
        low, high = m["inertia_interval95_kgm2"]["x"]
        assert f"{m['inertia_estimate_kgm2']['x']:.5g} [{low:.5g}, {high:.5g}]" in row
    code, out, err = _run(capsys, "log", "compare", str(tmp_path / "inertia_1"), str(tmp_path / "inertia_2"), "--json")
    assert code == 0, err
    rows = {r["key"]: r for r in json.loads(out)["rows"] if r["section"] == "estimate"}
    assert set(rows) == {"inertia_kgm2.x"}
    x = rows["inertia_kgm2.x"]
    assert x["values"] == [{"estimate": m["inertia_estimate_kgm2"]["x"],
                            "interval95": m["inertia_interval95_kgm2"]["x"]} for m in runs]
    (lo1, hi1), (lo2, hi2) = (m["inertia_interval95_kgm2"]["x"] for m in runs)
    assert x["overlaps_first"] == [None, lo1 <= hi2 and lo2 <= hi1]
    assert ("intervals overlap" if x["overlaps_first"][1] else "intervals disjoint") in row


def test_estimates_pair_each_value_with_its_interval():
    metrics = {"com_estimate_m": {"x": 0.01, "y": -0.002, "z": 0.03},
               "com_interval95_m": {"x": [0.009, 0.011], "y": [-0.003, -0.001], "z": None},  # height not measured
               "foot_scale_raw_per_n": {"FR": 5.0}, "foot_scale_interval95": {"FR": [4.9, 5.1]},
               "inertia_estimate_kgm2": {}, "probes": 12}
    got = estimates(metrics)
    assert got == {"com_m.x": Estimate(0.01, 0.009, 0.011), "com_m.y": Estimate(-0.002, -0.003, -0.001),
                   "com_m.z": Estimate(0.03, None, None), "foot_scale_raw_per_n.FR": Estimate(5.0, 4.9, 5.1)}
    assert Estimate(1.0, 0.0, 2.0).overlaps(Estimate(3.0, 2.0, 4.0)) is True  # touching counts
    assert Estimate(1.0, 0.0, 1.9).overlaps(Estimate(3.0, 2.0, 4.0)) is False
    assert got["com_m.z"].overlaps(got["com_m.x"]) is None
