"""UdpLink / UdpRobotEndpoint on loopback with ephemeral ports."""

import dataclasses
import math
import socket
import time

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from quadcal.backends.hardware.udp_link import UdpLink, UdpRobotEndpoint
from quadcal.backends.hardware.unitree_lowlevel import LOWSTATE_SIZE, MODE_DAMPING, MODE_SERVO, LowCmd, LowState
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


class _RawRobot:
    """A raw socket standing in for the robot (so it can send anything) and a link to it, 1 ms period, 20 ms
    watchdog, after one servo command; each `trusted_newest()` first makes a fresh, trusted state the newest."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((HOST, 0))
        self.link = UdpLink(HOST, robot_port=self.sock.getsockname()[1], local_port=0, local_host=HOST,
                            answer_period_ticks=1000, watchdog_s=0.02)
        self.link.send(LowCmd().pack(), MODE_SERVO)
        self.tick = 0

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.link.local_address)  # on loopback the datagram is queued before this returns

    def trusted_newest(self) -> LowState:
        self.tick += 1000
        self.send(_servo_state(self.tick).pack())
        state = self.link.poll()
        assert state is not None and state.tick == self.tick
        return state

    def close(self) -> None:
        self.link.close()
        self.sock.close()


# Unitree's CRC covers bytes 0-883 and sits at 887-890 (FACTS §3): bytes 884-886, the rest of the reserve word,
# are outside it, so a flip there changes nothing the robot reports and no check can see it. Flip elsewhere.
CRC_GAP_BYTES = range(884, 887)
_flip_at = st.integers(0, LOWSTATE_SIZE * 8 - 1).filter(lambda bit: bit // 8 not in CRC_GAP_BYTES)


@settings(max_examples=150, deadline=None)
@given(data=st.one_of(st.binary(max_size=1200), st.lists(_flip_at, min_size=1, max_size=4)))
def test_any_datagram_from_the_robot_is_counted_and_never_taken(data):
    """Random bytes, or a good state with 1-4 bits flipped: poll never raises, the newest state stays, and the
    datagram is counted once, as bad size or bad CRC (a flip the CRC misses would have to be one of its 2⁻³²)."""
    robot = _RawRobot()
    try:
        newest = robot.trusted_newest()
        if isinstance(data, list):
            packet = bytearray(_servo_state(robot.tick + 1000).pack())
            for bit in set(data):
                packet[bit // 8] ^= 1 << (bit % 8)
            data = bytes(packet)
        before = dataclasses.replace(robot.link.stats)
        robot.send(data)
        assert robot.link.poll() is None and robot.link.newest is newest
        stats = robot.link.stats
        assert (stats.bad_size - before.bad_size) + (stats.bad_crc - before.bad_crc) == 1
        assert stats.bad_size - before.bad_size == (len(data) != LOWSTATE_SIZE)
    finally:
        robot.close()


_f32 = st.floats(width=32, allow_nan=True, allow_infinity=True)
_near_one = st.floats(0.998, 1.002).map(lambda w: float(np.float32(w)))  # both sides of the 1e-3 tolerance


@settings(max_examples=200, deadline=None)
@given(ahead=st.one_of(st.integers(1, 20_000), st.integers(1_000_000, 2**31 - 1), st.integers(-50_000, 0)),
       quat=st.one_of(st.lists(_f32, min_size=4, max_size=4),
                      st.tuples(_near_one, st.just(0.0), st.just(0.0), st.just(0.0))),
       modes=st.one_of(st.just([MODE_SERVO] * 12), st.lists(st.sampled_from([0x00, 0x0A, 0x0B, 0xFF]),
                                                           min_size=12, max_size=12)))
def test_a_well_formed_state_is_taken_exactly_when_it_passes_every_check(ahead, quat, modes):
    """Against a predicate of its own: newer than the newest and at most 42 ms (2 × (20 + 1) ms, the newest a
    moment old) ahead of it, quaternion norm within 1e-3 of 1, every joint motor in the servo mode commanded.
    Ticks are kept away from the bound (a moment's age moves it) and norms from the tolerance's edge."""
    norm = math.sqrt(math.fsum(float(np.float32(c)) ** 2 for c in quat))
    assume(not math.isfinite(norm) or abs(abs(norm - 1.0) - 1e-3) > 1e-6)
    robot = _RawRobot()
    try:
        newest = robot.trusted_newest()
        state = _servo_state((newest.tick + ahead) % (1 << 32), quat)
        state.motor.mode[:12] = modes
        robot.send(state.pack())
        newer = ahead > 0
        tick_ok = ahead <= 20_000
        quat_ok = math.isfinite(norm) and abs(norm - 1.0) <= 1e-3
        modes_ok = all(m == MODE_SERVO for m in modes)
        got = robot.link.poll()
        stats = robot.link.stats
        if newer and tick_ok and quat_ok and modes_ok:
            assert got is not None and got.tick == state.tick and stats.fault == ""
            return
        assert got is None and robot.link.newest is newest
        assert stats.late == (not newer)
        assert stats.tick_jumps == (newer and not tick_ok)
        assert stats.bad_quaternion == (newer and tick_ok and not quat_ok)
        assert stats.bad_mode == (newer and tick_ok and quat_ok and not modes_ok)
    finally:
        robot.close()
