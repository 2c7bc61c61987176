"""CoM height from tilted stances: the centre of pressure, and the regression of its shift on the tilt."""

from __future__ import annotations

import numpy as np
import pytest

from quadcal.calibration.com_height import centre_of_pressure, fit_com_height
from quadcal.errors import SolverFailed


def test_centre_of_pressure_is_the_force_weighted_mean():
    feet = np.array([[0.2, -0.1, 0.0], [0.2, 0.1, 0.0], [-0.2, -0.1, 0.0], [-0.2, 0.1, 0.0]])
    assert np.allclose(centre_of_pressure(feet, np.array([1.0, 1.0, 1.0, 1.0])), [0.0, 0.0])
    assert np.allclose(centre_of_pressure(feet, np.array([3.0, 1.0, 1.0, 3.0])), [0.0, 0.0])
    assert np.allclose(centre_of_pressure(feet, np.array([1.0, 1.0, 0.0, 0.0])), [0.2, 0.0])
    with pytest.raises(SolverFailed):
        centre_of_pressure(feet, np.zeros(4))


def test_height_regression_recovers_the_offset():
    rng = np.random.default_rng(0)
    tilt = np.radians(10.0)
    lever = np.array([[0, 0], [np.sin(tilt), 0], [-np.sin(tilt), 0], [0, -np.sin(tilt)], [0, np.sin(tilt)]])
    dz, bias = -0.004, np.array([0.0003, -0.0002])
    shift = dz * lever + bias + 2e-5 * rng.standard_normal(lever.shape)
    fit = fit_com_height(shift, lever)
    assert fit.com_offset_z_m == pytest.approx(dz, abs=3e-4)
    assert np.allclose(fit.bias_m, bias, atol=5e-5)
    assert 0 < fit.std_error_m < 3e-4


def test_height_needs_different_tilts():
    with pytest.raises(SolverFailed, match="different tilts"):
        fit_com_height(np.zeros((3, 2)), np.zeros((3, 2)))
