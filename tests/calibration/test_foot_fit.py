"""quadcal.calibration.foot_fit on stances built backwards: loads chosen first, the CoM that those loads imply
(c = Σ F p / W) and the readings r = o + k F derived from them, so the fit must return the chosen o and k."""

from __future__ import annotations

import numpy as np
import pytest

from quadcal.calibration.foot_fit import StanceReading, fit_feet, three_foot_loads_n
from quadcal.errors import SolverFailed

FEET_XY_M = np.array([[0.18, -0.13], [0.18, 0.13], [-0.18, -0.13], [-0.18, 0.13]])
OFFSET_RAW = np.array([-4.0, -15.0, -21.0, -9.0])
SCALE_RAW_PER_N = np.array([5.4, 4.0, 4.3, 4.5])
WEIGHT_N = 180.0
DELTA_M = np.array([0.002, -0.003])  # the model's CoM error that the fit must absorb


def _stance(loads_n: np.ndarray, shift_m: np.ndarray) -> StanceReading:
    feet = FEET_XY_M - shift_m
    com_true = loads_n @ feet / loads_n.sum()
    return StanceReading(OFFSET_RAW + SCALE_RAW_PER_N * loads_n, feet, com_true - DELTA_M, loads_n > 0.0)


def _stances() -> list[StanceReading]:
    out = [_stance(np.array([44.0, 46.0, 45.0, 45.0]), np.zeros(2))]
    for foot, loads in enumerate(([0.0, 70.0, 72.0, 38.0], [75.0, 0.0, 35.0, 70.0],
                                  [66.0, 40.0, 0.0, 74.0], [37.0, 71.0, 72.0, 0.0])):
        away = -0.04 * FEET_XY_M[foot] / np.linalg.norm(FEET_XY_M[foot])
        out.append(_stance(np.array(loads), away))
    return out


def test_recovers_known_offsets_and_scales():
    fit = fit_feet(_stances(), WEIGHT_N)
    assert fit.offset_raw == pytest.approx(OFFSET_RAW, abs=1e-9)
    assert fit.scale_raw_per_n == pytest.approx(SCALE_RAW_PER_N, rel=1e-9)
    assert fit.com_offset_xy_m == pytest.approx(DELTA_M, abs=1e-9)
    assert fit.linearity == pytest.approx(np.zeros(4), abs=1e-9)
    assert fit.max_load_n == pytest.approx([75.0, 71.0, 72.0, 74.0])
    raw_standing = OFFSET_RAW + SCALE_RAW_PER_N * 45.0
    assert fit.forces_n(raw_standing).sum() == pytest.approx(180.0)


def test_interval_widens_with_the_scatter_and_covers_the_truth():
    """Readings off by ±1 raw: the 95 % interval of k is t₀.₉₇₅(2) · s / √ΣF² wide each side (three loaded points)."""
    stances = _stances()
    bumped = []
    for n, s in enumerate(stances):
        noise = np.where(s.on_ground, (-1.0) ** np.arange(4) * (1.0 if n % 2 else -1.0), 0.0)
        bumped.append(StanceReading(s.raw + noise, s.feet_xy_m, s.com_model_xy_m, s.on_ground))
    fit = fit_feet(bumped, WEIGHT_N)
    lo, hi = fit.scale_interval95.T
    assert np.all(lo < SCALE_RAW_PER_N) and np.all(SCALE_RAW_PER_N < hi)
    assert np.all(hi - lo > 0.0)
    loads, reads = fit.points[0]
    f = loads[loads > 0]
    resid = reads[loads > 0] - fit.offset_raw[0] - fit.scale_raw_per_n[0] * f
    s = np.sqrt(resid @ resid / 2)
    assert hi[0] - fit.scale_raw_per_n[0] == pytest.approx(4.302652729911275 * s / np.sqrt(f @ f))


def test_three_foot_statics_refuse_a_com_outside_the_triangle():
    s = _stances()[1]
    with pytest.raises(SolverFailed, match="outside the support triangle"):
        three_foot_loads_n(s, np.array([0.3, 0.0]), WEIGHT_N)


def test_a_foot_never_lifted_is_an_error():
    with pytest.raises(SolverFailed, match="never lifted"):
        fit_feet(_stances()[:4], WEIGHT_N)
