"""The Controller protocol (reset(state), compute(state, t) -> (Command, Info)) on every controller, and what
the set-point setters feed `compute`: the attitude controller's error and time to go against hand values,
the stance controller's PD target, the force tracker's one observer update per tick."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from quadcal.calibration.balance import WheelBalance
from quadcal.calibration.stance_control import StanceController
from quadcal.cimpc.force_tracking import FootTargets, ForceTrackingGains
from quadcal.cimpc.tracking_control import ForceTrackingController
from quadcal.control.attitude_mpc import MIN_TIME_TO_GO_S, AttitudeController, AttitudeMpcResult
from quadcal.control.controller import Controller
from quadcal.control.locomotion import LocomotionController
from quadcal.robot import Command, SensorState


def _state(t_s: float, quat_wxyz: np.ndarray | None = None, n_wheels: int = 2) -> SensorState:
    return SensorState(t_s=t_s, q_joint_rad=np.tile([0.0, 0.8, -1.6], 4), dq_joint_rad_s=np.zeros(12),
                       tau_joint_nm=np.zeros(12),
                       imu_quat_wxyz=np.array([1.0, 0.0, 0.0, 0.0]) if quat_wxyz is None else quat_wxyz,
                       imu_gyro_rad_s=np.array([0.3, -0.4, 0.0]), imu_acc_m_s2=np.zeros(3),
                       wheel_speed_rad_s=np.array([10.0, -20.0])[:n_wheels])


@pytest.mark.parametrize("cls", [LocomotionController, AttitudeController, StanceController, WheelBalance,
                                 ForceTrackingController])
def test_every_controller_has_the_protocol(cls: type) -> None:
    assert issubclass(cls, Controller)


class _RecordingMpc:
    """Stands in for AttitudeMpc: records what it is asked, answers a fixed torque."""

    def __init__(self) -> None:
        self.cfg = SimpleNamespace(wheel_spin_inertia_kgm2=np.array([2e-3, 5e-3]))
        self.calls: list[tuple[np.ndarray, ...]] = []

    def solve(self, err: np.ndarray, rate: np.ndarray, momentum: np.ndarray, time_to_go_s: float
              ) -> AttitudeMpcResult:
        self.calls.append((err, rate, momentum, np.array(time_to_go_s)))
        return AttitudeMpcResult(np.array([1.5, -2.5]), 0.1, "solved")


def test_attitude_controller_error_and_time_to_go_by_hand() -> None:
    mpc = _RecordingMpc()
    hold = Command.joint_pd(np.tile([0.0, 0.8, -1.6], 4), 50.0, 2.0, 2)
    ctrl = AttitudeController(mpc, hold, fall_time_s=0.3)  # type: ignore[arg-type]
    ctrl.reset(_state(1.0))  # released at t = 1.0 s
    pitch = 0.4  # a pure pitch: q = (cos θ/2, 0, sin θ/2, 0)
    cmd, info = ctrl.compute(_state(1.1, np.array([math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0])), 1.1)
    err, rate, momentum, time_to_go = mpc.calls[-1]
    np.testing.assert_allclose(err, [0.0, pitch], atol=1e-12)
    np.testing.assert_array_equal(rate, [0.3, -0.4])
    np.testing.assert_allclose(momentum, [2e-3 * 10.0, 5e-3 * -20.0], rtol=1e-15)
    assert float(time_to_go) == pytest.approx(0.2, abs=1e-12)  # 0.3 s fall, 0.1 s gone
    np.testing.assert_array_equal(cmd.tau_wheel_nm, [1.5, -2.5])
    np.testing.assert_array_equal(cmd.q_des_rad, hold.q_des_rad)
    assert info.status == "solved"
    ctrl.compute(_state(1.5), 1.5)  # past the predicted touchdown: the horizon stays open
    assert float(mpc.calls[-1][3]) == MIN_TIME_TO_GO_S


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
    view = SimpleNamespace(estimate=est, feet_vel_world_m_s=np.zeros((4, 3)), leg_bias_nm=np.zeros(12))

    def update(state: SensorState) -> SimpleNamespace:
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
