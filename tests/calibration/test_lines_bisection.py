"""Support lines: the intersection is exact on constructed lines, normals point to +x, blending lies between;
the bisection interval of Algorithm 1 halves toward the side the robot tips to."""

from __future__ import annotations

import numpy as np
import pytest

from quadcal.calibration.bisection import Bisection
from quadcal.calibration.lines import Line2D, blend, intersect
from quadcal.errors import SolverFailed


@pytest.mark.parametrize("point", [(0.0, 0.0), (0.0123, -0.0087), (-0.05, 0.031)])
def test_intersection_is_exact(point):
    p = np.array(point)
    a = Line2D.through(p + np.array([0.1805, -0.1308]), p - np.array([0.1805, -0.1308]))  # FR–RL through p
    b = Line2D.through(p + np.array([0.1805, 0.1308]), p - 2 * np.array([0.1805, 0.1308]))  # FL–RR through p
    assert np.allclose(intersect(a, b), p, atol=1e-15)


def test_parallel_lines_have_no_intersection():
    a = Line2D.through(np.zeros(2), np.array([1.0, 1.0]))
    with pytest.raises(SolverFailed, match="parallel"):
        intersect(a, a.shifted(np.array([0.0, 0.01])))


def test_normal_points_toward_positive_x_and_distance_is_signed():
    line = Line2D.through(np.array([0.18, -0.13]), np.array([-0.18, 0.13]))
    assert line.normal[0] > 0
    assert line.signed_distance_m(0.01 * line.normal) == pytest.approx(0.01)
    assert line.signed_distance_m(-0.01 * line.normal) == pytest.approx(-0.01)


def test_blend_is_halfway_between_parallel_lines():
    a = Line2D.through(np.zeros(2), np.array([1.0, 0.5]))
    b = a.shifted(0.004 * a.normal)
    assert blend(a, b).signed_distance_m(a.point_m) == pytest.approx(-0.002)
    assert blend(a, b, 0.25).signed_distance_m(a.point_m) == pytest.approx(-0.001)


def test_bisection_converges_on_a_known_crossing():
    crossing = 0.0137
    search = Bisection(-0.04, 0.04, 0.001)
    steps = 0
    while not search.done:
        search.update(com_on_positive_side=search.midpoint_m < crossing)
        steps += 1
    assert steps == 7
    assert search.lower_m <= crossing <= search.upper_m
    assert search.upper_m - search.lower_m <= 0.001


@pytest.mark.parametrize("width_m, tolerance_m, probes", [(0.048, 0.006, 3), (0.05, 0.001, 6), (0.08, 0.001, 7),
                                                         (0.048, 0.0065, 3), (0.002, 0.0005, 2)])
def test_bisection_takes_ceil_log2_probes_whatever_the_centre_and_the_tips(width_m, tolerance_m, probes):
    """⌈log₂(W / tol)⌉ probes (hand-computed: 48/6 = 2³, 50/1 → 2⁶ = 64, 80/1 → 2⁷, 48/6.5 → 2³, 2/0.5 = 2²), also
    when W / tol is a power of two and the midpoints round; the interval then is at most the tolerance wide."""
    rng = np.random.default_rng(3)
    for centre_m in rng.uniform(-0.05, 0.05, 300):
        search = Bisection(centre_m - width_m / 2, centre_m + width_m / 2, tolerance_m)
        steps = 0
        while not search.done:
            search.update(com_on_positive_side=bool(rng.integers(2)))
            steps += 1
        assert steps == probes
        assert search.upper_m - search.lower_m <= tolerance_m * (1 + 1e-9)
