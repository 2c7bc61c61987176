"""MIT mini-cheetah packing, and MitWheels against MitMotorSim over python-can's virtual bus."""

import math
import threading
import uuid

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from quadcal.backends.hardware import can_mit as mit
from quadcal.backends.hardware.can_bus import open_bus
from quadcal.backends.hardware.mit_sim import MitMotorSim
from quadcal.backends.hardware.wheel_driver import WheelDriver
from quadcal.errors import InputError

R = mit.MitRanges()
WHEEL = mit.MitRanges(v_min_rad_s=-500.0, v_max_rad_s=500.0, t_min=-5.0, t_max=5.0)
NODES = (1, 2)


@pytest.mark.parametrize("bits", [12, 16])
def test_range_edges_and_clamping(bits):
    top = (1 << bits) - 1
    assert mit.float_to_uint(-12.5, -12.5, 12.5, bits) == 0
    assert mit.float_to_uint(12.5, -12.5, 12.5, bits) == top
    assert mit.float_to_uint(-1e9, -12.5, 12.5, bits) == 0
    assert mit.float_to_uint(math.inf, -12.5, 12.5, bits) == top
    assert mit.uint_to_float(0, -12.5, 12.5, bits) == -12.5
    assert mit.uint_to_float(top, -12.5, 12.5, bits) == pytest.approx(12.5)
    with pytest.raises(InputError):
        mit.float_to_uint(math.nan, -12.5, 12.5, bits)


@given(st.floats(-65.0, 65.0), st.sampled_from([12, 16]))
def test_round_trip_within_one_quantum(x, bits):
    quantum = 130.0 / ((1 << bits) - 1)
    back = mit.uint_to_float(mit.float_to_uint(x, -65.0, 65.0, bits), -65.0, 65.0, bits)
    assert abs(back - x) <= quantum


def test_command_bit_layout():
    p, v, kp, kd, t = 0x1234, 0xABC, 0x123, 0x456, 0x789
    cmd = mit.MitCommand(mit.uint_to_float(p, R.p_min_rad, R.p_max_rad, 16),
                         mit.uint_to_float(v, R.v_min_rad_s, R.v_max_rad_s, 12),
                         mit.uint_to_float(kp, R.kp_min, R.kp_max, 12), mit.uint_to_float(kd, R.kd_min, R.kd_max, 12),
                         mit.uint_to_float(t, R.t_min, R.t_max, 12))
    assert mit.pack_command(cmd, R) == bytes.fromhex("1234abc123456789")
    back = mit.unpack_command(bytes.fromhex("1234abc123456789"), R)
    for name in ("p_rad", "v_rad_s", "kp", "kd", "t"):
        assert getattr(back, name) == pytest.approx(getattr(cmd, name)), name


def test_command_edges_and_clamping():
    low = mit.MitCommand(-99.0, -1e6, -1.0, -1.0, -1e3)
    high = mit.MitCommand(99.0, 1e6, 1e4, 1e4, 1e3)
    assert mit.pack_command(low, R) == bytes(8)
    assert mit.pack_command(high, R) == bytes([0xFF] * 8)
    assert mit.pack_command(mit.MitCommand(R.p_min_rad, R.v_min_rad_s, 0.0, 0.0, R.t_min), R) == bytes(8)


def test_reply_layout_and_round_trip():
    assert mit.pack_reply(mit.MitReply(7, R.p_max_rad, R.v_min_rad_s, R.t_max), R) == bytes.fromhex("07ffff000fff")
    reply = mit.MitReply(2, 1.0, -3.0, 4.0)
    back = mit.unpack_reply(mit.pack_reply(reply, R), R)
    assert back.node_id == 2
    assert abs(back.p_rad - 1.0) <= 25 / 65535 and abs(back.v_rad_s + 3.0) <= 130 / 4095
    assert abs(back.t - 4.0) <= 36 / 4095


