"""CAN frames over IPv4 UDP multicast, in python-can's `udp_multicast` wire format (one msgpack map per frame,
port 43113), for the emulator and tests on one computer, or for bridging computers.

With hop limit 0 (hardware.can_udp_hop_limit, the default) the socket joins the group on the loopback interface,
sends through it with IP_MULTICAST_TTL 0 and IP_MULTICAST_LOOP on: a frame reaches every process on this
computer that joined, and no packet goes out of a network interface, neither a frame nor an IGMP membership
report. python-can's own bus joins on the interface the group routes to (here the one holding the default
route), which sends membership reports there even at TTL 0, hence this bus. With a hop limit above 0 it joins
and sends where the group routes, as python-can's bus does, and frames go up to that many router hops.
Every member receives its own frames too (the loopback copy), as on python-can's bus.
"""

from __future__ import annotations

import ipaddress
import select
import socket
import time
from typing import Any

import can
from can.interfaces.udp_multicast.utils import pack_message, unpack_message

from quadcal.errors import InputError

INTERFACE = "udp_multicast"
DEFAULT_GROUP = "239.74.163.2"  # python-can's IPv4 default group: administratively scoped (239.0.0.0/8)
PORT = 43113  # python-can's udp_multicast port
LOOPBACK = "127.0.0.1"
_MAX_DATAGRAM_BYTES = 4096


def multicast_group(channel: str | None) -> str:
    """The IPv4 multicast group a channel names (None or empty: DEFAULT_GROUP); InputError for anything else."""
    if not channel:
        return DEFAULT_GROUP
    try:
        address = ipaddress.ip_address(channel)
    except ValueError:
        address = None
    if not isinstance(address, ipaddress.IPv4Address) or not address.is_multicast:
        raise InputError(f"CAN {INTERFACE} channel {channel!r}: expected an IPv4 multicast group "
                         f"(224.0.0.0/4; {DEFAULT_GROUP} when none is given)")
    return channel


def _open_socket(group: str, hop_limit: int) -> socket.socket:
    """A non-blocking UDP socket on (group, PORT), member of the group: on loopback at hop limit 0, else on the
    interface the group routes to."""
    interface = socket.inet_aton(LOOPBACK) if hop_limit == 0 else socket.inet_aton("0.0.0.0")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)  # every process on the bus binds the port
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, hop_limit)
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        if hop_limit == 0:
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, interface)
        sock.bind((group, PORT))
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, socket.inet_aton(group) + interface)
    except OSError:
        sock.close()
        raise
    sock.setblocking(False)
    return sock


class UdpMulticastCanBus(can.BusABC):
    """A python-can bus on an IPv4 multicast group (see the module notes)."""

    def __init__(self, channel: str | None = None, hop_limit: int = 0, **kwargs: Any) -> None:
        if not 0 <= hop_limit <= 255:
            raise InputError(f"CAN {INTERFACE} hop limit: expected 0 to 255, got {hop_limit}")
        self._group = multicast_group(channel)
        try:
            self._sock = _open_socket(self._group, hop_limit)
        except OSError as exc:
            raise can.CanInitializationError(f"cannot join {self._group}:{PORT}: {exc}") from exc
        self.channel_info = f"{INTERFACE} {self._group}:{PORT} (hop limit {hop_limit})"
        self._can_protocol = can.CanProtocol.CAN_FD
        super().__init__(channel=self._group, **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send one frame to the group (a datagram: never waits)."""
        try:
            self._sock.sendto(pack_message(msg), (self._group, PORT))
        except OSError as exc:
            raise can.CanOperationError(f"send to {self._group}:{PORT} failed: {exc}") from exc

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        """One frame, waiting up to timeout (None: for ever); stamped with the time it was taken."""
        readable, _, _ = select.select([self._sock], [], [], timeout)
        if not readable:
            return None, False
        try:
            data = self._sock.recv(_MAX_DATAGRAM_BYTES)
        except (BlockingIOError, InterruptedError):
            return None, False
        try:
            return unpack_message(data, replace={"timestamp": time.time()}, check=True), False
        except Exception as exc:  # msgpack and can.Message raise many types on a malformed datagram
            raise can.CanOperationError(f"malformed frame on {self._group}:{PORT}: {exc}") from exc

    def fileno(self) -> int:
        return self._sock.fileno()

    def shutdown(self) -> None:
        """Close the socket (leaving the group)."""
        super().shutdown()
        self._sock.close()
