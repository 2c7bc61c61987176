"""The Controller protocol (reset(state), compute(state, t) -> (Command, Info)) on every controller, and what
the set-point setters feed `compute`: the attitude controller's error, rate, momentum and time to go against hand
values, the stance controller's PD target, the force tracker's one observer update per tick."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from quadcal.calibration.balance import WheelBalance
from quadcal.calibration.stance_control import StanceController
from quadcal.cimpc.force_tracking import FootTargets, ForceTrackingGains
from quadcal.cimpc.tracking_control import ForceTrackingController
from quadcal.control.attitude_bang_bang import MIN_TIME_TO_GO_S, BangBangAttitude
from quadcal.control.controller import Controller
from quadcal.control.locomotion import LocomotionController
from quadcal.robot import Command, SensorState


def _state(t_s: float, quat_wxyz: np.ndarray | None = None, n_wheels: int = 2) -> SensorState:
    return SensorState(t_s=t_s, q_joint_rad=np.tile([0.0, 0.8, -1.6], 4), dq_joint_rad_s=np.zeros(12),
                       tau_joint_nm=np.zeros(12),
                       imu_quat_wxyz=np.array([1.0, 0.0, 0.0, 0.0]) if quat_wxyz is None else quat_wxyz,
                       imu_gyro_rad_s=np.array([0.3, -0.4, 0.0]), imu_acc_m_s2=np.zeros(3),
                       wheel_speed_rad_s=np.array([10.0, -20.0])[:n_wheels])


@pytest.mark.parametrize("cls", [LocomotionController, BangBangAttitude, StanceController, WheelBalance,
                                 ForceTrackingController])
def test_every_controller_has_the_protocol(cls: type) -> None:
    assert issubclass(cls, Controller)


def test_attitude_controller_error_rate_momentum_and_time_to_go_by_hand() -> None:
    """A single-axis gyrostat per wheel (diagonal inertia), released at rest with the wheels still, then seen
    0.1 s later pitched 0.4 rad, turning at the gyro's rate: the error, rate, momentum and time to go it plans
    from, worked by hand."""
    inertia = np.diag([0.23, 0.47, 0.5])
    spin, tau_max, h_max = np.array([2e-3, 5e-3]), np.array([5.0, 5.0]), np.array([0.4, 1.0])
    hold = Command.joint_pd(np.tile([0.0, 0.8, -1.6], 4), 50.0, 2.0, 2)
    ctrl = BangBangAttitude(inertia, np.eye(3)[:2], spin, tau_max, h_max, hold, fall_time_s=0.3,
                            control_dt_s=1e-3)
    # released at t = 1.0 s at rest, wheels still: L₀ = 0
    ctrl.reset(dataclasses.replace(_state(1.0), imu_gyro_rad_s=np.zeros(3), wheel_speed_rad_s=np.zeros(2)))
    pitched = np.array([math.cos(0.2), 0.0, math.sin(0.2), 0.0])  # pitch 0.4 rad; gyro (0.3, −0.4, 0)
    cmd, info = ctrl.compute(_state(1.1, pitched), 1.1)
    # ρ = −I ω on each wheel's axis (L₀ = 0), not the wheel encoders' (10, −20) rad/s
    np.testing.assert_allclose(info.wheel_momentum_nms, [-0.23 * 0.3, 0.47 * 0.4], rtol=1e-12)
    # pitch: a = 5 / (0.47 − 0.005) = 10.75 rad/s²; closing at 0.4 rad/s with 0.2 s to go it covers at most
    # 0.4·0.2 + a·0.2²/2 = 0.295 rad (the rate limit (1 + 0.188)/0.47 is not reached) < 0.4: full torque, the
    # wheel taking +5 N·m so the body turns back
    assert info.phases[1] == "reach" and cmd.tau_wheel_nm[1] == pytest.approx(5.0, abs=1e-12)
    # roll: no error, turning at 0.3 rad/s: brought back to rest (settle), the wheel pushing the rate down
    assert info.phases[0] == "settle" and cmd.tau_wheel_nm[0] > 0.0
    np.testing.assert_array_equal(cmd.q_des_rad, hold.q_des_rad)
    # pitched 0.1 rad at the same rate: with 0.2 s to go zero is in reach (land or settle), but 0.5 s after the
    # release, past the predicted touchdown, the time to go stays MIN_TIME_TO_GO_S = 0.02 s, in which full
    # torque covers 0.4·0.02 + a·0.02²/2 = 0.0101 rad < 0.1: a reach
    small = np.array([math.cos(0.05), 0.0, math.sin(0.05), 0.0])
    assert ctrl.compute(_state(1.1, small), 1.1)[1].phases[1] != "reach"
    assert ctrl.compute(_state(1.5, small), 1.5)[1].phases[1] == "reach" and MIN_TIME_TO_GO_S == 0.02


def test_stance_controller_holds_the_target_it_is_given(a1_profile_file: Any) -> None:
    from quadcal.model.kinematics import RobotKinematics

    profile = a1_profile_file.profile
    ctrl = StanceController(profile, RobotKinematics(profile))
    state = _state(0.0, n_wheels=0)
    ctrl.reset(state)
    with pytest.raises(RuntimeError, match="set_target"):
        ctrl.compute(state, 0.0)
    q = np.tile([0.05, 0.9, -1.7], 4)
    dq = np.full(12, 0.1)
    ctrl.set_target(q, dq)
    cmd, info = ctrl.compute(state, 0.0)
    np.testing.assert_array_equal(cmd.q_des_rad, q)
    np.testing.assert_array_equal(cmd.dq_des_rad_s, dq)
    assert np.all(cmd.kp_nm_per_rad == profile.gains.lock_kp_nm_per_rad)
    np.testing.assert_array_equal(cmd.tau_joint_nm, info.tau_feedforward_nm)
    ctrl.set_target(q)
    np.testing.assert_array_equal(ctrl.compute(state, 0.001)[0].dq_des_rad_s, np.zeros(12))


def test_force_tracker_updates_the_observer_once_a_tick() -> None:
    updates: list[SensorState] = []
    est = SimpleNamespace(leg_jacobians_base=np.tile(np.eye(3), (4, 1, 1)), rot_base_to_world=np.eye(3),
                          feet_world_m=np.zeros((4, 3)))
    view = SimpleNamespace(estimate=est, feet_vel_world_m_s=np.zeros((4, 3)), leg_gravity_nm=np.zeros(12))

    def update(state: SensorState, planned_loaded: np.ndarray | None = None) -> SimpleNamespace:
        updates.append(state)
        return view

    gains = ForceTrackingGains(np.full(3, 100.0), np.zeros(3))
    ctrl = ForceTrackingController(SimpleNamespace(update=update), gains, 2)  # type: ignore[arg-type]
    first, second = _state(0.0), _state(0.001)
    ctrl.reset(first)
    assert ctrl.observe(first) is view
    ctrl.set_targets(FootTargets(0.0, 0.05, np.full((4, 3), 0.01), np.zeros((4, 3)), np.zeros((4, 3))))
    cmd, info = ctrl.compute(first, 0.0)
    assert updates == [first]  # the policy's view served the torques too
    # identity Jacobians and rotation: τ = K_p (p^d − p) = 100 N/m × 0.01 m per axis (held at the step's end)
    np.testing.assert_allclose(cmd.tau_joint_nm, np.full(12, 1.0), rtol=1e-12)
    np.testing.assert_allclose(cmd.tau_wheel_nm, -0.05 * np.array([10.0, -20.0]), rtol=1e-12)
    ctrl.compute(second, 0.001)  # not observed yet this tick: observes once
    assert updates == [first, second] and info.view is view
