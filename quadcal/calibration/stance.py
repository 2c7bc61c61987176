"""Stances for calibration: the joint angles that put the body at a pose over feet planted on the ground.

With the feet fixed and the body translated by s and rotated by R (relative to the nominal stance, in the
nominal base frame), a foot at p in the nominal base frame sits at p' = Rᵀ (p − s) in the new base frame.
Shifting the support line by x_m in the body frame (thesis Algorithm 1, lines 3–4) is s = (−x_m, 0, 0):
every foot moves by +x_m in the base frame, so all four stay where they are on the ground. Joint angles
come from Pinocchio leg IK (`RobotKinematics.leg_ik`) and are checked against the profile's joint ranges.
"""

from __future__ import annotations

import numpy as np

from quadcal.robot import JOINT_NAMES, LEG_NAMES
from quadcal.errors import InputError, SolverFailed
from quadcal.model.kinematics import RobotKinematics
from quadcal.rotations import quat_wxyz_to_matrix, rpy_to_quat_wxyz
from quadcal.profile import Profile

IK_TOL_M = 1e-7

# Diagonal support pairs (indices into LEG_NAMES) and the pair lifted while each one supports.
DIAGONALS: dict[str, tuple[tuple[int, int], tuple[int, int]]] = {
    "FR-RL": ((0, 3), (1, 2)),
    "FL-RR": ((1, 2), (0, 3)),
}


class StanceKinematics:
    """Foot targets in the base frame and their joint angles, around the profile's standing pose."""

    def __init__(self, kin: RobotKinematics, profile: Profile):
        self.kin = kin
        self.q_stand_rad = np.tile(np.asarray(profile.gains.stand_q_rad, dtype=float), 4)
        self.p_feet_stand_base_m = kin.foot_positions_base(self.q_stand_rad)
        lim = profile.limits
        self._q_lo = np.array([lim.hip_rad[0], lim.thigh_rad[0], lim.calf_rad[0]] * 4)
        self._q_hi = np.array([lim.hip_rad[1], lim.thigh_rad[1], lim.calf_rad[1]] * 4)

    def feet_for_body_pose(self, shift_m: np.ndarray, rpy_rad: np.ndarray = np.zeros(3)) -> np.ndarray:
        """(4, 3) feet in the new base frame, p' = Rᵀ (p_stand − s), feet fixed on the ground."""
        rot = quat_wxyz_to_matrix(rpy_to_quat_wxyz(*rpy_rad))
        return (self.p_feet_stand_base_m - np.asarray(shift_m, dtype=float)) @ rot

    @staticmethod
    def lifted(p_feet_base_m: np.ndarray, legs: tuple[int, ...], height_m: float) -> np.ndarray:
        """The same feet with `legs` raised by height (base z)."""
        out = np.array(p_feet_base_m, dtype=float)
        out[list(legs), 2] += height_m
        return out

    def solve(self, p_feet_base_m: np.ndarray, q0_rad: np.ndarray | None = None) -> np.ndarray:
        """Joint angles (12,) putting the feet at p_feet_base (4, 3) to 0.1 µm, within the joint ranges."""
        q0 = self.q_stand_rad if q0_rad is None else q0_rad
        try:
            q = self.kin.leg_ik(p_feet_base_m, q0, tol_m=IK_TOL_M)
        except ValueError as exc:
            raise SolverFailed(f"stance out of reach: {exc}") from None
        bad = np.flatnonzero((q < self._q_lo) | (q > self._q_hi))
        if bad.size:
            i = int(bad[0])
            raise InputError(f"stance needs joint {JOINT_NAMES[i]} at {q[i]:.3f} rad, outside its range "
                             f"[{self._q_lo[i]:.3f}, {self._q_hi[i]:.3f}] (foot {LEG_NAMES[i // 3]}): "
                             "narrow the search bounds or the tilt")
        return q
