"""Waiting for the answer to the last command: a robot that answers later than hardware.reply_wait_ms leaves
ticks acting on an older state, and /link counts them as behind_ticks; a state newer than the last one read is
not yet the answer to the last command, so one answer later than the wait does not leave the rest of the run a
tick behind."""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable


from quadcal.robot import N_JOINTS, Command
from quadcal.backends.hardware.backend import HardwareBackend
from quadcal.backends.hardware.udp_link import UdpRobotEndpoint
from quadcal.backends.hardware.unitree_lowlevel import MODE_DAMPING, LowState
from quadcal.cli.common import HardwareOptions, with_hardware_addresses
from quadcal.profile import load_profile

TICKS = 30
HANDSHAKE_DELAY_S = 0.0002
PERIOD_TICKS = 1000  # 1 ms on the robot's µs clock
TICK0 = (1 << 32) - 10 * PERIOD_TICKS
WORK_S = 0.005  # a tick's work (slept, so the robot thread runs): the read follows the send at once


class _SlowRobot:
    """Answers every command with one state: a damping command (the handshake's) at once, the n-th other one
    delay_s(n) later. Its clock (the tick, in µs) moves one control period per command, as the emulator's does,
    so a state's robot time says which command it answers; it starts 10 periods before the u32 wraps."""

    def __init__(self, delay_s: Callable[[int], float]) -> None:
        self._delay_s = delay_s
        self.endpoint = UdpRobotEndpoint("127.0.0.1", 0)
        self._due: deque[tuple[float, int]] = deque()
        self._commands = 0
        self._driven = 0
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._done.is_set():
            received = self.endpoint.stats.received
            if (lowcmd := self.endpoint.poll()) is not None:
                mode = int(lowcmd.motor.mode[0])
                for _ in range(self.endpoint.stats.received - received):
                    self._commands += 1
                    self._driven += mode != MODE_DAMPING
                    delay_s = HANDSHAKE_DELAY_S if mode == MODE_DAMPING else self._delay_s(self._driven)
                    self._due.append((time.monotonic() + delay_s, self._commands, mode))
            while self._due and self._due[0][0] <= time.monotonic():
                _, commands, mode = self._due.popleft()
                state = LowState(tick=(TICK0 + commands * PERIOD_TICKS) & 0xFFFFFFFF)
                state.motor.mode[:N_JOINTS] = mode  # the joint motors in the mode they were commanded
                self.endpoint.reply(state.pack())
            time.sleep(0.0001)

    def close(self) -> None:
        self._done.set()
        self._thread.join()
        self.endpoint.close()


def _lags(robot: _SlowRobot, profile_path) -> tuple[list[int], dict]:
    """Per tick, how many commands the state read has not answered yet; and the last link status."""
    profile_file = with_hardware_addresses(load_profile(profile_path),
                                           HardwareOptions(robot=robot.endpoint.local_address, can=None))
    b = HardwareBackend(profile_file.profile)
    try:
        s0 = b.read_state()
        lags = []
        for k in range(1, TICKS + 1):
            time.sleep(WORK_S)
            b.write_command(Command.zero(0))
            b.advance()
            s = b.read_state()
            lags.append(k - round((s.t_s - s0.t_s) / b.control_dt_s))
        return lags, b.link_status()
    finally:
        b.close()
        robot.close()


def test_ticks_behind_a_robot_slower_than_the_wait_are_counted(hw_profile):
    # answers 12 ms late, past a tick's 5 ms of work: only a client held up longer than that between its send and
    # its read (a loaded test machine) could find its own answer
    lags, status = _lags(_SlowRobot(lambda n: 0.012), hw_profile(base="a1", reply_wait_ms=0.5))
    assert min(lags[5:]) >= 1  # the client went on before the answer came, tick after tick
    assert status["behind_ticks"] == sum(lag > 0 for lag in lags) >= TICKS - 1


def test_one_answer_later_than_the_wait_leaves_two_ticks_behind(hw_profile):
    """The answer to command 11 comes 3 ms after the client stopped waiting for it (10 ms), during the next
    tick's work; the robot answers in 0.8 ms again after that. The tick after the wait in vain takes the newer
    state it finds (the late answer) as it is; the one after that finds the answer to the command before again,
    and waits for its own: else every tick after it would go on with the answer to the command before, as long
    as a tick's work outlasts the robot's delay."""
    late = 11
    lags, status = _lags(_SlowRobot(lambda n: 0.013 if n == late else 0.0008),
                         hw_profile(base="a1", reply_wait_ms=10.0))
    assert lags == [0] * (late - 1) + [1, 1] + [0] * (TICKS - late - 1)
    assert status["behind_ticks"] == 2 and status["stale_ticks"] == 1
