"""UdpLink / UdpRobotEndpoint on loopback with ephemeral ports."""

import math
import socket
import time

import pytest

from quadcal.backends.hardware.udp_link import UdpLink, UdpRobotEndpoint
from quadcal.backends.hardware.unitree_lowlevel import LowCmd, LowState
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
    link.send(LowCmd().pack())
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


def test_bad_packets_counted_not_raised(pair):
    link, robot = pair
    good = LowState(tick=9).pack()
    corrupt = bytearray(good)
    corrupt[50] ^= 0x10
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        for data in (bytes(corrupt), good[:-1], b"x", good):
            raw.sendto(data, link.local_address)
        raw.sendto(b"short", robot.local_address)
        time.sleep(0.02)
        assert link.poll().tick == 9
        assert link.stats.bad_crc == 1 and link.stats.bad_size == 2 and link.stats.received == 1
        assert robot.poll() is None and robot.stats.bad_size == 1 and robot.peer is None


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
