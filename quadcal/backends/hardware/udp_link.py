"""UDP transport for the Unitree low-level protocol: the controlling computer's side (`UdpLink`) and the
robot's side for an emulator (`UdpRobotEndpoint`). Both sockets are non-blocking; only `wait_readable` waits
(in select, so a waiting loop gives the CPU to the other end when both share a machine).

What the controlling end trusts: a datagram from any address but the robot's (host and port) is dropped and
counted (`foreign`); one of the wrong size or checksum is counted (`bad_size`, `bad_crc`); a state not newer than
the newest is `late`. Three things a well-formed state from the robot must not show are faults, counted, kept
in `fault` (the first, in words) and never taken as the newest state (the safety layer's check_link stops the
run on them):
- a tick jump: the robot's clock runs at real time, so between the newest state and the next one it advances
  about the wall time between their arrivals (at most the newest's age now), give or take the delivery jitter,
  which the watchdog bounds (a state later than that trips it first). A state more than
  2 × (age of the newest + watchdog + control period) ahead is a jump: 42 ms of robot time with the 20 ms
  watchdog at 1 kHz while states arrive each period; the factor 2 leaves room for clock drift and scheduling;
- an IMU quaternion whose norm is off 1 by more than QUAT_NORM_TOLERANCE (a zero or non-finite one included);
- a joint motor in a mode that neither the last command sent nor one sent within watchdog + control period
  before it asked for (the answers still in flight when the mode changed; the robot dropping to damping on its
  own, or a motor reporting an error mode, shows here)."""

from __future__ import annotations

import select
import socket
import time
from dataclasses import dataclass

import numpy as np

from quadcal.backends.hardware.unitree_lowlevel import MOTOR_OF_JOINT, TICK_S, BadPacket, LowCmd, LowState
from quadcal.errors import BackendError

ROBOT_PORT = 8007
LOCAL_PORT = 8080
_MAX_DATAGRAM_BYTES = 2048
_TICK_MODULUS = 1 << 32
QUAT_NORM_TOLERANCE = 1e-3
TICK_JUMP_FACTOR = 2.0


