"""LowCmd / LowState codecs: layout, sizes, CRC, round trips, and the Command / SensorState mapping."""

import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from quadcal.robot import Command, SensorState
from quadcal.backends.hardware.crc import crc32_core
from quadcal.backends.hardware.unitree_lowlevel import (
    LOWCMD_SIZE, LOWLEVEL, LOWSTATE_SIZE, MODE_DAMPING, MODE_SERVO, POS_STOP_F, VEL_STOP_F, BadPacket, Imu,
    LowCmd, LowState, MotorCmd, MotorState, command_to_lowcmd, lowcmd_to_command, lowstate_to_sensors,
    sensors_to_lowstate)
from quadcal.errors import BackendError

F32 = np.finfo(np.float32)
# The codec copies float32 bytes unchanged, so the wire carries every float32, subnormals included. The edges
# are exact float32 values (a decimal such as 3.4028235e38 is not, and hypothesis refuses what float32 rounds).
f32 = st.floats(width=32, allow_nan=True, allow_infinity=True, allow_subnormal=True)
f32_edges = st.sampled_from([float(np.float32(x)) for x in (
    0.0, -0.0, math.inf, -math.inf, math.nan, F32.max, -F32.max, F32.smallest_subnormal, F32.tiny,
    POS_STOP_F, VEL_STOP_F)])
floats = st.one_of(f32, f32_edges)


def f32_array(shape):
    return hnp.arrays(np.float32, shape, elements=floats)


def int_array(dtype, shape):
    return hnp.arrays(dtype, shape)


motor_cmds = st.builds(MotorCmd, mode=int_array(np.uint8, 20), q_rad=f32_array(20), dq_rad_s=f32_array(20),
                       tau_nm=f32_array(20), kp_nm_per_rad=f32_array(20), kd_nm_s_per_rad=f32_array(20))
header = dict(level_flag=st.integers(0, 255), comm_version=st.integers(0, 0xFFFF), robot_id=st.integers(0, 0xFFFF),
              sn=st.integers(0, 0xFFFFFFFF), bandwidth=st.integers(0, 255))
low_cmds = st.builds(LowCmd, motor=motor_cmds, led_rgb=int_array(np.uint8, (4, 3)),
                     wireless_remote=int_array(np.uint8, 40), **header)
motor_states = st.builds(MotorState, mode=int_array(np.uint8, 20), q_rad=f32_array(20), dq_rad_s=f32_array(20),
                         ddq_rad_s2=f32_array(20), tau_est_nm=f32_array(20), q_raw_rad=f32_array(20),
                         dq_raw_rad_s=f32_array(20), ddq_raw_rad_s2=f32_array(20),
                         temperature_c=int_array(np.int8, 20))
imus = st.builds(Imu, quat_wxyz=f32_array(4), gyro_rad_s=f32_array(3), acc_m_s2=f32_array(3), rpy_rad=f32_array(3),
                 temperature_c=st.integers(-128, 127))
low_states = st.builds(LowState, imu=imus, motor=motor_states, foot_force=int_array(np.int16, 4),
                       foot_force_est=int_array(np.int16, 4), tick=st.integers(0, 0xFFFFFFFF),
                       wireless_remote=int_array(np.uint8, 40), **header)


def assert_same(a, b):
    """Dataclass fields equal, NaN equal to NaN, recursively."""
    for name, va in vars(a).items():
        vb = getattr(b, name)
        if hasattr(va, "__dataclass_fields__"):
            assert_same(va, vb)
        elif isinstance(va, np.ndarray):
            assert np.array_equal(va, vb, equal_nan=va.dtype.kind == "f"), name
        else:
            assert va == vb, name


@settings(max_examples=60, deadline=None)
@given(low_cmds)
def test_lowcmd_round_trip(lc):
    buf = lc.pack()
    assert len(buf) == LOWCMD_SIZE == 730
    back = LowCmd.unpack(buf)
    assert_same(lc, back)
    assert back.pack() == buf


