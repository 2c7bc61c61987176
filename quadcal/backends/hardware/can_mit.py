"""MIT mini-cheetah / T-Motor AK CAN protocol (bgkatz/motorcontrol) and a torque-mode wheel driver on it.

Command (8 B, to id = node id): position 16 bit, velocity 12, Kp 12, Kd 12, torque 12, big-endian bit-packed.
Reply (6 B): node id, position 16, velocity 12, torque 12. Each value maps [min, max] linearly onto
0 … 2^bits − 1. The firmware does not clamp, so everything is clamped here before it is quantised.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import can
import numpy as np

from quadcal.backends.hardware.can_bus import drain, send_frame
from quadcal.backends.hardware.wheel_driver import WheelFeedback
from quadcal.errors import BackendError, InputError

ENTER_MOTOR_MODE = bytes([0xFF] * 7 + [0xFC])
EXIT_MOTOR_MODE = bytes([0xFF] * 7 + [0xFD])
ZERO_POSITION = bytes([0xFF] * 7 + [0xFE])
COMMAND_BYTES = 8
REPLY_BYTES = 6


@dataclass(frozen=True)
class MitRanges:
    """Value ranges the motor firmware is built with. The torque fields are N·m, or A when the driver is given
    a torque constant. A wheel at 400 rad/s needs the velocity range raised from the ±65 rad/s default."""

    p_min_rad: float = -12.5
    p_max_rad: float = 12.5
    v_min_rad_s: float = -65.0
    v_max_rad_s: float = 65.0
    kp_min: float = 0.0
    kp_max: float = 500.0
    kd_min: float = 0.0
    kd_max: float = 5.0
    t_min: float = -18.0
    t_max: float = 18.0


@dataclass(frozen=True)
class MitCommand:
    """One decoded command frame."""

    p_rad: float
    v_rad_s: float
    kp: float
    kd: float
    t: float


@dataclass(frozen=True)
class MitReply:
    """One decoded reply frame."""

    node_id: int
    p_rad: float
    v_rad_s: float
    t: float


def float_to_uint(x: float, x_min: float, x_max: float, bits: int) -> int:
    """Clamp x to [x_min, x_max] and quantise it to the nearest of 2^bits levels; NaN is an InputError."""
    if x != x:
        raise InputError("MIT motor value is NaN")
    top = (1 << bits) - 1
    clamped = min(max(x, x_min), x_max)
    return int(round((clamped - x_min) * top / (x_max - x_min)))


def uint_to_float(u: int, x_min: float, x_max: float, bits: int) -> float:
    """The value a quantised level stands for."""
    return x_min + u * (x_max - x_min) / ((1 << bits) - 1)


def pack_command(cmd: MitCommand, r: MitRanges) -> bytes:
    """The 8-byte command frame payload."""
    p = float_to_uint(cmd.p_rad, r.p_min_rad, r.p_max_rad, 16)
    v = float_to_uint(cmd.v_rad_s, r.v_min_rad_s, r.v_max_rad_s, 12)
    kp = float_to_uint(cmd.kp, r.kp_min, r.kp_max, 12)
    kd = float_to_uint(cmd.kd, r.kd_min, r.kd_max, 12)
    t = float_to_uint(cmd.t, r.t_min, r.t_max, 12)
    return bytes([p >> 8, p & 0xFF, v >> 4, (v & 0xF) << 4 | kp >> 8, kp & 0xFF, kd >> 4,
                  (kd & 0xF) << 4 | t >> 8, t & 0xFF])


def unpack_command(data: bytes, r: MitRanges) -> MitCommand:
    """Decode an 8-byte command payload (the motor's side)."""
    p = data[0] << 8 | data[1]
    v = data[2] << 4 | data[3] >> 4
    kp = (data[3] & 0xF) << 8 | data[4]
    kd = data[5] << 4 | data[6] >> 4
    t = (data[6] & 0xF) << 8 | data[7]
    return MitCommand(uint_to_float(p, r.p_min_rad, r.p_max_rad, 16),
                      uint_to_float(v, r.v_min_rad_s, r.v_max_rad_s, 12),
                      uint_to_float(kp, r.kp_min, r.kp_max, 12), uint_to_float(kd, r.kd_min, r.kd_max, 12),
                      uint_to_float(t, r.t_min, r.t_max, 12))


def pack_reply(reply: MitReply, r: MitRanges) -> bytes:
    """The 6-byte reply payload (the motor's side)."""
    p = float_to_uint(reply.p_rad, r.p_min_rad, r.p_max_rad, 16)
    v = float_to_uint(reply.v_rad_s, r.v_min_rad_s, r.v_max_rad_s, 12)
    t = float_to_uint(reply.t, r.t_min, r.t_max, 12)
    return bytes([reply.node_id, p >> 8, p & 0xFF, v >> 4, (v & 0xF) << 4 | t >> 8, t & 0xFF])


def unpack_reply(data: bytes | bytearray, r: MitRanges) -> MitReply:
    """Decode a 6-byte reply payload."""
    p = data[1] << 8 | data[2]
    v = data[3] << 4 | data[4] >> 4
    t = (data[4] & 0xF) << 8 | data[5]
    return MitReply(data[0], uint_to_float(p, r.p_min_rad, r.p_max_rad, 16),
                    uint_to_float(v, r.v_min_rad_s, r.v_max_rad_s, 12), uint_to_float(t, r.t_min, r.t_max, 12))


def at_range_edge(x: float, x_min: float, x_max: float, bits: int) -> bool:
    """Whether a decoded value sits on the lowest or highest level, i.e. the true value may lie beyond it."""
    half_step = (x_max - x_min) / ((1 << bits) - 1) / 2
    return x <= x_min + half_step or x >= x_max - half_step


def check_node_id(node_id: int) -> None:
    """Raise InputError unless node_id fits the one-byte id a reply carries."""
    if not 0 <= node_id <= 0xFF:
        raise InputError(f"MIT motor id {node_id} out of range 0-255")


def mit_frame(node_id: int, payload: bytes) -> can.Message:
    """A standard-id frame to one motor."""
    return can.Message(arbitration_id=node_id, data=payload, is_extended_id=False)


class MitWheels:
    """Wheel motors speaking the MIT protocol, driven in pure torque (Kp = Kd = 0). Each command frame is
    answered by a reply carrying the speed. A speed at the edge of the velocity range is reported as an
    error: the true speed is then unknown."""

    def __init__(self, bus: can.BusABC, node_ids: Sequence[int], ranges: MitRanges = MitRanges(),
                 kt_nm_per_a: float | None = None) -> None:
        for node in node_ids:
            check_node_id(node)
        self._bus = bus
        self._nodes = tuple(node_ids)
        self._slot = {node: i for i, node in enumerate(self._nodes)}
        self._ranges = ranges
        self._nm_per_wire_unit = 1.0 if kt_nm_per_a is None else kt_nm_per_a
        n = len(self._nodes)
        self._speed_rad_s = np.zeros(n)
        self._speed_at_s = np.full(n, -np.inf)

    def _torque_frame(self, node: int, tau_nm: float) -> can.Message:
        """A pure-torque command frame."""
        cmd = MitCommand(0.0, 0.0, 0.0, 0.0, tau_nm / self._nm_per_wire_unit)
        return mit_frame(node, pack_command(cmd, self._ranges))

    def enable(self) -> None:
        """Enter motor mode, then command zero torque."""
        for node in self._nodes:
            send_frame(self._bus, mit_frame(node, ENTER_MOTOR_MODE))
            send_frame(self._bus, self._torque_frame(node, 0.0))

    def set_torque(self, tau_nm: np.ndarray) -> None:
        """Send one pure-torque command per motor (clamped to the torque range)."""
        tau = np.asarray(tau_nm, dtype=float)
        if tau.shape != (len(self._nodes),) or not np.all(np.isfinite(tau)):
            raise InputError(f"wheel torque must be {len(self._nodes)} finite values, got {tau!r}")
        for node, value in zip(self._nodes, tau):
            send_frame(self._bus, self._torque_frame(node, float(value)))

    def poll(self) -> WheelFeedback:
        """Read all replies received so far."""
        for msg in drain(self._bus):
            if msg.is_remote_frame or msg.dlc != REPLY_BYTES or msg.data[0] not in self._slot:
                continue
            slot = self._slot[msg.data[0]]
            self._speed_rad_s[slot] = unpack_reply(msg.data, self._ranges).v_rad_s
            self._speed_at_s[slot] = time.monotonic()
        r = self._ranges
        errors = tuple(f"MIT motor {node}: speed {v:.1f} rad/s at the edge of its range "
                       f"[{r.v_min_rad_s}, {r.v_max_rad_s}]"
                       for node, v, t in zip(self._nodes, self._speed_rad_s, self._speed_at_s)
                       if t > -np.inf and at_range_edge(v, r.v_min_rad_s, r.v_max_rad_s, 12))
        age_s = time.monotonic() - float(self._speed_at_s.min())
        return WheelFeedback(self._speed_rad_s.copy(), age_s, errors)

    def safe_stop(self) -> None:
        """Zero torque and leave motor mode on every motor; raise once at the end if any frame failed."""
        failures = []
        for node in self._nodes:
            for frame in (self._torque_frame(node, 0.0), mit_frame(node, EXIT_MOTOR_MODE)):
                try:
                    send_frame(self._bus, frame)
                except BackendError as exc:
                    failures.append(str(exc))
        if failures:
            raise BackendError(f"MIT safe stop incomplete: {failures[0]}")

    def close(self) -> None:
        """Shut the bus down."""
        self._bus.shutdown()
