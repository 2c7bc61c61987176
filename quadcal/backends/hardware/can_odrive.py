"""ODrive "CAN Simple" protocol (11-bit id = node_id << 5 | cmd_id, little-endian payloads) and a
torque-mode wheel driver on it. Positions and velocities are turns and turns/s on the wire and radians
in quadcal; `turns_to_rad` / `rad_to_turns` are the only conversion."""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Sequence
from dataclasses import dataclass

import can
import numpy as np

from quadcal.backends.hardware.can_bus import drain, send_frame
from quadcal.backends.hardware.wheel_driver import WheelFeedback
from quadcal.errors import BackendError, InputError

CMD_HEARTBEAT = 0x001
CMD_ESTOP = 0x002
CMD_SET_AXIS_STATE = 0x007
CMD_ENCODER_ESTIMATES = 0x009
CMD_SET_CONTROLLER_MODE = 0x00B
CMD_SET_INPUT_TORQUE = 0x00E
CMD_SET_LIMITS = 0x00F
CMD_CLEAR_ERRORS = 0x018

AXIS_STATE_IDLE = 1
AXIS_STATE_CLOSED_LOOP = 8
CONTROL_MODE_TORQUE = 1
INPUT_MODE_PASSTHROUGH = 1
AXIS_ERROR_ESTOP_REQUESTED = 0x4000

_MAX_NODE_ID = 0x3F
_MAX_CMD_ID = 0x1F
_U32 = struct.Struct("<I")
_F32 = struct.Struct("<f")
_TWO_F32 = struct.Struct("<ff")
_TWO_U32 = struct.Struct("<II")
_HEARTBEAT = struct.Struct("<IB")


def turns_to_rad(turns: float) -> float:
    """Turns (or turns/s) to radians (or rad/s)."""
    return turns * 2.0 * math.pi


def rad_to_turns(rad: float) -> float:
    """Radians (or rad/s) to turns (or turns/s)."""
    return rad / (2.0 * math.pi)


def check_node_id(node_id: int) -> None:
    """Raise InputError unless node_id fits the 6 node bits of an 11-bit id."""
    if not 0 <= node_id <= _MAX_NODE_ID:
        raise InputError(f"ODrive node id {node_id} out of range 0-{_MAX_NODE_ID}")


def arbitration_id(node_id: int, cmd_id: int) -> int:
    """The 11-bit frame id of a command to / message from one axis."""
    check_node_id(node_id)
    if not 0 <= cmd_id <= _MAX_CMD_ID:
        raise InputError(f"ODrive command id {cmd_id} out of range 0-{_MAX_CMD_ID}")
    return node_id << 5 | cmd_id


def split_id(arb_id: int) -> tuple[int, int]:
    """(node_id, cmd_id) of an 11-bit frame id."""
    return arb_id >> 5, arb_id & _MAX_CMD_ID


def _frame(node_id: int, cmd_id: int, data: bytes = b"", remote: bool = False) -> can.Message:
    """A standard-id frame; a remote request carries DLC 8 as the ODrive expects."""
    return can.Message(arbitration_id=arbitration_id(node_id, cmd_id), data=data, is_extended_id=False,
                       is_remote_frame=remote, dlc=8 if remote else len(data))


def estop_frame(node_id: int) -> can.Message:
    """Emergency stop: the axis disarms and reports ESTOP_REQUESTED."""
    return _frame(node_id, CMD_ESTOP)


def set_axis_state_frame(node_id: int, state: int) -> can.Message:
    """Request an axis state (AXIS_STATE_CLOSED_LOOP, AXIS_STATE_IDLE, …)."""
    return _frame(node_id, CMD_SET_AXIS_STATE, _U32.pack(state))


def set_controller_mode_frame(node_id: int, control_mode: int = CONTROL_MODE_TORQUE,
                              input_mode: int = INPUT_MODE_PASSTHROUGH) -> can.Message:
    """Set control mode and input mode (default: torque control, passthrough input)."""
    return _frame(node_id, CMD_SET_CONTROLLER_MODE, _TWO_U32.pack(control_mode, input_mode))


def set_input_torque_frame(node_id: int, tau_nm: float) -> can.Message:
    """Set the torque setpoint in N·m."""
    return _frame(node_id, CMD_SET_INPUT_TORQUE, _F32.pack(tau_nm))


def set_limits_frame(node_id: int, vel_limit_rad_s: float, current_limit_a: float) -> can.Message:
    """Set the velocity limit (sent in turns/s) and the current limit in A."""
    return _frame(node_id, CMD_SET_LIMITS, _TWO_F32.pack(rad_to_turns(vel_limit_rad_s), current_limit_a))


def clear_errors_frame(node_id: int) -> can.Message:
    """Clear the axis errors."""
    return _frame(node_id, CMD_CLEAR_ERRORS)


def encoder_request_frame(node_id: int) -> can.Message:
    """Remote request for one encoder-estimates message."""
    return _frame(node_id, CMD_ENCODER_ESTIMATES, remote=True)


def encoder_estimates_frame(node_id: int, pos_rad: float, vel_rad_s: float) -> can.Message:
    """The encoder-estimates message an ODrive sends (used by the simulator)."""
    return _frame(node_id, CMD_ENCODER_ESTIMATES, _TWO_F32.pack(rad_to_turns(pos_rad), rad_to_turns(vel_rad_s)))


def heartbeat_frame(node_id: int, axis_error: int, axis_state: int) -> can.Message:
    """The heartbeat an ODrive sends (used by the simulator); the three trailing bytes are zero."""
    return _frame(node_id, CMD_HEARTBEAT, _HEARTBEAT.pack(axis_error, axis_state) + bytes(3))


