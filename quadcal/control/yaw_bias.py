"""The gyro's yaw bias, measured while the robot stands on feet that do not move, and taken out of the IMU.

The IMU's onboard filter pulls roll and pitch toward gravity but integrates the yaw rate alone, so a yaw-rate
bias b turns its heading by b t: walking a beam on that heading drifts sideways by ≈ v b t² / 2 (0.2 m/s and
5 mrad/s: 10 cm in 14 s). While the feet stand still, the body's true yaw changes only as the line through the
feet turns the other way in the base frame, so over a stand of length T

    b = (∫ ω_z dt + Δψ_feet) / T,

ψ_feet the heading, in the base frame, of the line from the rear feet's midpoint to the front feet's, and ω_z
the gyro's base-z rate (the base within a few degrees of level: ω_z is the world yaw rate). `corrected` then
turns the IMU's attitude by −b (t − t₀) about world z (t₀ the first tick) and takes b off the gyro's z rate.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from quadcal.model.kinematics import RobotKinematics
from quadcal.robot import SensorState


def feet_heading_base_rad(feet_base_m: np.ndarray) -> float:
    """ψ_feet: heading in the base frame of the rear-midpoint → front-midpoint line of (4, 3) feet (FR, FL, RR,
    RL)."""
    d = feet_base_m[:2].mean(axis=0) - feet_base_m[2:].mean(axis=0)
    return math.atan2(float(d[1]), float(d[0]))


class StandYawBias:
    """Accumulate `stand(state)` ticks while the feet stand still, then `corrected(state)` with the bias found."""

    def __init__(self, kin: RobotKinematics, control_dt_s: float):
        self.kin = kin
        self.dt_s = control_dt_s
        self.bias_rad_s: float | None = None
        self._t0_s: float | None = None
        self._gyro_integral_rad = 0.0
        self._stand_s = 0.0
        self._heading0_rad = 0.0
        self._heading_rad = 0.0
        self._rate_rad_s = 0.0

    def stand(self, state: SensorState) -> None:
        """One tick standing on still feet."""
        heading = feet_heading_base_rad(self.kin.foot_positions_base(state.q_joint_rad))
        rate = float(state.imu_gyro_rad_s[2])
        if self._t0_s is None:
            self._t0_s, self._heading0_rad = state.t_s, heading
        else:  # the tick that ended here, by the trapezoid rule
            self._gyro_integral_rad += 0.5 * (self._rate_rad_s + rate) * self.dt_s
            self._stand_s += self.dt_s
        self._heading_rad, self._rate_rad_s = heading, rate

    def finish(self) -> float:
        """The bias b (rad/s) from the stand so far (0 for a stand under two ticks)."""
        if self._stand_s <= 0.0:
            self.bias_rad_s = 0.0
        else:
            self.bias_rad_s = (self._gyro_integral_rad + self._heading_rad - self._heading0_rad) / self._stand_s
        return self.bias_rad_s

    def corrected(self, state: SensorState) -> SensorState:
        """The state with the bias out of the IMU's heading and yaw rate (unchanged before `finish`)."""
        if self.bias_rad_s is None or self._t0_s is None:
            return state
        half = -0.5 * self.bias_rad_s * (state.t_s - self._t0_s)
        w, x, y, z = state.imu_quat_wxyz
        c, s = math.cos(half), math.sin(half)  # q_z(−b t) ⊗ q: the turn about world z
        quat = np.array([c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w])
        gyro = np.array(state.imu_gyro_rad_s, float)
        gyro[2] -= self.bias_rad_s
        return dataclasses.replace(state, imu_quat_wxyz=quat, imu_gyro_rad_s=gyro)
