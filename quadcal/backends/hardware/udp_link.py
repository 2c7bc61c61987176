"""UDP transport for the Unitree low-level protocol: the controlling computer's side (`UdpLink`) and the
robot's side for an emulator (`UdpRobotEndpoint`). Both sockets are non-blocking; only `wait_readable` waits
(in select, so a waiting loop gives the CPU to the other end when both share a machine)."""

from __future__ import annotations

import select
import socket
import time
from dataclasses import dataclass

from quadcal.backends.hardware.unitree_lowlevel import BadPacket, LowCmd, LowState
from quadcal.errors import BackendError

ROBOT_PORT = 8007
LOCAL_PORT = 8080
_MAX_DATAGRAM_BYTES = 2048
_TICK_MODULUS = 1 << 32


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
    """Counters of a UdpLink. `late`: a valid state not newer than the newest seen; `lost`: answers missing from
    the sequence of newest states (a gap of n answer periods between two of them is n - 1 lost); `stale_ticks`:
    polls that brought nothing new."""

    sent: int = 0
    received: int = 0
    bad_crc: int = 0
    bad_size: int = 0
    late: int = 0
    stale_ticks: int = 0
    lost: int = 0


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


class UdpLink:
    """The controlling computer's end: send one LowCmd per tick, poll for the newest LowState. The robot answers
    each command, so consecutive answers are `answer_period_ticks` of its clock apart."""

    def __init__(self, robot_host: str, robot_port: int = ROBOT_PORT, local_port: int = LOCAL_PORT,
                 local_host: str = "0.0.0.0", answer_period_ticks: int = 1) -> None:
        self._robot = (robot_host, robot_port)
        self._answer_period_ticks = answer_period_ticks
        self._sock = _open_udp(local_host, local_port)
        self.stats = LinkStats()
        self._newest: LowState | None = None
        self._newest_at_s = float("-inf")

    @property
    def local_address(self) -> tuple[str, int]:
        """The (host, port) this end is bound to."""
        return self._sock.getsockname()

    @property
    def newest(self) -> LowState | None:
        """The newest valid state received so far."""
        return self._newest

    def send(self, lowcmd_bytes: bytes) -> None:
        """Send one packed LowCmd to the robot. It is counted before it goes: CPython raises a Ctrl-C's
        KeyboardInterrupt when a call returns, so counting after the send let one land between the datagram
        leaving and its count (then missing from /link); nothing between the count and the send can raise."""
        self.stats.sent += 1
        try:
            self._sock.sendto(lowcmd_bytes, self._robot)
        except OSError as exc:
            self.stats.sent -= 1
            raise BackendError(f"cannot send to robot {self._robot[0]}:{self._robot[1]}: {exc}") from exc

    def poll(self) -> LowState | None:
        """Drain all waiting datagrams; return the newest valid state if it is newer than the last one."""
        fresh: LowState | None = None
        for data, _ in _receive_all(self._sock):
            try:
                state = LowState.unpack(data)
            except BadPacket as exc:
                _count_bad(self.stats, exc)
                continue
            self.stats.received += 1
            if self._newest is not None:
                ahead = tick_ahead(state.tick, self._newest.tick)
                if ahead <= 0:
                    self.stats.late += 1
                    continue
                self.stats.lost += max(round(ahead / self._answer_period_ticks) - 1, 0)
            self._newest = fresh = state
            self._newest_at_s = time.monotonic()
        if fresh is None:
            self.stats.stale_ticks += 1
        return fresh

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
