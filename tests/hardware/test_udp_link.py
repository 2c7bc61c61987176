"""UdpLink / UdpRobotEndpoint on loopback with ephemeral ports."""

import math
import socket
import time

import numpy as np
import pytest

from quadcal.backends.hardware.udp_link import UdpLink, UdpRobotEndpoint
from quadcal.backends.hardware.unitree_lowlevel import MODE_DAMPING, MODE_SERVO, LowCmd, LowState
from quadcal.errors import BackendError

HOST = "127.0.0.1"


@pytest.fixture
def pair():
    robot = UdpRobotEndpoint(HOST, 0)
    link = UdpLink(HOST, robot_port=robot.local_address[1], local_port=0, local_host=HOST)
    yield link, robot
    link.close()
    robot.close()


def wait_for(poll, timeout_s=1.0):
    """Call poll until it returns something other than None."""
    deadline = time.monotonic() + timeout_s
    while (got := poll()) is None:
        assert time.monotonic() < deadline, "nothing arrived"
        time.sleep(0.001)
    return got


def connect(link, robot):
    """One command out, so the robot end knows where to reply."""
    link.send(LowCmd().pack(), MODE_DAMPING)
    cmd = wait_for(robot.poll)
    assert robot.peer == link.local_address
    return cmd


def push_states(robot, ticks):
    for tick in ticks:
        assert robot.reply(LowState(tick=tick).pack())
    time.sleep(0.02)


def test_command_and_state_exchange(pair):
    link, robot = pair
    assert link.age_s() == math.inf and link.newest is None
    cmd = connect(link, robot)
    assert isinstance(cmd, LowCmd) and robot.stats.received == 1 and link.stats.sent == 1
    push_states(robot, [1])
    state = wait_for(link.poll)
    assert state.tick == 1 and link.newest is state
    assert 0 <= link.age_s() < 1.0
    assert link.stats.received == 1 and robot.stats.sent == 1


def test_newest_wins_and_counters(pair):
    link, robot = pair
    connect(link, robot)
    push_states(robot, [5, 8, 6, 8])
    assert link.poll().tick == 8
    assert link.stats.received == 4 and link.stats.late == 2 and link.stats.lost == 2
    assert link.poll() is None and link.stats.stale_ticks == 1
    push_states(robot, [3])
    assert link.poll() is None and link.stats.late == 3 and link.stats.stale_ticks == 2
    assert link.newest.tick == 8


def test_tick_wraps_around(pair):
    link, robot = pair
    connect(link, robot)
    push_states(robot, [0xFFFFFFFF, 0])
    assert link.poll().tick == 0
    assert link.stats.lost == 0 and link.stats.late == 0


def test_lost_answers_counted_in_periods_of_the_robot_clock():
    """The robot's tick is its µs clock: a gap of three 1 ms periods is two answers lost; jitter is not a loss."""
    robot = UdpRobotEndpoint(HOST, 0)
    link = UdpLink(HOST, robot_port=robot.local_address[1], local_port=0, local_host=HOST, answer_period_ticks=1000)
    try:
        connect(link, robot)
        push_states(robot, [1000])
        link.poll()
        push_states(robot, [2000])
        link.poll()
        push_states(robot, [5000])
        link.poll()
        push_states(robot, [5990])
        assert link.poll().tick == 5990 and link.stats.lost == 2
    finally:
        link.close()
        robot.close()