def _open_udp(host: str, port: int) -> socket.socket:
    """A non-blocking UDP socket bound to (host, port); port 0 picks a free one."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise BackendError(f"cannot bind UDP {host}:{port}: {exc.strerror or exc}") from exc
    sock.setblocking(False)
    return sock


def _receive_all(sock: socket.socket) -> list[tuple[bytes, tuple[str, int]]]:
    """Every datagram waiting on a non-blocking socket, oldest first."""
    datagrams = []
    while True:
        try:
            datagrams.append(sock.recvfrom(_MAX_DATAGRAM_BYTES))
        except (BlockingIOError, InterruptedError):
            return datagrams
        except ConnectionError:  # an ICMP error reported on the socket; the next read goes on
            continue


def _wait_readable(sock: socket.socket, timeout_s: float) -> bool:
    """Block up to timeout_s (≤ 0: not at all) until a datagram is waiting; True when one is."""
    readable, _, _ = select.select([sock], [], [], max(timeout_s, 0.0))
    return bool(readable)


def tick_ahead(tick: int, ref: int) -> int:
    """How far `tick` is ahead of `ref` on the wrapping u32 counter (negative when behind)."""
    d = (tick - ref) % _TICK_MODULUS
    return d - _TICK_MODULUS if d >= _TICK_MODULUS // 2 else d


@dataclass
class LinkStats:
    """Counters of a UdpLink. `received`: well-formed states from the robot; `late`: one not newer than the newest
    seen; `lost`: answers missing from the sequence of newest states (a gap of n answer periods between two of
    them is n - 1 lost); `stale_ticks`: polls that brought nothing new; `foreign`: datagrams from other
    addresses; `tick_jumps`, `bad_quaternion`, `bad_mode`: the faults of the module notes, `fault` the first."""

    sent: int = 0
    received: int = 0
    bad_crc: int = 0
    bad_size: int = 0
    late: int = 0
    stale_ticks: int = 0
    lost: int = 0
    foreign: int = 0
    tick_jumps: int = 0
    bad_quaternion: int = 0
    bad_mode: int = 0
    fault: str = ""


@dataclass
class EndpointStats:
    """Counters of a UdpRobotEndpoint."""

    received: int = 0
    sent: int = 0
    bad_crc: int = 0
    bad_size: int = 0


def _count_bad(stats: LinkStats | EndpointStats, exc: BadPacket) -> None:
    """Count a rejected packet under its reason."""
    if exc.reason == "crc":
        stats.bad_crc += 1
    else:
        stats.bad_size += 1


def _resolve(host: str, port: int) -> tuple[str, int]:
    """(IPv4 address, port) of a host as recvfrom reports a sender; a name is looked up once."""
    try:
        return socket.gethostbyname(host), port
    except OSError as exc:
        raise BackendError(f"cannot resolve robot host {host!r}: {exc}") from exc


class UdpLink:
    """The controlling computer's end: send one LowCmd per tick, poll for the newest LowState the robot's
    address sends that passes the checks of the module notes. The robot answers each command, so consecutive
    answers are `answer_period_ticks` of its clock apart; `watchdog_s` is the safety layer's (hardware.watchdog_ms)."""

    def __init__(self, robot_host: str, robot_port: int = ROBOT_PORT, local_port: int = LOCAL_PORT,
                 local_host: str = "0.0.0.0", answer_period_ticks: int = 1, watchdog_s: float = 0.02) -> None:
        self._robot = _resolve(robot_host, robot_port)
        self._answer_period_ticks = answer_period_ticks
        self._trust_window_s = watchdog_s + answer_period_ticks * TICK_S
        self._sock = _open_udp(local_host, local_port)
        self.stats = LinkStats()
        self._newest: LowState | None = None
        self._newest_at_s = float("-inf")
        self._mode_sent_at_s: dict[int, float] = {}

    @property
    def local_address(self) -> tuple[str, int]:
        """The (host, port) this end is bound to."""
        return self._sock.getsockname()

    @property
    def newest(self) -> LowState | None:
        """The newest valid state received so far."""
        return self._newest

    def send(self, lowcmd_bytes: bytes, joint_mode: int) -> None:
        """Send one packed LowCmd, its joint motors in `joint_mode`, to the robot. It is counted before it goes:
        CPython raises a Ctrl-C's KeyboardInterrupt when a call returns, so counting after the send let one land
        between the datagram leaving and its count (then missing from /link); nothing between the count and the
        send can raise."""
        self._mode_sent_at_s[joint_mode] = time.monotonic()
        self.stats.sent += 1
        try:
            self._sock.sendto(lowcmd_bytes, self._robot)
        except OSError as exc:
            self.stats.sent -= 1
            raise BackendError(f"cannot send to robot {self._robot[0]}:{self._robot[1]}: {exc}") from exc

    def poll(self) -> LowState | None:
        """Drain all waiting datagrams; return the newest trusted state if it is newer than the last one."""
        fresh: LowState | None = None
        for data, sender in _receive_all(self._sock):
            if sender != self._robot:
                self.stats.foreign += 1
                continue
            try:
                state = LowState.unpack(data)
            except BadPacket as exc:
                _count_bad(self.stats, exc)
                continue
            self.stats.received += 1
            now_s = time.monotonic()
            ahead = 0 if self._newest is None else tick_ahead(state.tick, self._newest.tick)
            if self._newest is not None and ahead <= 0:
                self.stats.late += 1
                continue
            if not self._trusted(state, ahead, now_s):
                continue
            if self._newest is not None:
                self.stats.lost += max(round(ahead / self._answer_period_ticks) - 1, 0)
            self._newest = fresh = state
            self._newest_at_s = now_s
        if fresh is None:
            self.stats.stale_ticks += 1
        return fresh

    def _trusted(self, state: LowState, ahead_ticks: int, now_s: float) -> bool:
        """False, with the fault counted, for a tick jump, a quaternion off unit norm or a joint motor in a mode
        not commanded lately (module notes)."""
        stats = self.stats
        bound_ticks = TICK_JUMP_FACTOR * (now_s - self._newest_at_s + self._trust_window_s) / TICK_S
        if self._newest is not None and ahead_ticks > bound_ticks:
            stats.tick_jumps += 1
            return self._fault(f"state tick {state.tick} is {ahead_ticks} µs ahead of the newest "
                               f"({self._newest.tick}); at most {bound_ticks:.0f} µs can have passed")
        norm = float(np.linalg.norm(state.imu.quat_wxyz.astype(float)))
        if not abs(norm - 1.0) <= QUAT_NORM_TOLERANCE:
            stats.bad_quaternion += 1
            return self._fault(f"IMU quaternion of norm {norm:.6g} at tick {state.tick} "
                               f"(expected 1 within {QUAT_NORM_TOLERANCE:g})")
        last_sent_s = max(self._mode_sent_at_s.values(), default=now_s)
        recent = {mode for mode, sent_s in self._mode_sent_at_s.items()
                  if last_sent_s - sent_s <= self._trust_window_s}
        modes = state.motor.mode[MOTOR_OF_JOINT]
        wrong = [j for j, mode in enumerate(modes) if int(mode) not in recent]
        if wrong:
            stats.bad_mode += 1
            commanded = ", ".join(f"0x{m:02x}" for m in sorted(recent)) or "none"
            return self._fault(f"joint motor {wrong[0]} reports mode 0x{int(modes[wrong[0]]):02x} at tick "
                               f"{state.tick}, commanded {commanded}")
        return True

    def _fault(self, description: str) -> bool:
        """Keep the first fault's description; False (the state is not trusted)."""
        if not self.stats.fault:
            self.stats.fault = description
        return False

    def wait_readable(self, timeout_s: float) -> bool:
        """Wait up to timeout_s for a datagram; True when one is waiting (poll() then takes it)."""
        return _wait_readable(self._sock, timeout_s)

    def age_s(self) -> float:
        """Seconds since the newest state arrived (monotonic clock); inf before the first."""
        return time.monotonic() - self._newest_at_s

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()


