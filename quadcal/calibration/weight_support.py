"""Feed-forward joint torques that carry the robot's weight on chosen feet.

A joint position controller alone carries the weight through position error, so the legs sag by an amount
that changes with their load; every lift and touch-down then leaves the feet locked by friction in a
slightly wrong place, and the stress this stores is released as a jolt at the next lift. With the weight
fed forward the position error, and so the stored stress, nearly vanishes.

Vertical foot loads w (heading frame) on the feet S: least-norm w with Σ w_i = W and Σ w_i (p_i − c)_xy = 0
(for two feet only the component along their line can hold). Joint torques, quasi-static, base frame:
    τ = g_legs(q, R_t) − Σ_i J_iᵀ R_tᵀ (0, 0, w_i),
g_legs being the legs' own gravity torques with gravity turned into the base frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from quadcal.robot import N_JOINTS
from quadcal.calibration.probe import tilt_rotation
from quadcal.model.kinematics import RobotKinematics
from quadcal.constants import GRAVITY_M_S2



class WeightSupport:
    def __init__(self, kin: RobotKinematics, weight_n: float):
        import pinocchio as pin

        self._pin = pin
        self.kin = kin
        self.weight_n = weight_n
        self._model = pin.Model(kin.model)
        self._data = self._model.createData()

    def loads(self, q_joint_rad: np.ndarray, quat_wxyz: np.ndarray, feet: Sequence[int],
              com_offset_m: np.ndarray = np.zeros(3)) -> np.ndarray:
        """(4,) vertical loads (N): the weight shared by `feet` about the CoM, zero on the others."""
        r_t = tilt_rotation(quat_wxyz)
        p = self.kin.foot_positions_base(q_joint_rad) @ r_t.T
        c = r_t @ (self.kin.com_base(q_joint_rad) + com_offset_m)
        idx = list(feet)
        a = np.vstack([np.ones(len(idx)), p[idx, 0] - c[0], p[idx, 1] - c[1]])
        w = np.zeros(4)
        w[idx] = np.linalg.lstsq(a, np.array([self.weight_n, 0.0, 0.0]), rcond=None)[0]
        return w

    def torques(self, q_joint_rad: np.ndarray, quat_wxyz: np.ndarray, loads_n: np.ndarray) -> np.ndarray:
        """(12,) joint torques carrying vertical loads (4,) on the feet, plus the legs' own weight."""
        pin = self._pin
        r_t = tilt_rotation(quat_wxyz)
        self._model.gravity.linear = r_t.T @ np.array([0.0, 0.0, -GRAVITY_M_S2])
        q = pin.neutral(self._model)
        q[7:7 + N_JOINTS] = q_joint_rad
        tau = pin.computeGeneralizedGravity(self._model, self._data, q)[6:6 + N_JOINTS].copy()
        jac = self.kin.leg_jacobians_base(q_joint_rad)
        for i in range(4):
            tau[3 * i:3 * i + 3] -= jac[i].T @ (r_t.T @ np.array([0.0, 0.0, loads_n[i]]))
        return tau