@dataclass(frozen=True)
class Heartbeat:
    """The part of an ODrive heartbeat every firmware version shares."""

    axis_error: int
    axis_state: int


def decode_heartbeat(data: bytes | bytearray) -> Heartbeat:
    """Decode a heartbeat payload (axis_error u32, axis_state u8, then version-specific bytes)."""
    axis_error, axis_state = _HEARTBEAT.unpack_from(data)
    return Heartbeat(axis_error, axis_state)


def decode_encoder_estimates(data: bytes | bytearray) -> tuple[float, float]:
    """(position rad, velocity rad/s) from an encoder-estimates payload (f32 turns, f32 turns/s)."""
    pos_turns, vel_turns_s = _TWO_F32.unpack_from(data)
    return turns_to_rad(pos_turns), turns_to_rad(vel_turns_s)


def decode_f32(data: bytes | bytearray) -> float:
    """The single f32 of a payload such as set-input-torque."""
    return _F32.unpack_from(data)[0]


def decode_u32_pair(data: bytes | bytearray) -> tuple[int, int]:
    """Two u32 of a payload such as set-controller-mode."""
    return _TWO_U32.unpack_from(data)


def decode_u32(data: bytes | bytearray) -> int:
    """The first u32 of a payload such as set-axis-state."""
    return _U32.unpack_from(data)[0]


class OdriveWheels:
    """Wheel motors on ODrive axes, in torque control. Speeds come from cyclic encoder messages and, with
    `request_encoder=True`, from a remote request sent at the end of every poll. Errors come from heartbeats."""

    def __init__(self, bus: can.BusABC, node_ids: Sequence[int], *, request_encoder: bool = False,
                 vel_limit_rad_s: float | None = None, current_limit_a: float | None = None) -> None:
        for node in node_ids:
            check_node_id(node)
        if (vel_limit_rad_s is None) != (current_limit_a is None):
            raise InputError("ODrive limits need both vel_limit_rad_s and current_limit_a, or neither")
        self._bus = bus
        self._nodes = tuple(node_ids)
        self._slot = {node: i for i, node in enumerate(self._nodes)}
        self._request_encoder = request_encoder
        self._limits = (None if vel_limit_rad_s is None or current_limit_a is None
                        else (vel_limit_rad_s, current_limit_a))
        n = len(self._nodes)
        self._speed_rad_s = np.zeros(n)
        self._speed_at_s = np.full(n, -np.inf)
        self.axis_error = np.zeros(n, dtype=np.uint32)
        self.axis_state = np.zeros(n, dtype=np.uint8)

    def enable(self) -> None:
        """Clear errors, set limits (if given), torque control with zero torque, closed loop."""
        for node in self._nodes:
            send_frame(self._bus, clear_errors_frame(node))
            if self._limits is not None:
                send_frame(self._bus, set_limits_frame(node, *self._limits))
            send_frame(self._bus, set_controller_mode_frame(node))
            send_frame(self._bus, set_input_torque_frame(node, 0.0))
            send_frame(self._bus, set_axis_state_frame(node, AXIS_STATE_CLOSED_LOOP))

    def set_torque(self, tau_nm: np.ndarray) -> None:
        """Send one torque setpoint per axis."""
        tau = np.asarray(tau_nm, dtype=float)
        if tau.shape != (len(self._nodes),) or not np.all(np.isfinite(tau)):
            raise InputError(f"wheel torque must be {len(self._nodes)} finite values, got {tau!r}")
        for node, value in zip(self._nodes, tau):
            send_frame(self._bus, set_input_torque_frame(node, float(value)))

    def poll(self) -> WheelFeedback:
        """Read all frames received so far; request fresh encoder estimates if configured."""
        for msg in drain(self._bus):
            self._take(msg)
        if self._request_encoder:
            for node in self._nodes:
                send_frame(self._bus, encoder_request_frame(node))
        errors = tuple(f"ODrive node {node}: axis_error 0x{int(err):08x}"
                       for node, err in zip(self._nodes, self.axis_error) if err)
        age_s = time.monotonic() - float(self._speed_at_s.min())
        return WheelFeedback(self._speed_rad_s.copy(), age_s, errors)

    def _take(self, msg: can.Message) -> None:
        """Record a heartbeat or encoder estimate from one of our axes."""
        if msg.is_remote_frame or msg.is_extended_id:
            return
        node, cmd = split_id(msg.arbitration_id)
        slot = self._slot.get(node)
        if slot is None:
            return
        if cmd == CMD_ENCODER_ESTIMATES and msg.dlc >= _TWO_F32.size:
            self._speed_rad_s[slot] = decode_encoder_estimates(msg.data)[1]
            self._speed_at_s[slot] = time.monotonic()
        elif cmd == CMD_HEARTBEAT and msg.dlc >= _HEARTBEAT.size:
            hb = decode_heartbeat(msg.data)
            self.axis_error[slot] = hb.axis_error
            self.axis_state[slot] = hb.axis_state

    def safe_stop(self) -> None:
        """Zero torque and idle on every axis; raise once at the end if any frame failed."""
        failures = []
        for node in self._nodes:
            for frame in (set_input_torque_frame(node, 0.0), set_axis_state_frame(node, AXIS_STATE_IDLE)):
                try:
                    send_frame(self._bus, frame)
                except BackendError as exc:
                    failures.append(str(exc))
        if failures:
            raise BackendError(f"ODrive safe stop incomplete: {failures[0]}")

    def close(self) -> None:
        """Shut the bus down."""
        self._bus.shutdown()