@settings(max_examples=60, deadline=None)
@given(low_states)
def test_lowstate_round_trip(ls):
    buf = ls.pack()
    assert len(buf) == LOWSTATE_SIZE == 891
    back = LowState.unpack(buf)
    assert_same(ls, back)
    assert back.pack() == buf


def test_lowcmd_layout_offsets():
    lc = LowCmd(sn=0x01020304)
    lc.motor.mode[5] = MODE_SERVO
    lc.motor.q_rad[5] = 1.25
    lc.motor.kd_nm_s_per_rad[19] = 3.5
    lc.wireless_remote[0] = 0xAB
    buf = lc.pack()
    assert buf[0] == LOWLEVEL
    assert struct.unpack_from("<I", buf, 5)[0] == 0x01020304
    assert buf[10 + 33 * 5] == MODE_SERVO
    assert struct.unpack_from("<f", buf, 10 + 33 * 5 + 1)[0] == 1.25
    assert struct.unpack_from("<f", buf, 10 + 33 * 19 + 17)[0] == 3.5
    assert buf[682] == 0xAB
    assert struct.unpack_from("<I", buf, 726)[0] == crc32_core(buf[:724])


def test_lowstate_layout_offsets():
    ls = LowState(tick=0xDEADBEEF)
    ls.imu.quat_wxyz[:] = [0.5, 0.25, 0.125, 2.0]
    ls.imu.temperature_c = -7
    ls.motor.q_rad[11] = -1.5
    ls.motor.temperature_c[0] = 42
    ls.foot_force[:] = [1, -2, 3, -4]
    buf = ls.pack()
    assert struct.unpack_from("<4f", buf, 10) == (0.5, 0.25, 0.125, 2.0)
    assert struct.unpack_from("<b", buf, 62)[0] == -7
    assert struct.unpack_from("<f", buf, 63 + 38 * 11 + 1)[0] == -1.5
    assert struct.unpack_from("<b", buf, 63 + 29)[0] == 42
    assert struct.unpack_from("<4h", buf, 823) == (1, -2, 3, -4)
    assert struct.unpack_from("<I", buf, 839)[0] == 0xDEADBEEF
    assert struct.unpack_from("<I", buf, 887)[0] == crc32_core(buf[:884])


@pytest.mark.parametrize("cls, good", [(LowCmd, LowCmd().pack()), (LowState, LowState().pack())])
def test_bad_crc_and_size_rejected(cls, good):
    for i in (0, 100, len(good) - 12, len(good) - 1):  # header, body, last covered bytes, CRC itself
        bad = bytearray(good)
        bad[i] ^= 0x01
        with pytest.raises(BadPacket) as err:
            cls.unpack(bytes(bad))
        assert err.value.reason == "crc"
        assert isinstance(err.value, BackendError)
    for n in (0, len(good) - 1, len(good) + 1):
        with pytest.raises(BadPacket) as err:
            cls.unpack(good[:n] if n < len(good) else good + b"\0")
        assert err.value.reason == "size"


def test_crc_does_not_cover_the_bytes_just_before_it():
    """Unitree checks size//4 - 1 words, so two bytes of LowCmd's `reserve` (724, 725) are not covered."""
    bad = bytearray(LowCmd().pack())
    bad[724] ^= 0xFF
    LowCmd.unpack(bytes(bad))


def pd_command():
    cmd = Command.joint_pd(np.linspace(-1, 1, 12), kp=40.0, kd=1.5, n_wheels=2)
    cmd.tau_joint_nm[:] = np.arange(12) * 0.5
    cmd.dq_des_rad_s[:] = 0.25
    return cmd


def test_command_to_lowcmd_servo():
    cmd = pd_command()
    lc = command_to_lowcmd(cmd)
    m = lc.motor
    assert lc.level_flag == LOWLEVEL
    assert np.all(m.mode[:12] == MODE_SERVO)
    assert np.allclose(m.q_rad[:12], cmd.q_des_rad)
    assert np.allclose(m.kp_nm_per_rad[:12], 40.0) and np.allclose(m.kd_nm_s_per_rad[:12], 1.5)
    assert np.allclose(m.tau_nm[:12], cmd.tau_joint_nm)
    assert np.all(m.q_rad[12:] == 0)


