"""CoM height from tilted four-foot stances (thesis §4.5, future work).

Static equilibrium on flat ground: the centre of pressure of the vertical foot forces,
    p_cop = Σ F_i p_i / Σ F_i            (p_i: contact points, heading frame, x-y),
lies under the CoM (friction forces act in the ground plane and add no moment about it). In the heading frame
the CoM is R_t (c_nom(q) + δ), so with the planar offset δ_xy known,
    p_cop − [R_t (c_nom(q) + (δ_x, δ_y, 0))]_xy = δ_z [R_t e_z]_xy + b,
where [R_t e_z]_xy ≈ (sin θ_pitch, −sin θ_roll): regressing the CoP shift against the sine of the body tilt
gives δ_z. The constant b absorbs a bias common to all poses (e.g. a small error in δ_xy or the force sensors).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.errors import SolverFailed

MIN_TOTAL_FORCE_N = 1.0


@dataclass(frozen=True)
class PoseSample:
    """Means over one tilted four-foot pose (heading frame): CoP, R_t·c_nom, R_t, and the lever [R_t e_z]_xy, with
    R_t from one tilt reference: the feet's plane on the level floor, or the IMU (`imu_tilt`)."""

    rpy_rad: tuple[float, float]
    cop_m: np.ndarray
    com_nominal_m: np.ndarray
    r_tilt: np.ndarray
    from_beyond: bool = False  # arrived moving toward level (back from a larger tilt), not away from it
    imu_tilt: bool = False     # R_t is the IMU's (leveled), not the feet plane's


@dataclass(frozen=True)
class HeightFit:
    com_offset_z_m: float
    std_error_m: float
    bias_m: np.ndarray
    residual_rms_m: float


def centre_of_pressure(p_contacts_m: np.ndarray, normal_force_n: np.ndarray) -> np.ndarray:
    """Σ F_i p_i / Σ F_i over the x-y of the contact points (4, 3) or (4, 2)."""
    f = np.asarray(normal_force_n, dtype=float)
    total = float(f.sum())
    if total < MIN_TOTAL_FORCE_N:
        raise SolverFailed(f"no weight on the feet (total normal force {total:.2f} N)")
    return (f @ np.asarray(p_contacts_m)[:, 0:2]) / total


def fit_com_height(cop_shift_m: np.ndarray, lever_xy: np.ndarray) -> HeightFit:
    """Least squares of cop_shift (K, 2) = δ_z·lever (K, 2) + b over K poses; needs a spread of tilts."""
    shift = np.asarray(cop_shift_m, dtype=float)
    lever = np.asarray(lever_xy, dtype=float)
    k = shift.shape[0]
    a = np.zeros((2 * k, 3))
    a[:, 0] = lever.reshape(-1)
    a[0::2, 1] = 1.0
    a[1::2, 2] = 1.0
    y = shift.reshape(-1)
    if np.linalg.matrix_rank(a) < 3:
        raise SolverFailed("CoM height: the poses need different tilts")
    sol, *_ = np.linalg.lstsq(a, y, rcond=None)
    resid = y - a @ sol
    dof = max(2 * k - 3, 1)
    sigma2 = float(resid @ resid) / dof
    cov = sigma2 * np.linalg.inv(a.T @ a)
    return HeightFit(com_offset_z_m=float(sol[0]), std_error_m=float(np.sqrt(cov[0, 0])), bias_m=sol[1:3],
                     residual_rms_m=float(np.sqrt(np.mean(resid ** 2))))
