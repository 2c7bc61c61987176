"""The CoM search under noise: the probe noise model (hand-derived σ), the repeat rule, the IMU's tilt error
against the feet (a known tilt), the planar interval box (hand-made lines), and one run on the realistic robot
(measured compute switched off so that the run does not depend on the machine's load) whose interval holds the
truth."""

from __future__ import annotations

import json

import numpy as np
import pytest

from quadcal.calibration.com_search import LineEstimate, Verdict, planar_box, try_again
from quadcal.calibration.leveling import TiltCorrection, feet_plane_up_base, feet_tilt_rotation
from quadcal.calibration.lines import Line2D
from quadcal.calibration.probe import GyroAtRest
from quadcal.cli.main import main
from quadcal.rotations import quat_wxyz_to_matrix, rpy_to_quat_wxyz


def test_tilt_sigma_is_the_white_noise_walk_and_the_bias_error():
    still = GyroAtRest(np.zeros(3), 0.01, 125)
    # σ √(dt T + T²/N) = 0.01 √(1e-3 · 0.1 + 0.01 / 125) = 0.01 √(1.8e-4)
    assert still.tilt_sigma_rad(0.1, 1e-3) == pytest.approx(0.01 * np.sqrt(1.8e-4))


def test_gyro_at_rest_statistics():
    gyro = np.array([[0.01, 0.03, 5.0], [0.03, 0.01, -5.0]])
    still = GyroAtRest.of(gyro)
    assert still.bias_rad_s == pytest.approx([0.02, 0.02, 0.0])
    # sample variances (ddof 1) of x and y: 2e-4 each; z is not pooled (it does not tilt the line)
    assert still.noise_std_rad_s == pytest.approx(np.sqrt(2e-4))
    assert still.samples == 2


def test_repeat_rule():
    ambiguous = [(1e-4, 1e-4)]
    assert try_again(ambiguous, max_repeats=1)
    assert not try_again(ambiguous, max_repeats=0)
    both = ambiguous + [(5e-4, 1e-4)]  # 6e-4 against √2 · 1e-4: 4.2 σ, decisive
    assert not try_again(both, max_repeats=1)
    v = Verdict.of(both)
    assert v.decisive and v.com_positive
    assert v.sigma_rad == pytest.approx(np.sqrt(2) * 1e-4)
    assert not Verdict.of([(-2.9e-4, 1e-4)]).decisive and Verdict.of([(-3.1e-4, 1e-4)]).decisive


def test_tilt_correction_recovers_a_known_tilt():
    """The base is pitched 8 mrad and rolled −5 mrad over a level floor; the IMU says level. The corrected
    quaternion must put up where the true attitude does."""
    true_rot = quat_wxyz_to_matrix(rpy_to_quat_wxyz(-0.005, 0.008, 0.0))
    feet_world = np.array([[0.18, -0.13, -0.25], [0.18, 0.13, -0.25], [-0.18, -0.13, -0.25], [-0.18, 0.13, -0.25]])
    feet_base = feet_world @ true_rot  # p_b = Rᵀ p_w, row-wise
    up_true = true_rot.T @ np.array([0.0, 0.0, 1.0])
    assert feet_plane_up_base(feet_base) == pytest.approx(up_true, abs=1e-12)
    correction = TiltCorrection.of(np.array([1.0, 0.0, 0.0, 0.0]), feet_base)
    assert correction.angle_rad == pytest.approx(np.hypot(0.005, 0.008), rel=1e-4)
    corrected = quat_wxyz_to_matrix(correction.apply(np.array([1.0, 0.0, 0.0, 0.0])))
    assert corrected.T @ np.array([0.0, 0.0, 1.0]) == pytest.approx(up_true, abs=1e-12)


def test_feet_tilt_rotation_is_the_attitude_without_yaw():
    """Feet on a level floor seen from a base rolled 0.12 rad, pitched −0.17 rad and yawed 0.4 rad: the tilt
    rotation is R_y(−0.17) R_x(0.12), written out by hand."""
    true_rot = quat_wxyz_to_matrix(rpy_to_quat_wxyz(0.12, -0.17, 0.4))
    feet_world = np.array([[0.18, -0.13, -0.28], [0.18, 0.13, -0.28], [-0.18, -0.13, -0.28], [-0.18, 0.13, -0.28]])
    cr, sr, cp, sp = np.cos(0.12), np.sin(0.12), np.cos(-0.17), np.sin(-0.17)
    expected = np.array([[cp, sp * sr, sp * cr], [0.0, cr, -sr], [-sp, cp * sr, cp * cr]])
    assert feet_tilt_rotation(feet_world @ true_rot) == pytest.approx(expected, abs=1e-12)


def test_planar_box_of_two_perpendicular_lines():
    """x = 1 mm ± 0.5 mm and y = −2 mm ± 0.25 mm: the box is those ranges."""
    a = LineEstimate(Line2D(np.array([0.001, 0.0]), np.array([0.0, 1.0])), 0.0005, True)
    b = LineEstimate(Line2D(np.array([0.0, -0.002]), np.array([1.0, 0.0])), 0.00025, True)
    lo, hi = planar_box(a, b)
    assert lo == pytest.approx([0.0005, -0.00225]) and hi == pytest.approx([0.0015, -0.00175])


def test_realistic_run_holds_the_truth_in_its_interval(capsys, tmp_path):
    profile = tmp_path / "a1_rw_no_compute.yaml"
    profile.write_text("inherits: a1_rw\nname: a1_rw_no_compute\nsimulation: {timing: {compute: none}}\n")
    with pytest.raises(SystemExit) as info:
        main(["calibrate-com", "--profile", str(profile), "--sim", "realistic", "--seed", "5",
              "--sim-payload", "1.2", "0.02", "0.015", "0.0", "--tilt-deg", "0", "--tolerance-mm", "1",
              "--out", str(tmp_path / "run"), "--json", "--quiet"])
    captured = capsys.readouterr()
    assert info.value.code == 0, captured.err
    m = json.loads(captured.out)["metrics"]
    assert m["failure"] is None
    assert m["com_error_mm"]["planar"] <= 1.5  # the 95th-percentile target
    for axis in "xy":
        lo, hi = m["com_interval95_m"][axis]
        assert lo <= m["com_true_m"][axis] <= hi, axis
    assert m["com_interval95_m"]["z"] is None  # no height measured
