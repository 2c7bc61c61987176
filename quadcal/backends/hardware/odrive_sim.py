"""A simulated set of ODrive axes answering CAN Simple frames, for an emulator that runs simulated wheels
behind the real protocol. It reads wheel speeds from a callback and returns the commanded torques; a lockstep
emulator can wait for each armed axis's torque setpoint of the period (`await_setpoints`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import can
import numpy as np

from quadcal.backends.hardware import can_odrive as od
from quadcal.backends.hardware.can_bus import drain, receive_while, send_frame


class OdriveSim:
    """ODrive axes on `bus`. Call `step(now_s)` once per emulator tick: it answers every frame received,
    sends cyclic encoder estimates / heartbeats when due, and returns the torque (n,) each axis applies
    (zero unless in closed loop with torque control)."""

    def __init__(self, bus: can.BusABC, node_ids: Sequence[int], wheel_speed_rad_s: Callable[[], np.ndarray],
                 *, encoder_period_s: float | None = 0.001, heartbeat_period_s: float = 0.1) -> None:
        for node in node_ids:
            od.check_node_id(node)
        self._bus = bus
        self._nodes = tuple(node_ids)
        self._slot = {node: i for i, node in enumerate(self._nodes)}
        self._speed_of = wheel_speed_rad_s
        self._encoder_period_s = encoder_period_s
        self._heartbeat_period_s = heartbeat_period_s
        n = len(self._nodes)
        self.axis_error = np.zeros(n, dtype=np.uint32)
        self.axis_state = np.full(n, od.AXIS_STATE_IDLE)
        self.control_mode = np.zeros(n, dtype=int)
        self.input_torque_nm = np.zeros(n)
        self._setpoint_since_wait = np.zeros(n, dtype=bool)
        self._pos_rad = np.zeros(n)
        self._speed_rad_s = np.zeros(n)
        self._last_step_s: float | None = None
        self._next_encoder_s = self._next_heartbeat_s = float("-inf")

    def step(self, now_s: float) -> np.ndarray:
        """Advance to now_s: integrate positions, handle frames, send what is due; return applied torques."""
        self._speed_rad_s = np.asarray(self._speed_of(), dtype=float).copy()
        if self._last_step_s is not None:
            self._pos_rad += self._speed_rad_s * (now_s - self._last_step_s)
        self._last_step_s = now_s
        for msg in drain(self._bus):
            self._handle(msg)
        if self._encoder_period_s is not None and now_s >= self._next_encoder_s:
            self._next_encoder_s = now_s + self._encoder_period_s
            for node in self._nodes:
                self._send_encoder(node)
        if now_s >= self._next_heartbeat_s:
            self._next_heartbeat_s = now_s + self._heartbeat_period_s
            for node, slot in self._slot.items():
                send_frame(self._bus, od.heartbeat_frame(node, int(self.axis_error[slot]),
                                                         int(self.axis_state[slot])))
        return self.applied_torque_nm()

    def applied_torque_nm(self) -> np.ndarray:
        """Torque each axis applies now."""
        return np.where(self._in_torque_control(), self.input_torque_nm, 0.0)

    def await_setpoints(self, timeout_s: float) -> bool:
        """Handle frames until every axis in torque control got a torque setpoint since the last call, up to
        timeout_s (False: it timed out)."""
        def missing() -> bool:
            return bool(np.any(self._in_torque_control() & ~self._setpoint_since_wait))

        done = receive_while(self._bus, missing, self._handle, timeout_s)
        self._setpoint_since_wait[:] = False
        return done

    def _in_torque_control(self) -> np.ndarray:
        """Per axis: closed loop in torque control (the axes that apply their setpoint)."""
        return (self.axis_state == od.AXIS_STATE_CLOSED_LOOP) & (self.control_mode == od.CONTROL_MODE_TORQUE)

    def inject_error(self, node_id: int, axis_error: int) -> None:
        """Fault an axis as a real ODrive would: set the error, drop to idle."""
        slot = self._slot[node_id]
        self.axis_error[slot] |= axis_error
        self.axis_state[slot] = od.AXIS_STATE_IDLE

    def _send_encoder(self, node: int) -> None:
        """Send one encoder-estimates message for an axis."""
        slot = self._slot[node]
        send_frame(self._bus, od.encoder_estimates_frame(node, float(self._pos_rad[slot]),
                                                        float(self._speed_rad_s[slot])))

    def _handle(self, msg: can.Message) -> None:
        """Apply one received frame addressed to one of the simulated axes."""
        if msg.is_extended_id:
            return
        node, cmd = od.split_id(msg.arbitration_id)
        slot = self._slot.get(node)
        if slot is None:
            return
        if msg.is_remote_frame:
            if cmd == od.CMD_ENCODER_ESTIMATES:
                self._send_encoder(node)
        elif cmd == od.CMD_SET_INPUT_TORQUE:
            self.input_torque_nm[slot] = od.decode_f32(msg.data)
            self._setpoint_since_wait[slot] = True
        elif cmd == od.CMD_SET_AXIS_STATE:
            requested = od.decode_u32(msg.data)
            if requested != od.AXIS_STATE_CLOSED_LOOP or self.axis_error[slot] == 0:
                self.axis_state[slot] = requested
        elif cmd == od.CMD_SET_CONTROLLER_MODE:
            self.control_mode[slot] = od.decode_u32_pair(msg.data)[0]
        elif cmd == od.CMD_CLEAR_ERRORS:
            self.axis_error[slot] = 0
        elif cmd == od.CMD_ESTOP:
            self.inject_error(node, od.AXIS_ERROR_ESTOP_REQUESTED)