class UdpRobotEndpoint:
    """The robot's end, for an emulator: receive LowCmds and reply to whoever sent the last valid one."""

    def __init__(self, bind_host: str, bind_port: int = ROBOT_PORT) -> None:
        self._sock = _open_udp(bind_host, bind_port)
        self.stats = EndpointStats()
        self._peer: tuple[str, int] | None = None

    @property
    def local_address(self) -> tuple[str, int]:
        """The (host, port) this end is bound to."""
        return self._sock.getsockname()

    @property
    def peer(self) -> tuple[str, int] | None:
        """The address replies go to: the sender of the last valid command."""
        return self._peer

    def poll(self) -> LowCmd | None:
        """Drain all waiting datagrams; return the last valid command among them, or None."""
        last: LowCmd | None = None
        for data, sender in _receive_all(self._sock):
            try:
                last = LowCmd.unpack(data)
            except BadPacket as exc:
                _count_bad(self.stats, exc)
                continue
            self.stats.received += 1
            self._peer = sender
        return last

    def wait_readable(self, timeout_s: float) -> bool:
        """Wait up to timeout_s for a datagram; True when one is waiting (poll() then takes it)."""
        return _wait_readable(self._sock, timeout_s)

    def reply(self, lowstate_bytes: bytes) -> bool:
        """Send a packed LowState to the peer; False (nothing sent) before any valid command arrived."""
        if self._peer is None:
            return False
        try:
            self._sock.sendto(lowstate_bytes, self._peer)
        except OSError as exc:
            raise BackendError(f"cannot reply to {self._peer[0]}:{self._peer[1]}: {exc}") from exc
        self.stats.sent += 1
        return True

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()
