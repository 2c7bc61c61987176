"""Support lines in the horizontal plane and their intersection (thesis Algorithm 2, FindIntersection).

A line is {p + s·u}: a point p (2,) and a unit direction u (2,). Its normal n = (−u_y, u_x) is oriented so
that n_x ≥ 0, which makes "the CoM is on the +n side" mean "shift the line toward +x" for either diagonal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.errors import SolverFailed

PARALLEL_SIN_MIN = 1e-6


@dataclass(frozen=True)
class Line2D:
    point_m: np.ndarray
    direction: np.ndarray

    @staticmethod
    def through(a_m: np.ndarray, b_m: np.ndarray) -> "Line2D":
        """The line through two points (2,), e.g. two support feet."""
        a, b = np.asarray(a_m, float)[:2], np.asarray(b_m, float)[:2]
        d = b - a
        length = float(np.linalg.norm(d))
        if length < 1e-9:
            raise SolverFailed("a support line needs two distinct feet")
        return Line2D(a, d / length)

    @property
    def normal(self) -> np.ndarray:
        """Unit normal (2,), with n_x ≥ 0."""
        n = np.array([-self.direction[1], self.direction[0]])
        return n if n[0] >= 0 else -n

    def signed_distance_m(self, x_m: np.ndarray) -> float:
        """n·(x − p): how far x (2,) lies on the +n side of the line."""
        return float(self.normal @ (np.asarray(x_m, float)[:2] - self.point_m))

    def shifted(self, offset_m: np.ndarray) -> "Line2D":
        return Line2D(self.point_m + np.asarray(offset_m, float)[:2], self.direction)


def intersect(a: Line2D, b: Line2D) -> np.ndarray:
    """The point (2,) on both lines: solve p_a + s u_a = p_b + t u_b."""
    m = np.column_stack([a.direction, -b.direction])
    if abs(np.linalg.det(m)) < PARALLEL_SIN_MIN:
        raise SolverFailed("support lines are parallel: no unique CoM")
    s, _ = np.linalg.solve(m, b.point_m - a.point_m)
    return a.point_m + s * a.direction


def blend(a: Line2D, b: Line2D, weight_b: float = 0.5) -> Line2D:
    """Linear interpolation between two nearby lines (point and direction), e.g. the two ends of a bracket."""
    da = a.direction
    db = b.direction if a.direction @ b.direction >= 0 else -b.direction
    u = (1 - weight_b) * da + weight_b * db
    return Line2D((1 - weight_b) * a.point_m + weight_b * b.point_m, u / np.linalg.norm(u))
