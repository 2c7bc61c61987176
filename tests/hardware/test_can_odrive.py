"""ODrive CAN Simple frames, and OdriveWheels against OdriveSim over python-can's virtual bus."""

import math
import struct
import threading
import time
import uuid

import can
import numpy as np
import pytest

from quadcal.backends.hardware import can_odrive as od
from quadcal.backends.hardware.can_bus import open_bus
from quadcal.backends.hardware.odrive_sim import OdriveSim
from quadcal.backends.hardware.wheel_driver import WheelDriver
from quadcal.errors import BackendError, InputError

NODES = (3, 4)


def test_frame_ids_and_payloads():
    assert od.arbitration_id(3, od.CMD_SET_INPUT_TORQUE) == 0x06E
    assert od.arbitration_id(0x3F, 0x1F) == 0x7FF
    assert od.split_id(0x06E) == (3, od.CMD_SET_INPUT_TORQUE)
    f = od.set_input_torque_frame(1, 1.5)
    assert f.arbitration_id == 0x02E and bytes(f.data) == struct.pack("<f", 1.5) and not f.is_extended_id
    assert bytes(od.set_axis_state_frame(1, od.AXIS_STATE_CLOSED_LOOP).data) == bytes([8, 0, 0, 0])
    assert bytes(od.set_axis_state_frame(1, od.AXIS_STATE_IDLE).data) == bytes([1, 0, 0, 0])
    mode = od.set_controller_mode_frame(2)
    assert mode.arbitration_id == 0x04B and bytes(mode.data) == bytes([1, 0, 0, 0, 1, 0, 0, 0])
    lim = od.set_limits_frame(2, vel_limit_rad_s=4 * math.pi, current_limit_a=30.0)
    assert lim.arbitration_id == 0x04F and struct.unpack("<ff", lim.data) == (2.0, 30.0)
    assert od.estop_frame(2).arbitration_id == 0x042 and od.estop_frame(2).dlc == 0
    assert od.clear_errors_frame(2).arbitration_id == 0x058
    rtr = od.encoder_request_frame(2)
    assert rtr.is_remote_frame and rtr.dlc == 8 and rtr.arbitration_id == 0x049


def test_decoders():
    hb = od.decode_heartbeat(struct.pack("<IBBBB", 0x100, 8, 0, 1, 0))
    assert hb == od.Heartbeat(axis_error=0x100, axis_state=8)
    pos, vel = od.decode_encoder_estimates(struct.pack("<ff", 1.0, -2.0))
    assert pos == pytest.approx(2 * math.pi) and vel == pytest.approx(-4 * math.pi)
    assert od.turns_to_rad(od.rad_to_turns(1.234)) == pytest.approx(1.234)


def test_bad_ids_rejected():
    with pytest.raises(InputError):
        od.arbitration_id(64, 1)
    with pytest.raises(InputError):
        od.arbitration_id(1, 32)


@pytest.fixture
def buses():
    channel = f"odrive-{uuid.uuid4()}"
    host, motors = open_bus("virtual", channel), open_bus("virtual", channel)
    yield host, motors
    for bus in (host, motors):
        bus.shutdown()


def make_sim(bus, speeds, **kwargs):
    return OdriveSim(bus, NODES, lambda: speeds, **kwargs)


def test_torque_out_speed_back_cyclic(buses):
    host, motors = buses
    speeds = np.array([150.0, -42.5])
    sim = make_sim(motors, speeds)
    wheels = od.OdriveWheels(host, NODES, vel_limit_rad_s=400.0, current_limit_a=60.0)
    assert isinstance(wheels, WheelDriver)
    assert wheels.poll().age_s == math.inf
    wheels.enable()
    sim.step(0.0)
    assert list(sim.axis_state) == [od.AXIS_STATE_CLOSED_LOOP] * 2
    wheels.set_torque(np.array([0.5, -0.25]))
    assert np.allclose(sim.step(0.001), [0.5, -0.25])
    fb = wheels.poll()
    assert np.allclose(fb.speed_rad_s, speeds, rtol=1e-6) and fb.age_s < 1.0 and fb.errors == ()
    assert list(wheels.axis_state) == [od.AXIS_STATE_CLOSED_LOOP] * 2