def test_special_frames():
    assert mit.ENTER_MOTOR_MODE.hex() == "fffffffffffffffc"
    assert mit.EXIT_MOTOR_MODE.hex() == "fffffffffffffffd"
    assert mit.ZERO_POSITION.hex() == "fffffffffffffffe"


@pytest.fixture
def buses():
    channel = f"mit-{uuid.uuid4()}"
    host, motors = open_bus("virtual", channel), open_bus("virtual", channel)
    yield host, motors
    for bus in (host, motors):
        bus.shutdown()


def test_torque_out_speed_back(buses):
    host, motors = buses
    speeds = np.array([350.0, -120.0])
    sim = MitMotorSim(motors, NODES, lambda: speeds, ranges=WHEEL)
    wheels = mit.MitWheels(host, NODES, ranges=WHEEL)
    assert isinstance(wheels, WheelDriver)
    wheels.enable()
    sim.step(0.0)
    assert sim.motor_mode.all()
    wheels.set_torque(np.array([1.0, -2.0]))
    assert np.allclose(sim.step(0.001), [1.0, -2.0], atol=10.0 / 4095)
    fb = wheels.poll()
    assert np.allclose(fb.speed_rad_s, speeds, atol=1000.0 / 4095) and fb.errors == () and fb.age_s < 1.0
    wheels.set_torque(np.array([50.0, -50.0]))  # beyond the range: clamped on the host
    assert np.allclose(sim.step(0.002), [5.0, -5.0])
    wheels.safe_stop()
    assert np.allclose(sim.step(0.003), 0.0) and not sim.motor_mode.any()


def test_await_setpoints_waits_for_every_motor_in_motor_mode(buses):
    host, motors = buses
    sim = MitMotorSim(motors, NODES, lambda: np.zeros(2), ranges=WHEEL)
    wheels = mit.MitWheels(host, NODES, ranges=WHEEL)
    assert sim.await_setpoints(0.5)  # not in motor mode: nothing to wait for
    wheels.enable()
    sim.step(0.0)
    sim.await_setpoints(0.0)
    timer = threading.Timer(0.02, wheels.set_torque, (np.array([1.0, -2.0]),))
    timer.start()
    assert sim.await_setpoints(2.0)
    timer.join()
    np.testing.assert_allclose(sim.applied_torque_nm(), [1.0, -2.0], atol=10.0 / 4095)
    assert not sim.await_setpoints(0.05)


def test_speed_beyond_range_is_an_error(buses):
    host, motors = buses
    sim = MitMotorSim(motors, NODES, lambda: np.array([400.0, 0.0]))
    wheels = mit.MitWheels(host, NODES)
    wheels.enable()
    sim.step(0.0)
    fb = wheels.poll()
    assert fb.speed_rad_s[0] == pytest.approx(65.0)
    assert len(fb.errors) == 1 and fb.errors[0].startswith("MIT motor 1")


def test_torque_constant_sends_current(buses):
    host, motors = buses
    sim = MitMotorSim(motors, NODES, lambda: np.zeros(2), ranges=WHEEL, kt_nm_per_a=0.5)
    wheels = mit.MitWheels(host, NODES, ranges=WHEEL, kt_nm_per_a=0.5)
    wheels.enable()
    wheels.set_torque(np.array([1.0, 2.0]))  # 2 A and 4 A on the wire
    assert np.allclose(sim.step(0.0), [1.0, 2.0], atol=0.01)
    assert np.allclose(sim.step(0.001), [1.0, 2.0], atol=0.01)
    wheels.set_torque(np.array([3.0, 0.0]))  # 6 A: clamped to the 5 A range, 2.5 N·m
    assert sim.step(0.002)[0] == pytest.approx(2.5)


def test_bad_motor_id_and_torque(buses):
    host, _ = buses
    with pytest.raises(InputError):
        mit.MitWheels(host, (1, 256))
    with pytest.raises(InputError):
        mit.MitWheels(host, NODES).set_torque(np.array([math.inf, 0.0]))
