"""`quadcal calibrate-com` and `quadcal excite-inertia` end to end on MuJoCo, short: a known payload is found
within the (coarse) tolerance, a short balance check runs, the calibrated profiles load; a CoM beyond the
search bounds ends in one clear line and exit 1. The first and last use the ideal plant (`--sim ideal`): they
check the procedures' mechanics against exact figures; the realistic robot is graded in test_com_noise.py and
test_calibrate_feet_cli.py."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import yaml

from quadcal.cli.main import main
from quadcal.profile import load_profile
from quadcal.resources import data_root

RUN_FILES = ("run.mcap", "summary.json", "report.md", "calibrated_profile.yaml")


def _run(capsys, *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as info:
        main(list(args))
    captured = capsys.readouterr()
    return info.value.code, captured.out, captured.err


def test_calibrate_com_finds_a_known_payload(capsys, tmp_path):
    out = tmp_path / "run"
    code, stdout, stderr = _run(capsys, "calibrate-com", "--sim", "ideal", "--sim-payload", "2", "0.04", "-0.03",
                                "0.03", "--tolerance-mm", "6", "--bounds-mm", "-24", "24", "--t-thres", "0.3",
                                "--tilt-deg", "8", "--verify", "--verify-s", "1.5", "--out", str(out), "--json")
    assert code == 0, stderr
    metrics = json.loads(stdout)["metrics"]
    for name in RUN_FILES:
        assert (out / name).is_file(), name
    assert metrics["failure"] is None
    # Each probe halves a line's 48 mm interval until it is at most 6 mm wide: ⌈log₂(48 / 6)⌉ = 3 probes a line,
    # whichever way the robot tips (quadcal.calibration.bisection), so 2 × 3 in all.
    assert metrics["iterations"] == {"FR-RL": 3, "FL-RR": 3} and metrics["probes"] == 6
    assert metrics["com_error_mm"]["planar"] <= 6.0  # the --tolerance-mm the search narrows to
    assert metrics["com_error_mm"]["z"] <= 5.0
    assert metrics["balance_held_s"] == pytest.approx(1.5, abs=0.01)
    assert set(metrics["com_true_m"]) == set(metrics["com_estimate_m"]) == {"x", "y", "z"}
    assert "calibrated profile:" in stderr
    text = (out / "calibrated_profile.yaml").read_text()
    assert str(tmp_path) not in text and str(data_root()) not in text  # no path of this machine
    moved = shutil.move(out, tmp_path / "elsewhere" / "copied_run")  # e.g. to the robot's laptop
    calibrated = load_profile(Path(moved) / "calibrated_profile.yaml").profile
    offset = metrics["com_offset_in_base_m"]
    assert calibrated.mass_properties.com_offset_in_base_m == pytest.approx([offset[k] for k in "xyz"])
    assert calibrated.wheels == load_profile("a1_rw").profile.wheels  # inherits the shipped a1_rw by name
    assert calibrated.provenance["run_folder"] == "." and calibrated.provenance["input_profile"] == "a1_rw"


def test_calibrate_com_outside_the_bounds_fails_clearly(capsys, tmp_path):
    code, _, stderr = _run(capsys, "calibrate-com", "--sim-payload", "4", "0.12", "0.1", "0",
                           "--tolerance-mm", "2", "--bounds-mm", "-2", "2", "--t-thres", "0.2", "--tilt-deg", "0",
                           "--out", str(tmp_path / "run"))
    assert code == 1
    assert "beyond the search bound" in stderr and "widen --bounds-mm" in stderr
    assert not (tmp_path / "run" / "calibrated_profile.yaml").exists()


def test_excite_inertia_one_axis(capsys, tmp_path):
    """Also from a profile of one's own: the calibrated file beside it inherits it by the relative path, and the
    folder of the two loads after it has moved."""
    out = tmp_path / "run"
    robot = tmp_path / "robot"
    robot.mkdir()
    (robot / "base.yaml").write_text("inherits: a1_rw\nname: base\n")
    code, stdout, stderr = _run(capsys, "excite-inertia", "--sim", "ideal", "--profile", str(robot / "base.yaml"),
                                "--axis", "x",
                                "--cycles", "4", "--out", str(out), "--write-profile",
                                str(robot / "calibrated" / "mine.yaml"), "--json")
    assert code == 0, stderr
    metrics = json.loads(stdout)["metrics"]
    report = (out / "report.md").read_text()
    for method in ("fft", "time_domain"):
        true_kgm2 = metrics["inertia_true_kgm2"]["x"]  # MuJoCo's bodies, not the identification's model
        assert abs(metrics["inertia_estimate_by_method_kgm2"][method]["x"] - true_kgm2) <= 0.05 * true_kgm2  # 5 %
        assert f"| I_x error ≤ 5 % ({method}) | pass |" in report
        assert metrics["fit_r2"][method]["x"] > 0.99
    assert metrics["actuator_by_axis"] == {"x": "legs"}
    assert (out / "excite_inertia_fit.png").is_file()
    assert not Path(out / "calibrated_profile.yaml").exists()
    written = yaml.safe_load((robot / "calibrated" / "mine.yaml").read_text())
    assert written["inherits"] == "../base.yaml" and written["provenance"]["run_folder"] == "../../run"
    moved = Path(shutil.move(robot, tmp_path / "elsewhere" / "robot2"))
    calibrated = load_profile(moved / "calibrated" / "mine.yaml").profile
    assert calibrated.name == "base_calibrated"
    assert calibrated.mass_properties.inertia_kgm2[0] == pytest.approx(
        metrics["inertia_estimate_kgm2"]["x"])
    assert metrics["estimate_method"] == "time_domain"
    assert metrics["inertia_estimate_kgm2"]["x"] == metrics["inertia_estimate_by_method_kgm2"]["time_domain"]["x"]
    low, high = metrics["inertia_interval95_kgm2"]["x"]
    assert low < metrics["inertia_estimate_kgm2"]["x"] < high
