"""The calibration commands' new report lines from hand-made metrics: the true CoM inside its interval, and the
inertia estimate against the profile's belief."""

from __future__ import annotations

from quadcal.experiments.calibrate_com import CalibrateCom, CalibrateComParams
from quadcal.experiments.excite_inertia import ExciteInertia, ExciteInertiaParams


def test_com_interval_targets():
    metrics = {"failure": None, "wall_time_s": 10.0, "balance_held_s": None,
               "com_error_mm": {"planar": 0.5, "z": None},
               "com_true_m": {"x": 0.001, "y": -0.002, "z": 0.02},
               "com_interval95_m": {"x": [0.0, 0.002], "y": [-0.0015, 0.0], "z": None},
               "com_true_in_interval": {"x": True, "y": False, "z": None}}
    lines = {t.name: t for t in CalibrateCom(CalibrateComParams()).targets(metrics)}
    assert lines["true CoM x inside the 95 % interval"].passed
    assert not lines["true CoM y inside the 95 % interval"].passed
    assert "-2.00 mm in [-1.50, +0.00] mm" in lines["true CoM y inside the 95 % interval"].detail
    assert "true CoM z inside the 95 % interval" not in lines


def test_inertia_beats_the_profile_target():
    metrics = {"failure": None,
               "inertia_error_pct": {"fft": {"x": -4.0, "y": 1.0}, "time_domain": {"x": -4.0, "y": 1.0}},
               "inertia_believed_error_pct": {"x": -10.2, "y": -0.3}}
    lines = {t.name: t for t in ExciteInertia(ExciteInertiaParams(axes=("x", "y"))).targets(metrics)}
    assert lines["I_x closer to the truth than the profile's"].passed
    assert "by +6.2 points" in lines["I_x closer to the truth than the profile's"].detail
    assert not lines["I_y closer to the truth than the profile's"].passed
