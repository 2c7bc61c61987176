"""Leg odometry on rolling feet: a base moving at a known velocity over feet that roll without slipping."""

import numpy as np
import pytest

from quadcal.control.estimator import LegImuEstimator
from quadcal.model.kinematics import RobotKinematics
from quadcal.model.standing import FOOT_RADIUS_M
from quadcal.profile import load_profile
from quadcal.robot import SensorState

DT_S = 0.001


def _walk_over_rolling_feet(radius_m: float, v_x_m_s: float, seconds: float) -> tuple[np.ndarray, float]:
    """(estimated base position, the feet's rolled angle) after `seconds` of the base moving at v_x along world
    x (level, no rotation) over four stance feet that roll: with the hips at 0 each calf turns about y at
    θ̇ = q̇_thigh + q̇_calf and its sphere's centre moves at r θ̇ along x (the contact point stays), so in the base
    frame the foot moves at (r θ̇ − v_x, 0, 0). The estimator is given FOOT_RADIUS_M, the true radius is
    radius_m."""
    kin = RobotKinematics(load_profile("a1_rw").profile)
    q = np.tile([0.0, 0.85, -1.7], 4)
    still = SensorState(t_s=0.0, q_joint_rad=q, dq_joint_rad_s=np.zeros(12), tau_joint_nm=np.zeros(12),
                        imu_quat_wxyz=np.array([1.0, 0.0, 0.0, 0.0]), imu_gyro_rad_s=np.zeros(3),
                        imu_acc_m_s2=np.array([0.0, 0.0, 9.81]), wheel_speed_rad_s=np.zeros(2),
                        foot_force_raw=np.zeros(4))
    est = LegImuEstimator(kin, DT_S, foot_roll_radius_m=FOOT_RADIUS_M)
    est.reset(still, np.zeros(3))
    rolled_rad = 0.0
    for _ in range(int(round(seconds / DT_S))):
        jac = kin.leg_jacobians_base(q)
        dq = np.zeros(12)
        for leg in range(4):
            j = jac[leg]  # x and z rows over (thigh, calf): J dq = (r θ̇ − v_x, ·, 0)
            a = np.array([[j[0, 1] - radius_m, j[0, 2] - radius_m], [j[2, 1], j[2, 2]]])
            dq[3 * leg + 1:3 * leg + 3] = np.linalg.solve(a, [-v_x_m_s, 0.0])
        out = est.update(SensorState(**{**still.__dict__, "q_joint_rad": q.copy(), "dq_joint_rad_s": dq}),
                         np.ones(4, bool))
        rolled_rad += (dq[1] + dq[2]) * DT_S
        q = q + dq * DT_S
    return out.pos_world_m, rolled_rad


def test_rolling_feet_do_not_shorten_the_distance() -> None:
    """0.3 m/s for 0.5 s (0.15 m): with the feet's true 2 cm radius the estimate is within 1.5 mm of the base's
    travel; feet that do not roll (radius 0, a point foot) are what the rolling terms then overcount, by the
    roll distance r θ."""
    pos, rolled = _walk_over_rolling_feet(FOOT_RADIUS_M, 0.3, 0.5)
    assert FOOT_RADIUS_M * abs(rolled) > 0.01  # the feet rolled more than a centimetre
    assert pos[0] == pytest.approx(0.15, abs=1.5e-3)
    assert abs(pos[1]) < 1e-9 and abs(pos[2]) < 2e-4  # (z: the Euler steps of q)
    point, rolled_point = _walk_over_rolling_feet(0.0, 0.3, 0.5)
    assert point[0] - 0.15 == pytest.approx(FOOT_RADIUS_M * rolled_point, abs=1.5e-3)
