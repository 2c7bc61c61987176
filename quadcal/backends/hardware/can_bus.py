"""python-can plumbing shared by the wheel drivers and their simulators: open a bus, send, drain."""

from __future__ import annotations

import can

from quadcal.errors import BackendError


def open_bus(interface: str, channel: str | None, bitrate: int | None = 1_000_000) -> can.BusABC:
    """Open a python-can bus; any failure becomes one BackendError line naming the interface."""
    kwargs = {} if bitrate is None else {"bitrate": bitrate}
    try:
        return can.Bus(interface=interface, channel=channel, **kwargs)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        raise BackendError(f"cannot open CAN interface {interface!r} channel {channel!r}: {exc}") from exc


def send_frame(bus: can.BusABC, msg: can.Message) -> None:
    """Send one frame; a bus failure becomes a BackendError naming the frame id."""
    try:
        bus.send(msg)
    except (can.CanError, OSError) as exc:
        raise BackendError(f"CAN send of id 0x{msg.arbitration_id:03x} on {bus.channel_info} failed: {exc}") from exc


def drain(bus: can.BusABC) -> list[can.Message]:
    """Every frame already received, oldest first, without waiting."""
    frames = []
    try:
        while (msg := bus.recv(timeout=0.0)) is not None:
            frames.append(msg)
    except (can.CanError, OSError) as exc:
        raise BackendError(f"CAN receive on {bus.channel_info} failed: {exc}") from exc
    return frames
