"""The joint position controller the calibration procedures stand with (thesis Algorithm 1,
jointPositionControl): PD on the joints, tau = tau_ff + kp (q_des − q) + kd (dq_des − dq), with the weight
fed forward on the feet that carry it (quadcal.calibration.weight_support), and the wheels held still
relative to the body (tau_wheel = −k ω_wheel) unless a caller sets their torque. A Controller
(quadcal.control.controller): the pose to hold is set with `set_target` before each `compute`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.robot import Command, SensorState
from quadcal.calibration.motion import JointMove
from quadcal.calibration.probe import tilt_rotation
from quadcal.calibration.stance_wrench import StanceWrench
from quadcal.calibration.weight_support import WeightSupport
from quadcal.model.kinematics import RobotKinematics
from quadcal.profile import Profile
from quadcal.constants import GRAVITY_M_S2

ALL_FEET = (0, 1, 2, 3)
WHEEL_HOLD_NM_S_PER_RAD = 0.05
FEEDFORWARD_PERIOD_S = 0.005  # the weight feed-forward changes slowly: refresh it at 200 Hz


@dataclass(frozen=True)
class LoadShift:
    """The fed-forward foot loads (4,) moving from one distribution to another over [t_start, t_start + T]."""

    loads_from_n: np.ndarray
    loads_to_n: np.ndarray
    t_start_s: float
    duration_s: float

    def at(self, t_s: float) -> np.ndarray:
        return JointMove(self.loads_from_n, self.loads_to_n, self.t_start_s, self.duration_s).at(t_s)[0]


@dataclass(frozen=True)
class StanceInfo:
    """What one tick fed forward: the joint torques (12) that carry the weight on the loaded feet."""

    tau_feedforward_nm: np.ndarray


class StanceController:
    def __init__(self, profile: Profile, kin: RobotKinematics):
        self.kp = profile.gains.lock_kp_nm_per_rad
        self.kd = profile.gains.lock_kd_nm_s_per_rad
        self.n_wheels = len(profile.wheels)
        self.wrench = StanceWrench(kin)
        self.support = WeightSupport(kin, kin.mass_kg * GRAVITY_M_S2)
        self._loads: LoadShift | None = None
        self._tau_ff, self._t_ff_s = np.zeros(12), -np.inf
        self._q_des_rad: np.ndarray | None = None
        self._dq_des_rad_s: np.ndarray | None = None

    def reset(self, state: SensorState) -> None:
        """The weight (the model's, until `set_weight`) shared over all four feet as they stand now."""
        self._loads = None
        self._tau_ff, self._t_ff_s = np.zeros(12), -np.inf
        self.shift_load(state, ALL_FEET, 0.0)

    def set_target(self, q_des_rad: np.ndarray, dq_des_rad_s: np.ndarray | None = None) -> None:
        """The joint angles (12) to hold, and their rates (12; None: zero)."""
        self._q_des_rad, self._dq_des_rad_s = q_des_rad, dq_des_rad_s

    def compute(self, state: SensorState, t_s: float) -> tuple[Command, StanceInfo]:
        """PD around the target with the weight fed forward, wheels held."""
        if self._loads is None or self._q_des_rad is None:
            raise RuntimeError("StanceController: reset(state) and set_target(q) come before compute")
        cmd = Command.joint_pd(self._q_des_rad, self.kp, self.kd, self.n_wheels)
        if self._dq_des_rad_s is not None:
            cmd.dq_des_rad_s = self._dq_des_rad_s
        if t_s >= self._t_ff_s + FEEDFORWARD_PERIOD_S:
            self._tau_ff = self.support.torques(state.q_joint_rad, state.imu_quat_wxyz, self._loads.at(t_s))
            self._t_ff_s = t_s
        cmd.tau_joint_nm = self._tau_ff.copy()
        cmd.tau_wheel_nm = -WHEEL_HOLD_NM_S_PER_RAD * state.wheel_speed_rad_s
        return cmd, StanceInfo(self._tau_ff)

    def shift_load(self, state: SensorState, feet: tuple[int, ...], duration_s: float,
                   delay_s: float = 0.0) -> None:
        """Move the fed-forward weight onto `feet` over duration_s, starting delay_s from now (the share is
        computed for the present stance)."""
        q, quat = state.q_joint_rad, state.imu_quat_wxyz
        now = self.support.loads(q, quat, ALL_FEET) if self._loads is None else self._loads.at(state.t_s)
        self._loads = LoadShift(now, self.support.loads(q, quat, feet), state.t_s + delay_s, max(duration_s, 1e-3))

    def weight_sample_n(self, state: SensorState) -> float:
        """The weight on the feet from the joint torques, quasi-static: Σ f_z (heading frame)."""
        s = state
        f = self.wrench.foot_forces_base(s.q_joint_rad, s.dq_joint_rad_s, s.tau_joint_nm, s.imu_quat_wxyz,
                                         s.imu_acc_m_s2, s.imu_gyro_rad_s, np.zeros(3), np.zeros(12))
        return float((f @ tilt_rotation(s.imu_quat_wxyz).T)[:, 2].sum())

    def set_weight(self, state: SensorState, weight_n: float) -> None:
        """Carry this weight on all four feet from now on (e.g. the measured one, payload included)."""
        self.support.weight_n = weight_n
        self.shift_load(state, ALL_FEET, 0.2)