def test_await_setpoints_waits_for_every_axis_in_torque_control(buses):
    """The emulator's lockstep: a setpoint sent before its LowCmd but arriving after it is still waited for;
    without one the wait gives up at its timeout, and idle axes are not waited for."""
    host, motors = buses
    sim = make_sim(motors, np.zeros(2))
    wheels = od.OdriveWheels(host, NODES)
    assert sim.await_setpoints(0.5)  # idle axes: nothing to wait for
    wheels.enable()
    sim.step(0.0)
    sim.await_setpoints(0.0)  # forget enable()'s zero setpoints
    timer = threading.Timer(0.02, wheels.set_torque, (np.array([0.3, -0.2]),))
    timer.start()
    assert sim.await_setpoints(2.0)
    timer.join()
    np.testing.assert_allclose(sim.applied_torque_nm(), [0.3, -0.2], rtol=1e-6)
    t0 = time.monotonic()
    assert not sim.await_setpoints(0.05)  # no setpoint this period
    assert time.monotonic() - t0 >= 0.05


def test_speed_by_remote_request(buses):
    host, motors = buses
    sim = make_sim(motors, np.array([10.0, 20.0]), encoder_period_s=None)
    wheels = od.OdriveWheels(host, NODES, request_encoder=True)
    sim.step(0.0)
    assert wheels.poll().age_s == math.inf  # heartbeats only; this poll sends the requests
    sim.step(0.001)
    assert np.allclose(wheels.poll().speed_rad_s, [10.0, 20.0], rtol=1e-6)


def test_errors_reported_and_safe_stop(buses):
    host, motors = buses
    sim = make_sim(motors, np.zeros(2))
    wheels = od.OdriveWheels(host, NODES)
    wheels.enable()
    wheels.set_torque(np.array([1.0, 1.0]))
    assert np.allclose(sim.step(0.0), 1.0)
    sim.inject_error(4, 0x100)
    assert np.allclose(sim.step(0.2), [1.0, 0.0])
    fb = wheels.poll()
    assert fb.errors == ("ODrive node 4: axis_error 0x00000100",)
    wheels.safe_stop()
    assert np.allclose(sim.step(0.3), 0.0) and list(sim.axis_state) == [od.AXIS_STATE_IDLE] * 2
    assert np.all(sim.input_torque_nm == 0)


def test_estop_and_clear(buses):
    host, motors = buses
    sim = make_sim(motors, np.zeros(2))
    host.send(od.estop_frame(3))
    sim.step(0.0)
    assert sim.axis_error[0] == od.AXIS_ERROR_ESTOP_REQUESTED
    host.send(od.set_axis_state_frame(3, od.AXIS_STATE_CLOSED_LOOP))
    sim.step(0.001)
    assert sim.axis_state[0] == od.AXIS_STATE_IDLE  # refuses closed loop while faulted
    od.OdriveWheels(host, NODES).enable()
    sim.step(0.002)
    assert sim.axis_error[0] == 0 and sim.axis_state[0] == od.AXIS_STATE_CLOSED_LOOP


def test_bad_torque_and_closed_bus(buses):
    host, _ = buses
    wheels = od.OdriveWheels(host, NODES)
    with pytest.raises(InputError):
        wheels.set_torque(np.array([1.0]))
    with pytest.raises(InputError):
        wheels.set_torque(np.array([np.nan, 0.0]))
    with pytest.raises(InputError):
        od.OdriveWheels(host, NODES, vel_limit_rad_s=1.0)
    wheels.close()
    with pytest.raises(BackendError, match="safe stop"):
        wheels.safe_stop()


def test_open_bus_errors_name_the_interface():
    with pytest.raises(BackendError, match="'no-such-interface'"):
        open_bus("no-such-interface", None)
    assert isinstance(open_bus("virtual", "probe", bitrate=None), can.BusABC)
