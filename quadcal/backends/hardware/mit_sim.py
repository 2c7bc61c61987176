"""Simulated MIT-protocol motors answering CAN frames, for an emulator that runs simulated wheels behind the
real protocol. Wheel speeds come from a callback; `step` returns the torque each motor applies; a lockstep
emulator can wait for each motor's command of the period (`await_setpoints`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import can
import numpy as np

from quadcal.backends.hardware import can_mit as mit
from quadcal.backends.hardware.can_bus import drain, receive_while, send_frame


class MitMotorSim:
    """MIT motors on `bus`. Each frame addressed to a motor is answered with a reply (to id `reply_id`).
    In motor mode the applied torque is kp (p_des − p) + kd (v_des − v) + t_ff, clamped to the torque range;
    outside it, zero."""

    def __init__(self, bus: can.BusABC, node_ids: Sequence[int], wheel_speed_rad_s: Callable[[], np.ndarray],
                 ranges: mit.MitRanges = mit.MitRanges(), kt_nm_per_a: float | None = None,
                 reply_id: int = 0) -> None:
        for node in node_ids:
            mit.check_node_id(node)
        self._bus = bus
        self._nodes = tuple(node_ids)
        self._slot = {node: i for i, node in enumerate(self._nodes)}
        self._speed_of = wheel_speed_rad_s
        self._ranges = ranges
        self._nm_per_wire_unit = 1.0 if kt_nm_per_a is None else kt_nm_per_a
        self._reply_id = reply_id
        n = len(self._nodes)
        self.motor_mode = np.zeros(n, dtype=bool)
        self._command_since_wait = np.zeros(n, dtype=bool)
        self._cmd = [mit.MitCommand(0.0, 0.0, 0.0, 0.0, 0.0)] * n
        self._pos_rad = np.zeros(n)
        self._speed_rad_s = np.zeros(n)
        self._last_step_s: float | None = None

    def step(self, now_s: float) -> np.ndarray:
        """Advance to now_s: integrate positions, answer every frame received; return applied torques (n,)."""
        self._speed_rad_s = np.asarray(self._speed_of(), dtype=float).copy()
        if self._last_step_s is not None:
            self._pos_rad += self._speed_rad_s * (now_s - self._last_step_s)
        self._last_step_s = now_s
        for msg in drain(self._bus):
            self._handle(msg)
        return self.applied_torque_nm()

    def applied_torque_nm(self) -> np.ndarray:
        """Torque each motor applies now."""
        r = self._ranges
        tau = np.zeros(len(self._nodes))
        for slot, c in enumerate(self._cmd):
            if self.motor_mode[slot]:
                wire = c.kp * (c.p_rad - self._pos_rad[slot]) + c.kd * (c.v_rad_s - self._speed_rad_s[slot]) + c.t
                tau[slot] = min(max(wire, r.t_min), r.t_max) * self._nm_per_wire_unit
        return tau

    def await_setpoints(self, timeout_s: float) -> bool:
        """Handle frames until every motor in motor mode got a command since the last call, up to timeout_s
        (False: it timed out)."""
        done = receive_while(self._bus, lambda: bool(np.any(self.motor_mode & ~self._command_since_wait)),
                             self._handle, timeout_s)
        self._command_since_wait[:] = False
        return done

    def _handle(self, msg: can.Message) -> None:
        """Apply one frame addressed to a simulated motor, then reply."""
        slot = self._slot.get(msg.arbitration_id)
        if slot is None or msg.is_remote_frame or msg.is_extended_id or msg.dlc != mit.COMMAND_BYTES:
            return
        data = bytes(msg.data)
        if data == mit.ENTER_MOTOR_MODE:
            self.motor_mode[slot] = True
        elif data == mit.EXIT_MOTOR_MODE:
            self.motor_mode[slot] = False
        elif data == mit.ZERO_POSITION:
            self._pos_rad[slot] = 0.0
        else:
            self._cmd[slot] = mit.unpack_command(data, self._ranges)
            self._command_since_wait[slot] = True
        tau_wire = float(self.applied_torque_nm()[slot]) / self._nm_per_wire_unit
        reply = mit.MitReply(msg.arbitration_id, float(self._pos_rad[slot]), float(self._speed_rad_s[slot]),
                             tau_wire)
        send_frame(self._bus, can.Message(arbitration_id=self._reply_id, is_extended_id=False,
                                          data=mit.pack_reply(reply, self._ranges)))
