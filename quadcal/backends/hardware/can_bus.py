"""python-can plumbing shared by the wheel drivers and their simulators: open a bus, send, drain, wait.
`udp_multicast` opens quadcal's own bus in python-can's wire format (`can_udp`: on loopback unless a hop limit
is given); every other interface is python-can's."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import can

from quadcal.backends.hardware import can_udp
from quadcal.errors import BackendError


def open_bus(interface: str, channel: str | None, bitrate: int | None = 1_000_000,
             udp_hop_limit: int = 0) -> can.BusABC:
    """Open a python-can bus; any failure becomes one BackendError line naming the interface. `udp_hop_limit`
    is for udp_multicast only (0: frames stay on this computer; hardware.can_udp_hop_limit)."""
    kwargs: dict[str, Any] = {} if bitrate is None else {"bitrate": bitrate}
    try:
        if interface == can_udp.INTERFACE:
            return can_udp.UdpMulticastCanBus(channel, hop_limit=udp_hop_limit)
        return can.Bus(interface=interface, channel=channel, **kwargs)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        raise BackendError(f"cannot open CAN interface {interface!r} channel {channel!r}: {exc}") from exc


def send_frame(bus: can.BusABC, msg: can.Message) -> None:
    """Send one frame; a bus failure becomes a BackendError naming the frame id."""
    try:
        bus.send(msg)
    except (can.CanError, OSError) as exc:
        raise BackendError(f"CAN send of id 0x{msg.arbitration_id:03x} on {bus.channel_info} failed: {exc}") from exc


def _recv(bus: can.BusABC, timeout_s: float) -> can.Message | None:
    """One frame, waiting up to timeout_s (0: not at all); a bus failure becomes a BackendError."""
    try:
        return bus.recv(timeout=timeout_s)
    except (can.CanError, OSError) as exc:
        raise BackendError(f"CAN receive on {bus.channel_info} failed: {exc}") from exc


def drain(bus: can.BusABC) -> list[can.Message]:
    """Every frame already received, oldest first, without waiting."""
    frames = []
    while (msg := _recv(bus, 0.0)) is not None:
        frames.append(msg)
    return frames


def receive_while(bus: can.BusABC, waiting: Callable[[], bool], handle: Callable[[can.Message], None],
                  timeout_s: float) -> bool:
    """Handle frames as they arrive while waiting() holds, up to timeout_s; False when it timed out waiting."""
    give_up_s = time.monotonic() + timeout_s
    while waiting():
        remaining_s = give_up_s - time.monotonic()
        if remaining_s <= 0:
            return False
        if (msg := _recv(bus, remaining_s)) is not None:
            handle(msg)
    return True
