"""Rotation helpers shared by every room: quaternions (w, x, y, z as MuJoCo and the A1 IMU report them),
ZYX Euler angles (roll, pitch, yaw) with R(θ) = R_z(ψ) R_y(ϑ) R_x(φ) body → world, the cross-product
matrix and a row-wise cross product."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

# skew and the quaternion conversions run every control tick on single 3- and 4-vectors: they compute on
# Python floats (`tolist()`), several times faster than numpy scalar arithmetic, with the same doubles.


def skew(v: np.ndarray) -> np.ndarray:
    """[v]× with [v]× w = v × w (3, 3)."""
    x, y, z = np.asarray(v, float).tolist()
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def quat_wxyz_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix R (base → world) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = np.asarray(q, float).tolist()
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def rpy_to_quat_wxyz(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Quaternion of R = Rz(yaw) Ry(pitch) Rx(roll) (ZYX Euler angles)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


def quat_wxyz_to_rpy(q: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (roll, pitch, yaw) of a unit quaternion (w, x, y, z), or of (4, T) quaternions → (3, T)."""
    q = np.asarray(q, float)
    atan2: Callable[..., Any]  # math's on floats (one quaternion), numpy's on arrays
    asin: Callable[..., Any]
    if q.ndim == 1:
        w, x, y, z = q.tolist()
        atan2, asin, sin_pitch = math.atan2, math.asin, min(max(2 * (w * y - z * x), -1.0), 1.0)
    else:
        w, x, y, z = q
        atan2, asin, sin_pitch = np.arctan2, np.arcsin, np.clip(2 * (w * y - z * x), -1.0, 1.0)
    roll = atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    yaw = atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, asin(sin_pitch), yaw])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a × b for (..., 3) arrays (np.cross without its per-call overhead)."""
    if a.ndim == 1 and b.ndim == 1:  # one pair, on Python floats (the same doubles)
        (ax, ay, az), (bx, by, bz) = a.tolist(), b.tolist()
        return np.array([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx])
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def rpy_matrix_and_derivatives(rpy_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R(θ) = R_z(ψ) R_y(ϑ) R_x(φ) (3, 3) and its partial derivatives ∂R/∂θ_j stacked as (3, 3, 3), j first."""
    cr, sr = float(np.cos(rpy_rad[0])), float(np.sin(rpy_rad[0]))
    cp, sp = float(np.cos(rpy_rad[1])), float(np.sin(rpy_rad[1]))
    cy, sy = float(np.cos(rpy_rad[2])), float(np.sin(rpy_rad[2]))
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    drx = np.array([[0.0, 0.0, 0.0], [0.0, -sr, -cr], [0.0, cr, -sr]])
    dry = np.array([[-sp, 0.0, cp], [0.0, 0.0, 0.0], [-cp, 0.0, -sp]])
    drz = np.array([[-sy, -cy, 0.0], [cy, -sy, 0.0], [0.0, 0.0, 0.0]])
    rzy = rz @ ry
    return rzy @ rx, np.stack([rzy @ drx, rz @ dry @ rx, drz @ ry @ rx])
