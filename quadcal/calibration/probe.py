"""What one two-leg probe of the bisection measures, and what it says about the CoM.

The unknown is the trunk-fixed CoM offset δ (base frame): the true CoM is c(q) = c_nom(q) + δ, with c_nom the
model's CoM (no mass_properties correction). Frames: the heading frame has the base's origin and yaw and a
vertical z; R_t = Ry(pitch)·Rx(roll) turns base coordinates into it (IMU roll and pitch).

Tilt (IMU only): with n_b the support line's horizontal normal in the base frame, the +n side drops by
tilt = −[R n_b]_z − (−[R₀ n_b]_z) relative to the orientation R₀ just before lift-off; tilt > 0 means the CoM
lies on the +n side (thesis Fig. 4.2, "pitch error > 0").

Which way the robot falls is the side of its divergent component of motion (capture point), not of the CoM
alone: on two feet it is an inverted pendulum about the line, d̈ = λ² d with λ² = m g h / I_line, so it falls
toward sign(ξ), ξ = d + ḋ/λ, where d = n·[R_t (c_nom(q) + δ − p_foot)]_xy and ḋ ≈ h θ̇ (h: CoM height above
the contacts, θ̇: rate of the drop). Lifting the feet jolts the body a little, so the state at the end of the
lift (q, R_t, θ̇) is used. ξ = 0 is a line for δ_xy: to first order in the tilt, the line through
[R_t (p_a − c_nom)]_xy and [R_t (p_b − c_nom)]_xy, moved by −δ_z [R_t e_z]_xy − (h θ̇/λ) n. Intersecting two
such lines gives δ_xy (Algorithm 2), corrected for the legs' own motion between probes, the stance not being
exactly level and the jolt of the lift.
"""

from __future__ import annotations

import numpy as np

from quadcal.calibration.lines import Line2D
from quadcal.model.kinematics import quat_wxyz_to_matrix, quat_wxyz_to_rpy, rpy_to_quat_wxyz


def tilt_rotation(quat_wxyz: np.ndarray) -> np.ndarray:
    """R_t (3, 3): the IMU orientation without its yaw (base → heading frame)."""
    roll, pitch, _ = quat_wxyz_to_rpy(quat_wxyz)
    return quat_wxyz_to_matrix(rpy_to_quat_wxyz(roll, pitch, 0.0))


def drop_toward_rad(quat_wxyz: np.ndarray, normal_base: np.ndarray) -> float:
    """How far the +n side of the body has dropped: −[R n_b]_z ≈ the tilt angle toward n (rad)."""
    n_b = np.array([normal_base[0], normal_base[1], 0.0])
    return float(-(quat_wxyz_to_matrix(quat_wxyz) @ n_b)[2])


def drop_rate_rad_s(quat_wxyz: np.ndarray, gyro_base_rad_s: np.ndarray, normal_base: np.ndarray) -> float:
    """θ̇ = d/dt(−[R n_b]_z) = −[R (ω × n_b)]_z, from the gyro (base frame)."""
    n_b = np.array([normal_base[0], normal_base[1], 0.0])
    return float(-(quat_wxyz_to_matrix(quat_wxyz) @ np.cross(gyro_base_rad_s, n_b))[2])


def support_line_base(p_feet_base_m: np.ndarray, support: tuple[int, int]) -> Line2D:
    """The support line through two feet, in base x-y."""
    return Line2D.through(p_feet_base_m[support[0]], p_feet_base_m[support[1]])


def offset_line(p_feet_base_m: np.ndarray, support: tuple[int, int], com_nominal_base_m: np.ndarray,
                r_tilt: np.ndarray, capture_shift_m: float = 0.0, com_offset_z_m: float = 0.0) -> Line2D:
    """The line of CoM offsets δ_xy with ξ = 0 for this probe (see module doc); capture_shift = h θ̇/λ."""
    a = r_tilt @ (p_feet_base_m[support[0]] - com_nominal_base_m)
    b = r_tilt @ (p_feet_base_m[support[1]] - com_nominal_base_m)
    line = Line2D.through(a, b)
    return line.shifted(-com_offset_z_m * r_tilt[0:2, 2] - capture_shift_m * line.normal)
