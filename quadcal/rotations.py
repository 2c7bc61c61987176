"""Rotation helpers shared by every room: quaternions (w, x, y, z as MuJoCo and the A1 IMU report them),
ZYX Euler angles (roll, pitch, yaw) and the cross-product matrix."""

from __future__ import annotations

import math

import numpy as np

# The helpers below run every control tick on 3- and 4-vectors: they compute on Python floats (`tolist()`),
# which for arrays this small is several times faster than numpy scalar arithmetic and gives the same doubles.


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
    if q.ndim == 1:
        w, x, y, z = q.tolist()
        atan2, asin, sin_pitch = math.atan2, math.asin, min(max(2 * (w * y - z * x), -1.0), 1.0)
    else:
        w, x, y, z = q
        atan2, asin, sin_pitch = np.arctan2, np.arcsin, np.clip(2 * (w * y - z * x), -1.0, 1.0)
    roll = atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    yaw = atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, asin(sin_pitch), yaw])
