"""The gyro yaw bias from a stand on still feet, and its removal from the IMU's heading and rate."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from quadcal.control.yaw_bias import StandYawBias, feet_heading_base_rad
from quadcal.robot import SensorState
from quadcal.rotations import quat_wxyz_to_rpy, rpy_to_quat_wxyz

DT_S, BIAS_RAD_S = 0.001, 0.004
FEET_WORLD_M = np.array([[0.23, -0.01, 0.0], [0.13, 0.0, 0.0], [-0.13, 0.01, 0.0], [-0.23, 0.0, 0.0]])


def _true_yaw(t_s: float) -> float:
    """The body sways in yaw while it stands (a start transient): 20 mrad peak."""
    return 0.02 * np.sin(2 * np.pi * 1.3 * t_s)


def _state(t_s: float) -> SensorState:
    """The IMU reads the true yaw plus the bias's drift b t, and the true rate plus b; q_joint carries t."""
    rate = 0.02 * 2 * np.pi * 1.3 * np.cos(2 * np.pi * 1.3 * t_s)
    z12 = np.zeros(12)
    return SensorState(t_s=t_s, q_joint_rad=np.full(12, t_s), dq_joint_rad_s=z12, tau_joint_nm=z12,
                       imu_quat_wxyz=rpy_to_quat_wxyz(0.01, -0.02, _true_yaw(t_s) + BIAS_RAD_S * t_s),
                       imu_gyro_rad_s=np.array([0.0, 0.0, rate + BIAS_RAD_S]), imu_acc_m_s2=np.zeros(3),
                       wheel_speed_rad_s=np.zeros(0), foot_force_raw=np.zeros(4))


def _kinematics() -> SimpleNamespace:
    """Feet fixed in the world, seen from a base at the true yaw: p_b = R_z(−ψ) p_w."""
    def feet_base(q: np.ndarray) -> np.ndarray:
        c, s = np.cos(_true_yaw(q[0])), np.sin(_true_yaw(q[0]))
        return FEET_WORLD_M @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return SimpleNamespace(foot_positions_base=feet_base)


def test_the_feet_heading_is_the_rear_to_front_line() -> None:
    assert feet_heading_base_rad(FEET_WORLD_M) == pytest.approx(np.arctan2(-0.01, 0.36))


def test_the_bias_is_found_despite_the_sway_and_taken_out_of_the_heading() -> None:
    est = StandYawBias(_kinematics(), DT_S)  # type: ignore[arg-type]
    n = 1000
    for k in range(n + 1):
        est.stand(_state(k * DT_S))
    # the trapezoid rule's error on the sway, (T dt²/12) max|r''| ≈ 1e-6 rad over the 1 s stand, sets the tolerance
    assert est.finish() == pytest.approx(BIAS_RAD_S, abs=2e-6)
    later = est.corrected(_state(3.0))
    roll, pitch, yaw = quat_wxyz_to_rpy(later.imu_quat_wxyz)
    assert yaw == pytest.approx(_true_yaw(3.0), abs=1e-5)  # 3 s × 2e-6 rad/s of the residual, at most
    assert (roll, pitch) == pytest.approx((0.01, -0.02), abs=1e-9)
    assert later.imu_gyro_rad_s[2] == pytest.approx(_state(3.0).imu_gyro_rad_s[2] - est.bias_rad_s)


def test_without_a_finished_stand_the_state_is_unchanged() -> None:
    est = StandYawBias(_kinematics(), DT_S)  # type: ignore[arg-type]
    state = _state(0.5)
    assert est.corrected(state) is state
