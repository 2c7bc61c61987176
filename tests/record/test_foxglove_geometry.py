"""The 3D view's small geometry helpers against hand-worked cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadcal.record.foxglove import convex_hull_xy, inside_xy, x_onto


@pytest.mark.parametrize("direction, expected_wxyz", [
    ((1, 0, 0), (1, 0, 0, 0)),
    ((0, 0, 1), (math.cos(math.pi / 4), 0, -math.sin(math.pi / 4), 0)),  # a quarter turn about -y
    ((0, 1, 0), (math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4))),  # a quarter turn about +z
    ((-1, 0, 0), (0, 0, 0, 1)),  # the half turn about z
])
def test_x_onto_turns_x_onto_the_direction(direction, expected_wxyz):
    np.testing.assert_allclose(x_onto(np.array(direction, dtype=float)), expected_wxyz, atol=1e-12)


def test_convex_hull_of_four_feet_and_a_point_inside():
    # a 0.4 m x 0.3 m stance with a fifth point in the middle, in scrambled order: counter-clockwise from the
    # lowest x (then y) corner, (-0.2, -0.15) → (0.2, -0.15) → (0.2, 0.15) → (-0.2, 0.15), the middle dropped
    points = np.array([[0.2, -0.15, 0], [-0.2, 0.15, 0], [0.0, 0.0, 0], [0.2, 0.15, 0], [-0.2, -0.15, 0]])
    assert convex_hull_xy(points) == [4, 0, 3, 1]
    assert convex_hull_xy(points[:2]) == [1, 0] and convex_hull_xy(points[:0]) == []
    polygon = points[[4, 0, 3, 1]]
    assert inside_xy(np.array([0.0, 0.0]), polygon) and inside_xy(np.array([0.2, 0.0]), polygon)  # edge: inside
    assert not inside_xy(np.array([0.21, 0.0]), polygon) and not inside_xy(np.array([0.0, -0.16]), polygon)
    assert not inside_xy(np.array([0.0, 0.0]), polygon[:2])  # two feet have no area