def test_pure_torque_joint_stops_position_and_velocity_terms():
    cmd = Command.zero(n_wheels=0)
    cmd.tau_joint_nm[:] = 2.0
    m = command_to_lowcmd(cmd).motor
    assert np.all(m.q_rad[:12] == np.float32(POS_STOP_F))
    assert np.all(m.dq_rad_s[:12] == np.float32(VEL_STOP_F))
    assert np.all(m.kp_nm_per_rad[:12] == 0) and np.all(m.kd_nm_s_per_rad[:12] == 0)
    back = lowcmd_to_command(LowCmd.unpack(command_to_lowcmd(cmd).pack()), n_wheels=0)
    assert np.all(back.kp_nm_per_rad == 0) and np.all(back.q_des_rad == 0) and np.all(back.dq_des_rad_s == 0)
    assert np.allclose(back.tau_joint_nm, 2.0)


def test_damping_only():
    cmd = Command.zero(n_wheels=2)
    cmd.damping_only = True
    cmd.kd_nm_s_per_rad[0] = 5.0
    m = command_to_lowcmd(cmd).motor
    assert np.all(m.mode[:12] == MODE_DAMPING)
    assert np.all(m.kp_nm_per_rad[:12] == 0) and np.all(m.tau_nm[:12] == 0)
    assert m.kd_nm_s_per_rad[0] == 5.0 and np.all(m.kd_nm_s_per_rad[1:12] > 0)
    back = lowcmd_to_command(command_to_lowcmd(cmd), n_wheels=2)
    assert back.damping_only and back.kd_nm_s_per_rad[0] == 5.0 and np.all(back.kp_nm_per_rad == 0)


def test_lowcmd_to_command_inverts_servo_mapping():
    cmd = pd_command()
    back = lowcmd_to_command(LowCmd.unpack(command_to_lowcmd(cmd).pack()), n_wheels=2)
    assert not back.damping_only
    for name in ("tau_joint_nm", "q_des_rad", "dq_des_rad_s", "kp_nm_per_rad", "kd_nm_s_per_rad"):
        assert np.allclose(getattr(back, name), getattr(cmd, name), atol=1e-6), name
    assert back.tau_wheel_nm.shape == (2,)
    assert all(getattr(back, n).dtype == np.float64 for n in ("q_des_rad", "kp_nm_per_rad", "kd_nm_s_per_rad"))


def test_sensors_round_trip_and_rpy():
    pitch = 0.3
    quat = np.array([math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0])
    s = SensorState(t_s=1.5, q_joint_rad=np.linspace(-1, 1, 12), dq_joint_rad_s=np.linspace(2, 3, 12),
                    tau_joint_nm=np.linspace(-5, 5, 12), imu_quat_wxyz=quat, imu_gyro_rad_s=np.array([0.1, 0.2, 0.3]),
                    imu_acc_m_s2=np.array([0.0, 0.0, 9.81]), wheel_speed_rad_s=np.array([10.0, -20.0]),
                    foot_force_raw=np.array([12.0, -7.0, 32767.0, -32768.0]))
    ls = LowState.unpack(sensors_to_lowstate(s, tick=77, joint_mode=MODE_SERVO).pack())
    assert ls.tick == 77 and (ls.motor.mode[:12] == MODE_SERVO).all() and (ls.motor.mode[12:] == 0).all()
    assert np.allclose(ls.imu.rpy_rad, [0.0, pitch, 0.0], atol=1e-6)
    back = lowstate_to_sensors(ls, t_s=1.5, wheel_speed_rad_s=s.wheel_speed_rad_s)
    for name in ("q_joint_rad", "dq_joint_rad_s", "tau_joint_nm", "imu_quat_wxyz", "imu_gyro_rad_s", "imu_acc_m_s2",
                 "wheel_speed_rad_s"):
        assert np.allclose(getattr(back, name), getattr(s, name), atol=1e-5), name
    assert back.q_joint_rad.dtype == np.float64
    assert list(back.foot_force_raw) == [12.0, -7.0, 32767.0, -32768.0]  # raw int16 through the wire unchanged