def test_bad_packets_counted_not_raised():
    """Packets from the robot's address (a raw socket standing in for it): bad ones counted, the good one taken."""
    robot = UdpRobotEndpoint(HOST, 0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        raw.bind((HOST, 0))
        link = UdpLink(HOST, robot_port=raw.getsockname()[1], local_port=0, local_host=HOST)
        try:
            link.send(LowCmd().pack(), MODE_DAMPING)  # the state's damping mode is what was commanded
            good = LowState(tick=9).pack()
            corrupt = bytearray(good)
            corrupt[50] ^= 0x10
            for data in (bytes(corrupt), good[:-1], b"x", good):
                raw.sendto(data, link.local_address)
            raw.sendto(b"short", robot.local_address)
            time.sleep(0.02)
            assert link.poll().tick == 9
            assert link.stats.bad_crc == 1 and link.stats.bad_size == 2 and link.stats.received == 1
            assert robot.poll() is None and robot.stats.bad_size == 1 and robot.peer is None
        finally:
            link.close()
            robot.close()


def test_reply_before_any_command_sends_nothing():
    robot = UdpRobotEndpoint(HOST, 0)
    try:
        assert robot.reply(LowState().pack()) is False and robot.stats.sent == 0
    finally:
        robot.close()


def test_bind_failure_is_backend_error():
    robot = UdpRobotEndpoint(HOST, 0)
    try:
        with pytest.raises(BackendError, match=str(robot.local_address[1])):
            UdpRobotEndpoint(HOST, robot.local_address[1])
    finally:
        robot.close()


def _servo_state(tick: int, quat=(1.0, 0.0, 0.0, 0.0)) -> LowState:
    """A state whose joint motors are in servo mode, with the given IMU quaternion."""
    state = LowState(tick=tick)
    state.motor.mode[:12] = MODE_SERVO
    state.imu.quat_wxyz = np.array(quat, dtype="f4")
    return state


@pytest.fixture
def servo_pair():
    """A link (1 ms period, 20 ms watchdog) and its robot, after one servo command."""
    robot = UdpRobotEndpoint(HOST, 0)
    link = UdpLink(HOST, robot_port=robot.local_address[1], local_port=0, local_host=HOST, answer_period_ticks=1000,
                   watchdog_s=0.02)
    link.send(LowCmd().pack(), MODE_SERVO)
    wait_for(robot.poll)
    yield link, robot
    link.close()
    robot.close()


def test_datagrams_from_other_addresses_are_dropped_and_counted(pair):
    link, robot = pair
    connect(link, robot)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as forger:
        forger.bind((HOST, 0))
        forger.sendto(LowState(tick=5).pack(), link.local_address)  # a well-formed state, not from the robot
        time.sleep(0.02)
        assert link.poll() is None and link.stats.foreign == 1 and link.stats.received == 0
    push_states(robot, [6])
    assert link.poll().tick == 6 and link.stats.foreign == 1


def test_a_tick_jump_beyond_the_bound_is_a_fault_and_not_taken(servo_pair):
    """Bound: 2 × (age of the newest + 20 ms + 1 ms). Right after the newest arrived (age ≤ a few ms here), a
    state 10⁹ µs ahead is far past it, one a period ahead well within; the newest stays the trusted one."""
    link, robot = servo_pair
    push_states_of(robot, [_servo_state(1000)])
    assert link.poll().tick == 1000
    push_states_of(robot, [_servo_state(1000 + 10**9)])
    assert link.poll() is None and link.stats.tick_jumps == 1 and link.newest.tick == 1000
    assert "is 1000000000 µs ahead of the newest (1000)" in link.stats.fault
    push_states_of(robot, [_servo_state(2000)])
    assert link.poll().tick == 2000 and link.stats.tick_jumps == 1 and link.stats.lost == 0


def test_the_tick_bound_grows_with_the_newest_state_s_age(servo_pair):
    """After 0.2 s without a state, 0.3 s of robot time is within 2 × (0.2 + 0.021) s; 0.6 s is not."""
    link, robot = servo_pair
    push_states_of(robot, [_servo_state(0)])
    link.poll()
    time.sleep(0.2)
    link.send(LowCmd().pack(), MODE_SERVO)
    push_states_of(robot, [_servo_state(600_000)])
    assert link.poll() is None and link.stats.tick_jumps == 1
    push_states_of(robot, [_servo_state(300_000)])
    assert link.poll().tick == 300_000


@pytest.mark.parametrize("quat", [(0.0, 0.0, 0.0, 0.0), (1.0015, 0.0, 0.0, 0.0), (0.6, 0.6, 0.6, 0.6),
                                  (float("nan"), 0.0, 0.0, 0.0)])
def test_a_quaternion_off_unit_norm_is_a_fault(servo_pair, quat):
    link, robot = servo_pair
    push_states_of(robot, [_servo_state(1000, quat)])
    assert link.poll() is None and link.stats.bad_quaternion == 1 and link.newest is None
    assert link.stats.fault.startswith("IMU quaternion of norm")


def test_a_quaternion_within_the_tolerance_is_taken(servo_pair):
    link, robot = servo_pair
    half = 0.5 * 1.0009  # norm 1.0009
    push_states_of(robot, [_servo_state(1000, (half, half, half, half))])
    assert link.poll().tick == 1000 and link.stats.bad_quaternion == 0


def test_motors_in_a_mode_not_commanded_are_a_fault(servo_pair):
    """Servo was commanded: a state with the motors in damping is a fault. After a servo command and at once a
    damping one, both modes are taken: the servo one was sent within 21 ms (watchdog + period) before the last."""
    link, robot = servo_pair
    push_states_of(robot, [LowState(tick=1000)])
    assert link.poll() is None and link.stats.bad_mode == 1
    assert link.stats.fault == "joint motor 0 reports mode 0x00 at tick 1000, commanded 0x0a"
    link.send(LowCmd().pack(), MODE_SERVO)
    link.send(LowCmd().pack(), MODE_DAMPING)
    push_states_of(robot, [LowState(tick=2000), _servo_state(3000)])
    assert link.poll().tick == 3000 and link.stats.bad_mode == 1


def test_a_motor_in_an_unknown_mode_is_a_fault(servo_pair):
    link, robot = servo_pair
    state = _servo_state(1000)
    state.motor.mode[7] = 0x0B
    push_states_of(robot, [state])
    assert link.poll() is None and link.stats.bad_mode == 1
    assert link.stats.fault.startswith("joint motor 7 reports mode 0x0b")


def test_a_replayed_state_is_late_not_a_fault(servo_pair):
    link, robot = servo_pair
    old = _servo_state(1000).pack()
    push_states_of(robot, [_servo_state(1000), _servo_state(2000)])
    assert link.poll().tick == 2000
    assert robot.reply(old)
    time.sleep(0.02)
    assert link.poll() is None and link.stats.late == 1 and link.stats.fault == ""


def push_states_of(robot, states):
    for state in states:
        assert robot.reply(state.pack())
    time.sleep(0.02)
