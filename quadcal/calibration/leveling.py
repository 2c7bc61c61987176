"""The IMU's tilt error, measured against the feet on a level floor, and taken out of its quaternion.

The onboard attitude filter's roll and pitch are off by a few mrad that do not average away: the accelerometer's
bias over g, and the gyro's bias over the filter's gain (quadcal.robot_model.imu). A CoM h ≈ 0.28 m above the
feet then seems h·θ ≈ 1–3 mm from where it is, more than the CoM search's tolerance.

On four feet on a level floor the plane through the feet's centres (base frame, from the encoders) is
horizontal: its unit normal n_b is the true up in the base frame, while the IMU says u_b = R_imuᵀ e_z. The
correction C is the smallest rotation taking u_b to n_b, and R = R_imu Cᵀ has Rᵀ e_z = n_b. The biases are fixed
to the IMU, so the same C corrects the readings that follow (the body tilts by a few degrees at most). Assumes a
floor level to better than the error removed (a spirit level's ~1 mrad is ~0.3 mm of CoM) and feet pressed into
their pads alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.rotations import quat_wxyz_to_matrix, rpy_to_quat_wxyz


def feet_plane_up_base(p_feet_base_m: np.ndarray) -> np.ndarray:
    """Unit normal (3,), z > 0, of the least-squares plane z = a + b x + c y through the feet (4, 3), base frame."""
    p = np.asarray(p_feet_base_m, dtype=float)
    design = np.column_stack([np.ones(len(p)), p[:, 0], p[:, 1]])
    _, b, c = np.linalg.lstsq(design, p[:, 2], rcond=None)[0]
    n = np.array([-b, -c, 1.0])
    return n / np.linalg.norm(n)


def feet_tilt_rotation(p_feet_base_m: np.ndarray) -> np.ndarray:
    """R_t (3, 3), base → heading frame, of a body standing on four feet on a level floor: roll and pitch those that
    make the feet's plane (`feet_plane_up_base`) horizontal, no yaw. With R = R_y(pitch) R_x(roll),
    Rᵀ e_z = (−sin pitch, sin roll cos pitch, cos roll cos pitch) = n_b."""
    n = feet_plane_up_base(p_feet_base_m)
    return quat_wxyz_to_matrix(rpy_to_quat_wxyz(float(np.arctan2(n[1], n[2])), float(-np.arcsin(n[0])), 0.0))


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b of (w, x, y, z) quaternions."""
    aw, av, bw, bv = a[0], a[1:], b[0], b[1:]
    return np.concatenate([[aw * bw - av @ bv], aw * bv + bw * av + np.cross(av, bv)])


@dataclass(frozen=True)
class TiltCorrection:
    """q ↦ q ⊗ c, c the quaternion of Cᵀ (module docstring)."""

    quat_wxyz: np.ndarray
    angle_rad: float

    @staticmethod
    def of(quat_imu_wxyz: np.ndarray, p_feet_base_m: np.ndarray) -> "TiltCorrection":
        """From the IMU's quaternion and the feet (4, 3) on a level floor, both at rest (means of a still window)."""
        q = np.asarray(quat_imu_wxyz, dtype=float)
        up_imu = quat_wxyz_to_matrix(q / np.linalg.norm(q)).T @ np.array([0.0, 0.0, 1.0])
        up_feet = feet_plane_up_base(p_feet_base_m)
        axis = np.cross(up_imu, up_feet)
        s, c = float(np.linalg.norm(axis)), float(up_imu @ up_feet)
        angle = float(np.arctan2(s, c))
        if s < 1e-12:
            return TiltCorrection(np.array([1.0, 0.0, 0.0, 0.0]), angle)
        half = -0.5 * angle  # Cᵀ: the rotation by −angle about the axis of C
        return TiltCorrection(np.concatenate([[np.cos(half)], np.sin(half) * axis / s]), angle)

    def apply(self, quat_wxyz: np.ndarray) -> np.ndarray:
        """The corrected quaternion (base → world)."""
        return _quat_mul(np.asarray(quat_wxyz, dtype=float), self.quat_wxyz)
