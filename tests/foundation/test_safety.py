"""The safety layer: torque limits on the servo law, stops on NaN and on joints out of range or too fast,
wheel torque and speed limits, and the safe command."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadcal.robot import Command, SensorState
from quadcal.errors import SafetyStop
from quadcal.safety import SafetyLayer

TAU = 33.5


@pytest.fixture(scope="module")
def rw(a1_rw_profile_file):
    return a1_rw_profile_file.profile


@pytest.fixture
def layer(rw):
    return SafetyLayer(rw)


def _state(profile, **over):
    q = np.tile(profile.gains.stand_q_rad, 4).astype(float)
    fields = dict(t_s=1.0, q_joint_rad=q, dq_joint_rad_s=np.zeros(12), tau_joint_nm=np.zeros(12),
                  imu_quat_wxyz=np.array([1.0, 0, 0, 0]), imu_gyro_rad_s=np.zeros(3),
                  imu_acc_m_s2=np.array([0.0, 0.0, 9.81]), wheel_speed_rad_s=np.zeros(len(profile.wheels)),
                  foot_force_raw=np.full(4, 40.0))
    fields.update(over)
    return SensorState(**fields)


def _servo_total(cmd, state):
    return cmd.tau_joint_nm + cmd.kp_nm_per_rad * (cmd.q_des_rad - state.q_joint_rad) + \
        cmd.kd_nm_s_per_rad * (cmd.dq_des_rad_s - state.dq_joint_rad_s)


# --- joint torque -------------------------------------------------------------------------------------
def test_feed_forward_clamped(layer, rw):
    s = _state(rw)
    cmd = Command.zero(2)
    cmd.tau_joint_nm[:] = np.array([50.0, -50.0, 10.0] * 4)
    out = layer.filter(cmd, s)
    np.testing.assert_allclose(out.tau_joint_nm, [TAU, -TAU, 10.0] * 4)
    assert layer.counters.torque_clamped_ticks == 1
    np.testing.assert_array_equal(cmd.tau_joint_nm, [50.0, -50.0, 10.0] * 4)  # input not modified


def test_total_servo_torque_clamped(layer, rw):
    s = _state(rw, dq_joint_rad_s=np.full(12, 0.5))
    cmd = Command.joint_pd(s.q_joint_rad + np.array([0.4, -0.4, 0.1] * 4), 60.0, 2.0, 2)  # feedback 23-25 N m
    cmd.tau_joint_nm[:] = np.array([20.0, -20.0, 5.0] * 4)
    out = layer.filter(cmd, s)
    total = _servo_total(out, s)
    assert np.all(np.abs(total) <= TAU + 1e-9)
    np.testing.assert_allclose(total[0], min(20.0 + 60 * 0.4 - 1.0, TAU))
    np.testing.assert_allclose(total[1], max(-20.0 - 60 * 0.4 - 1.0, -TAU))
    assert np.all(np.abs(out.tau_joint_nm) <= TAU)
    # gains and targets pass through untouched
    np.testing.assert_array_equal(out.kp_nm_per_rad, cmd.kp_nm_per_rad)
    np.testing.assert_array_equal(out.q_des_rad, cmd.q_des_rad)


def test_feed_forward_stays_within_limit_when_feedback_alone_exceeds_it(layer, rw):
    """A large position error (feedback 100 N m) must not turn into a feed-forward beyond the motor limit."""
    s = _state(rw)
    cmd = Command.joint_pd(s.q_joint_rad + 1.0, 100.0, 0.0, 2)
    out = layer.filter(cmd, s)
    assert np.all(np.abs(_servo_total(out, s)) <= TAU + 1e-9)
    assert np.all(np.abs(out.tau_joint_nm) <= TAU + 1e-9), out.tau_joint_nm


def test_command_within_limits_passes_unchanged(layer, rw):
    """Nothing beyond a limit: the command comes back as it was and no clamp is counted."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        s = _state(rw, dq_joint_rad_s=rng.uniform(-1, 1, 12))
        cmd = Command.joint_pd(s.q_joint_rad + rng.uniform(-0.1, 0.1, 12), 47.0, 1.3, 2)
        cmd.tau_joint_nm[:] = rng.uniform(-7, 7, 12)
        cmd.tau_wheel_nm[:] = rng.uniform(-4, 4, 2)
        assert np.abs(_servo_total(cmd, s)).max() < TAU
        out = layer.filter(cmd, s)
        np.testing.assert_allclose(out.tau_joint_nm, cmd.tau_joint_nm, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(out.tau_wheel_nm, cmd.tau_wheel_nm)
    assert layer.counters.wheel_torque_clamped_ticks == 0
    assert layer.counters.torque_clamped_ticks == 0, "clamps counted although no torque was beyond the limit"


@settings(max_examples=100, deadline=None)
@given(st.floats(-80, 80), st.floats(0, 120), st.floats(-1, 1), st.floats(0, 5), st.floats(-5, 5))
def test_total_servo_torque_always_within_limit(rw, tau_ff, kp, err, kd, derr):
    layer = SafetyLayer(rw)
    s = _state(rw)
    cmd = Command.joint_pd(s.q_joint_rad + err, kp, kd, 2)
    cmd.dq_des_rad_s[:] = derr
    cmd.tau_joint_nm[:] = tau_ff
    out = layer.filter(cmd, s)
    assert np.all(np.abs(_servo_total(out, s)) <= TAU + 1e-9)


# --- stops --------------------------------------------------------------------------------------------
COMMAND_FIELDS = ("tau_joint_nm", "q_des_rad", "dq_des_rad_s", "kp_nm_per_rad", "kd_nm_s_per_rad", "tau_wheel_nm")
STATE_FIELDS = ("q_joint_rad", "dq_joint_rad_s", "tau_joint_nm", "imu_quat_wxyz", "imu_gyro_rad_s",
                "imu_acc_m_s2", "wheel_speed_rad_s", "foot_force_raw")


@pytest.mark.parametrize("bad", [np.nan, np.inf])
@pytest.mark.parametrize("name", COMMAND_FIELDS)
def test_non_finite_command_stops(layer, rw, name, bad):
    s = _state(rw)
    cmd = Command.joint_pd(s.q_joint_rad, 20.0, 1.0, 2)
    getattr(cmd, name)[0] = bad
    with pytest.raises(SafetyStop, match=name):
        layer.filter(cmd, s)


@pytest.mark.parametrize("name", STATE_FIELDS)
def test_non_finite_state_stops(layer, rw, name):
    s = _state(rw)
    values = getattr(s, name).copy()
    values[0] = np.nan
    s = dataclasses.replace(s, **{name: values})
    with pytest.raises(SafetyStop, match=name):
        layer.filter(Command.zero(2), s)


@pytest.mark.parametrize("joint", range(12))
@pytest.mark.parametrize("side", [0, 1])
def test_joint_beyond_range_plus_margin_stops(layer, rw, joint, side):
    lim = rw.limits
    ranges = [lim.hip_rad, lim.thigh_rad, lim.calf_rad]
    edge = ranges[joint % 3][side]
    sign = 1.0 if side == 1 else -1.0
    q = np.tile(rw.gains.stand_q_rad, 4).astype(float)
    q[joint] = edge + sign * (lim.position_margin_rad - 0.01)  # within the margin: fine
    layer.filter(Command.zero(2), _state(rw, q_joint_rad=q))
    q[joint] = edge + sign * (lim.position_margin_rad + 0.01)
    with pytest.raises(SafetyStop, match="outside its range"):
        layer.filter(Command.zero(2), _state(rw, q_joint_rad=q))


def test_joint_speed_beyond_limit_stops(layer, rw):
    dq = np.zeros(12)
    dq[5] = -rw.limits.velocity_rad_s * 0.99
    layer.filter(Command.zero(2), _state(rw, dq_joint_rad_s=dq))
    dq[5] = -rw.limits.velocity_rad_s * 1.01
    with pytest.raises(SafetyStop, match="FL_calf"):
        layer.filter(Command.zero(2), _state(rw, dq_joint_rad_s=dq))


# --- wheels -------------------------------------------------------------------------------------------
def test_wheel_torque_clamped(layer, rw):
    cmd = Command.zero(2)
    cmd.tau_wheel_nm[:] = [9.0, -7.0]
    out = layer.filter(cmd, _state(rw))
    np.testing.assert_allclose(out.tau_wheel_nm, [5.0, -5.0])
    assert layer.counters.wheel_torque_clamped_ticks == 1


def test_wheel_torque_zeroed_only_in_the_direction_that_overspeeds(layer, rw):
    w_max = np.array([w.speed_max_rad_s for w in rw.wheels])
    s = _state(rw, wheel_speed_rad_s=np.array([w_max[0] * 1.01, -w_max[1] * 1.01]))
    cmd = Command.zero(2)
    cmd.tau_wheel_nm[:] = [2.0, -3.0]  # both would spin faster
    np.testing.assert_array_equal(layer.filter(cmd, s).tau_wheel_nm, [0.0, 0.0])
    assert layer.counters.wheel_speed_limited_ticks == 1
    cmd.tau_wheel_nm[:] = [-2.0, 3.0]  # both brake: allowed
    np.testing.assert_array_equal(layer.filter(cmd, s).tau_wheel_nm, [-2.0, 3.0])
    # below the limit, any direction is allowed
    slow = _state(rw, wheel_speed_rad_s=w_max * 0.9)
    cmd.tau_wheel_nm[:] = [2.0, 8.0]
    np.testing.assert_array_equal(layer.filter(cmd, slow).tau_wheel_nm, [2.0, 5.0])


def test_safe_command_is_damping_with_zero_wheel_torque(layer, rw):
    cmd = layer.safe_command()
    assert cmd.damping_only
    assert cmd.tau_wheel_nm.shape == (len(rw.wheels),)
    np.testing.assert_array_equal(cmd.tau_wheel_nm, 0.0)
    np.testing.assert_array_equal(cmd.tau_joint_nm, 0.0)
    np.testing.assert_array_equal(cmd.kp_nm_per_rad, 0.0)
    # the safe command passes the filter as it is
    out = layer.filter(cmd, _state(rw))
    assert out.damping_only
    np.testing.assert_array_equal(out.tau_wheel_nm, 0.0)


def test_safe_command_for_a_robot_without_wheels(a1_profile_file):
    p = a1_profile_file.profile
    cmd = SafetyLayer(p).safe_command()
    assert cmd.damping_only and cmd.tau_wheel_nm.shape == (0,)
