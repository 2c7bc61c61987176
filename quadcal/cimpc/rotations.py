"""Euler-angle rotations used by the centroidal model.

Convention: angles θ = (roll φ, pitch ϑ, yaw ψ) in rad, body-to-world rotation R(θ) = R_z(ψ) R_y(ϑ) R_x(φ)
(Z-Y-X intrinsic, the usual IMU "rpy"). MuJoCo quaternions are (w, x, y, z).
"""

import numpy as np


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix [v]× (3, 3) with [v]× w = v × w."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a × b for (..., 3) arrays (np.cross without its per-call overhead)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _elementary(angle_rad: float) -> tuple[float, float]:
    return float(np.cos(angle_rad)), float(np.sin(angle_rad))


def euler_matrix_and_derivatives(rpy_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R(θ) (3, 3) and its partial derivatives ∂R/∂θ_j stacked as (3, 3, 3) with index j first."""
    cr, sr = _elementary(rpy_rad[0])
    cp, sp = _elementary(rpy_rad[1])
    cy, sy = _elementary(rpy_rad[2])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    drx = np.array([[0.0, 0.0, 0.0], [0.0, -sr, -cr], [0.0, cr, -sr]])
    dry = np.array([[-sp, 0.0, cp], [0.0, 0.0, 0.0], [-cp, 0.0, -sp]])
    drz = np.array([[-sy, -cy, 0.0], [cy, -sy, 0.0], [0.0, 0.0, 0.0]])
    rzy = rz @ ry
    rot = rzy @ rx
    d_rot = np.stack([rzy @ drx, rz @ dry @ rx, drz @ ry @ rx])
    return rot, d_rot


def euler_from_quaternion_wxyz(quat_wxyz: np.ndarray) -> np.ndarray:
    """Z-Y-X Euler angles (roll, pitch, yaw) in rad of a unit quaternion (w, x, y, z)."""
    w, x, y, z = np.asarray(quat_wxyz, dtype=float) / np.linalg.norm(quat_wxyz)
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.array([roll, pitch, yaw])
