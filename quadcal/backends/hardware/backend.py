"""The real robot behind the Backend protocol: legs over Unitree low-level UDP, reaction wheels over CAN.

Time: `SensorState.t_s` is the robot's clock: the LowState tick (microseconds, wrapping u32) summed over the
steps between newest states since the first state, so a run longer than the 71.6-minute wrap keeps counting
(the emulator's tick is its simulated time, one control period per command).
Opening sends damping commands (and zero wheel torque) once per control period until a state and, with
wheels, wheel feedback arrive, then arms the wheel drivers at zero torque; nothing within OPEN_TIMEOUT_S is a
BackendError naming the address. The first `read_state()` repeats that handshake, so the time an experiment
spends in set-up does not age the first state it sees.
Reading: `read_state()` takes every packet and frame waiting (newest wins); if the answer to the last command is
not among them (it is late, or lost), it waits for it (in select) up to hardware.reply_wait_ms: after a tick that
overran (a slow MPC solve), a state a fraction of a millisecond late beats one from before the last command.
The robot answers each LowCmd with one LowState, so `sent - received - lost` commands are still unanswered: a
state newer than the last one read is not yet the answer to the last command while that count is above zero.
On a tick that started late (its command went just before the read) the wait goes on for the tick's own answer:
else, once one answer came after the wait, a loop whose work outlasts a period would find the answer to the
command before at every read, and run a tick behind to the end. On a tick that started on time, a whole period
after its command, a newer state is taken as it is (waiting there only made the next command later still), and
so it is after a wait that gave up. Ticks that go on with the count above zero are `behind_ticks` on /link.
Trust: the link takes states from the robot's address only, and refuses a tick jump, an IMU quaternion off unit
norm and joint motors in a mode not commanded (udp_link); each is counted on /link with the first in words
(`link_fault`), which stops the run (safety.check_link_trust; during the handshake too, so a robot whose first
answers are faulty stops the open at once instead of timing out).
Pacing: `advance()` waits for the next tick deadline on the monotonic clock (sleep, then a short spin); a tick
late by more than a whole period restarts the grid instead of bursting to catch up (both count as overruns).
While it is open, the process runs under real-time scheduling at hardware.realtime_priority when allowed
(`realtime`; `link_status()` reports the priority obtained), and from the first read on, the objects that
existed then are frozen out of garbage collection (both undone on close): a full collection over the whole heap
stalled the loop for ~40 ms.
Closing always sends the damping command SAFE_STOP_REPEATS times, one per period, and idles the wheel drivers.
A dry run opens no socket and no bus and transmits nothing: it reads a null robot, at rest in the standing pose,
that answers every command at once, so the loop, the safety layer and the log all run as on the robot.
"""

from __future__ import annotations

import gc
import math
import time

import can
import numpy as np

from quadcal.robot import Command, SensorState, StartPose
from quadcal.backends.base import ClosingContext
from quadcal.backends.hardware.can_bus import open_bus
from quadcal.backends.hardware.can_mit import MitRanges, MitWheels
from quadcal.backends.hardware.can_odrive import OdriveWheels
from quadcal.backends.hardware.realtime import enter_realtime
from quadcal.backends.hardware.udp_link import LinkStats, UdpLink, tick_ahead
from quadcal.backends.hardware.unitree_lowlevel import MODE_DAMPING, MODE_SERVO, TICK_S, LowState, \
    command_to_lowcmd, lowstate_to_sensors, sensors_to_lowstate
from quadcal.backends.hardware.wheel_driver import WheelDriver, WheelFeedback
from quadcal.errors import BackendError
from quadcal.profile import Hardware, Profile
from quadcal.safety import SafetyLayer, check_link_trust
from quadcal.constants import GRAVITY_M_S2

OPEN_TIMEOUT_S = 1.0
SAFE_STOP_REPEATS = 5
SPIN_S = 0.0003  # the last part of a tick is busy-waited: sleep overshoots by up to ~0.1 ms


def can_address(hw: Hardware) -> str:
    """INTERFACE[:CHANNEL] as a person writes it; no channel means the interface's default."""
    return f"{hw.can_interface}:{hw.can_channel}" if hw.can_channel else hw.can_interface


def mit_ranges(hw: Hardware) -> MitRanges:
    """The MIT motors' value ranges from the profile (symmetric; gains from zero)."""
    return MitRanges(p_min_rad=-hw.mit_p_max_rad, p_max_rad=hw.mit_p_max_rad, v_min_rad_s=-hw.mit_v_max_rad_s,
                     v_max_rad_s=hw.mit_v_max_rad_s, kp_max=hw.mit_kp_max, kd_max=hw.mit_kd_max,
                     t_min=-hw.mit_t_max_nm, t_max=hw.mit_t_max_nm)


def open_wheel_bus(hw: Hardware) -> can.BusABC:
    """The CAN bus of the wheel drivers, as the profile names it (an empty channel: the interface's default)."""
    return open_bus(hw.can_interface, hw.can_channel or None, hw.can_bitrate, hw.can_udp_hop_limit)


def wheel_driver(profile: Profile, bus: can.BusABC) -> WheelDriver:
    """The profile's wheel driver (ODrive or MIT) on `bus`, one node id per wheel."""
    hw = profile.hardware
    nodes = hw.wheel_node_ids[:len(profile.wheels)]
    if hw.wheel_driver == "mit":
        return MitWheels(bus, nodes, mit_ranges(hw))
    return OdriveWheels(bus, nodes)


def null_sensor_state(profile: Profile) -> SensorState:
    """A robot at rest, level, in the standing pose: what a dry run reads."""
    return SensorState(t_s=0.0, q_joint_rad=np.tile(profile.gains.stand_q_rad, 4).astype(float),
                       dq_joint_rad_s=np.zeros(12), tau_joint_nm=np.zeros(12),
                       imu_quat_wxyz=np.array([1.0, 0.0, 0.0, 0.0]), imu_gyro_rad_s=np.zeros(3),
                       imu_acc_m_s2=np.array([0.0, 0.0, GRAVITY_M_S2]),
                       wheel_speed_rad_s=np.zeros(len(profile.wheels)))


def period_ticks(control_dt_s: float) -> int:
    """A control period on the robot's clock, in LowState ticks."""
    return round(control_dt_s / TICK_S)


class _NullLink:
    """UdpLink's stand-in for a dry run: opens no socket, sends nothing; after each command it is given, the
    null robot's next state is there to poll."""

    def __init__(self, profile: Profile) -> None:
        self.stats = LinkStats()
        self._state = null_sensor_state(profile)
        self._tick = 0
        self._ticks_per_answer = period_ticks(profile.control.control_dt_s)
        self._answer_due = False
        self._joint_mode = MODE_DAMPING
        self._newest_at_s = -math.inf

    def send(self, lowcmd_bytes: bytes, joint_mode: int) -> None:
        self._answer_due = True
        self._joint_mode = joint_mode

    def poll(self) -> LowState | None:
        if not self._answer_due:
            return None
        self._answer_due = False
        self._tick += self._ticks_per_answer
        self._newest_at_s = time.monotonic()
        return sensors_to_lowstate(self._state, self._tick, self._joint_mode)

    def wait_readable(self, timeout_s: float) -> bool:
        return self._answer_due

    def age_s(self) -> float:
        return time.monotonic() - self._newest_at_s

    def close(self) -> None:
        """Nothing to close."""


class _NullWheels:
    """A WheelDriver for a dry run: sends nothing, reads wheels at rest."""

    def __init__(self, n_wheels: int) -> None:
        self._n = n_wheels

    def enable(self) -> None:
        """Nothing to send."""

    def set_torque(self, tau_nm: np.ndarray) -> None:
        """Nothing to send."""

    def poll(self) -> WheelFeedback:
        return WheelFeedback(np.zeros(self._n), 0.0, ())

    def safe_stop(self) -> None:
        """Nothing to send."""

    def close(self) -> None:
        """Nothing to close."""


class HardwareBackend(ClosingContext):
    """The robot named by the profile's `hardware` section (see the module notes)."""

    def __init__(self, profile: Profile, *, start: StartPose = StartPose(), dry_run: bool = False) -> None:
        del start  # a real robot is placed by hand
        hw = profile.hardware
        self.name = "hardware-dry-run" if dry_run else "hardware"
        self.control_dt_s = profile.control.control_dt_s
        self._reply_wait_s = 1e-3 * hw.reply_wait_ms
        self.n_wheels = len(profile.wheels)
        self._profile = profile
        self._robot = f"robot {hw.robot_host}:{hw.robot_port}"
        self._can = f"CAN {can_address(hw)} ({hw.wheel_driver} nodes {list(hw.wheel_node_ids[:self.n_wheels])})"
        self._safe_lowcmd = command_to_lowcmd(SafetyLayer(profile).safe_command()).pack()
        self._zero_wheel_nm = np.zeros(self.n_wheels)
        self._newest: LowState | None = None
        self._robot_ticks = 0
        self._wheel_feedback = WheelFeedback(np.zeros(self.n_wheels), math.inf, ())
        self._crc_error_streak = 0
        self._overruns = 0
        self._deadline_s: float | None = None
        self._handshake_due = True
        self._awaiting_reply = False
        self._stale_ticks = 0
        self._behind_ticks = 0
        self._unanswered_floor = 0
        self._gave_up_waiting = False
        self._started_late = False
        self._closed = False
        self._wheels: WheelDriver | None = None
        if dry_run:
            self._link: UdpLink | _NullLink = _NullLink(profile)
            self._wheels = _NullWheels(self.n_wheels) if self.n_wheels else None
        else:
            self._link = UdpLink(hw.robot_host, hw.robot_port, hw.local_port,
                                 answer_period_ticks=period_ticks(self.control_dt_s), watchdog_s=1e-3 * hw.watchdog_ms)
        self._scheduling = enter_realtime(0 if dry_run else hw.realtime_priority)
        try:
            if self.n_wheels and not dry_run:
                self._wheels = wheel_driver(profile, open_wheel_bus(hw))
            self._handshake()
            if self._wheels is not None:
                self._wheels.enable()
        except BaseException:
            self.close()
            raise

    # --- link -----------------------------------------------------------------------------------------
    def _send_safe(self) -> None:
        """Wheels at zero torque, legs in damping mode."""
        if self._wheels is not None:
            self._wheels.set_torque(self._zero_wheel_nm)
        self._link.send(self._safe_lowcmd, MODE_DAMPING)

    def _poll(self) -> bool:
        """Take every packet and frame waiting; True when a newer state arrived."""
        fresh = self._poll_link()
        self._poll_wheels()
        return fresh

    def _poll_wheels(self) -> None:
        if self._wheels is not None:
            self._wheel_feedback = self._wheels.poll()

    def _poll_link(self) -> bool:
        """Take every packet waiting; True when a newer state arrived."""
        stats = self._link.stats
        received, bad_crc = stats.received, stats.bad_crc
        fresh = self._link.poll()
        if stats.received > received:
            self._crc_error_streak = 0
        else:
            self._crc_error_streak += stats.bad_crc - bad_crc
        if fresh is None:
            return False
        if self._newest is not None:
            self._robot_ticks += tick_ahead(fresh.tick, self._newest.tick)
        self._newest = fresh
        return True

    def _handshake(self) -> None:
        """Send safe commands, at most one per period, until a fresh state and, with wheels, a wheel feedback frame
        of each wheel received since the handshake began arrive; return as soon as they do (a command more, its
        answer still to come, would add a tick to the robot's clock). Fresh feedback, not only some: the
        handshake the first read repeats follows the experiment's set-up, which the frames of the opening
        handshake are older than (the emulator sends them only as it steps)."""
        began_s = time.monotonic()
        give_up_s = began_s + OPEN_TIMEOUT_S
        stats = self._link.stats
        sent0, received0 = stats.sent, stats.received
        fresh = False
        while True:
            next_send_s = time.monotonic() + self.control_dt_s
            self._send_safe()
            self._link.wait_readable(self.control_dt_s)
            fresh = self._poll() or fresh
            check_link_trust(self.link_status())
            wheels_ok = self._wheels is None or self._wheel_feedback.age_s <= time.monotonic() - began_s
            if fresh and wheels_ok:
                self._await_replies(sent0, received0)
                return
            if time.monotonic() > give_up_s:
                break
            time.sleep(max(next_send_s - time.monotonic(), 0.0))
        if not fresh:
            raise BackendError(f"no state from {self._robot} within {OPEN_TIMEOUT_S:g} s ({stats.sent} commands "
                               f"sent, {stats.bad_crc + stats.bad_size} bad packets received, {stats.foreign} "
                               "from other addresses)")
        raise BackendError(f"no wheel feedback on {self._can} within {OPEN_TIMEOUT_S:g} s")

    def _await_replies(self, sent0: int, received0: int) -> None:
        """Wait, up to a control period, for the answers to the safe commands sent since the counts were
        sent0/received0 (a safe command sent while the wheel feedback was still missing): the first state read
        must count them all, or the one still in flight adds a tick to the robot's clock later."""
        stats = self._link.stats
        give_up_s = time.monotonic() + self.control_dt_s
        while (stats.sent - sent0 > stats.received - received0
               and self._link.wait_readable(give_up_s - time.monotonic())):
            self._poll()

    def _unanswered_raw(self) -> int:
        """Commands sent whose answer has neither arrived nor been counted lost (a later answer skipped its tick)."""
        stats = self._link.stats
        return stats.sent - stats.received - stats.lost

    def _unanswered(self) -> int:
        """_unanswered_raw counted from the lowest value seen since the first state: an answer lost before it
        (no tick to tell) or one that came after a later one does not shift the count for the rest of the run."""
        raw = self._unanswered_raw()
        self._unanswered_floor = min(self._unanswered_floor, raw)
        return raw - self._unanswered_floor

    def _robot_time_s(self) -> float:
        return self._robot_ticks * TICK_S

    # --- Backend protocol -----------------------------------------------------------------------------
    def read_state(self) -> SensorState:
        """The newest state, with the newest wheel speeds. When the answer to the last command is not in yet,
        wait for it up to hardware.reply_wait_ms, then go on with the newest state there is."""
        if self._handshake_due:
            self._handshake()
            self._handshake_due = False
            self._unanswered_floor = self._unanswered_raw()
            gc.freeze()  # what set-up allocated stays out of the collector's full passes (one took ~40 ms here)
        else:
            give_up_s = time.monotonic() + self._reply_wait_s
            fresh = self._poll_link()
            wait_for_own = self._started_late and not self._gave_up_waiting
            self._gave_up_waiting = False
            while self._awaiting_reply and (not fresh or (wait_for_own and self._unanswered() > 0)):
                if not self._link.wait_readable(give_up_s - time.monotonic()):
                    self._gave_up_waiting = True
                    break
                fresh = self._poll_link() or fresh
            self._poll_wheels()
            self._stale_ticks += not fresh
            self._behind_ticks += self._unanswered() > 0
        self._awaiting_reply = False
        assert self._newest is not None
        return lowstate_to_sensors(self._newest, self._robot_time_s(), self._wheel_feedback.speed_rad_s)

    def write_command(self, cmd: Command) -> None:
        """Send the command: wheel torques on CAN first, then the legs' LowCmd (so a robot stepping on the
        LowCmd has the torques)."""
        if self._wheels is not None:
            self._wheels.set_torque(self._zero_wheel_nm if cmd.damping_only else cmd.tau_wheel_nm)
        self._link.send(command_to_lowcmd(cmd).pack(), MODE_DAMPING if cmd.damping_only else MODE_SERVO)
        self._awaiting_reply = True

    def advance(self) -> None:
        """Return at the next tick deadline (control_dt after the previous one)."""
        now_s = time.monotonic()
        if self._deadline_s is None:
            self._deadline_s = now_s
        self._deadline_s += self.control_dt_s
        self._started_late = now_s >= self._deadline_s
        if self._started_late:
            self._overruns += 1
            if now_s - self._deadline_s > self.control_dt_s:
                self._deadline_s = now_s
            return
        if self._deadline_s - now_s > SPIN_S:
            time.sleep(self._deadline_s - now_s - SPIN_S)
        while time.monotonic() < self._deadline_s:
            pass

    def close(self) -> None:
        """Damping commands, wheel drivers idle, then the socket and the bus closed; a second call does nothing."""
        if self._closed:
            return
        self._closed = True
        try:
            try:
                for _ in range(SAFE_STOP_REPEATS):
                    self._send_safe()
                    time.sleep(self.control_dt_s)
                    self._poll()  # count the answers, for the last /link record
            finally:
                if self._wheels is not None:
                    self._wheels.safe_stop()
        finally:
            try:
                if self._wheels is not None:
                    self._wheels.close()
            finally:
                self._link.close()
                self._scheduling.restore()
                gc.unfreeze()

    # --- link health ----------------------------------------------------------------------------------
    def link_status(self) -> dict[str, float | int | str]:
        """Packet counters and ages for /link and the safety layer's watchdog."""
        stats = self._link.stats
        status: dict[str, float | int | str] = {
            "sent": stats.sent, "received": stats.received, "bad_crc": stats.bad_crc, "bad_size": stats.bad_size,
            "lost": stats.lost, "late": stats.late, "stale_ticks": self._stale_ticks, "foreign": stats.foreign,
            "tick_jumps": stats.tick_jumps, "bad_quaternion": stats.bad_quaternion, "bad_mode": stats.bad_mode,
            "link_fault": stats.fault,
            "behind_ticks": self._behind_ticks,
            "state_age_ms": 1e3 * self._link.age_s(), "crc_error_streak": self._crc_error_streak,
            "overruns": self._overruns,
            "realtime_priority": self._scheduling.granted_priority, "realtime_refused": self._scheduling.refused}
        if self._wheels is not None:
            errors = self._wheel_feedback.errors
            status.update(wheel_feedback_age_ms=1e3 * self._wheel_feedback.age_s, wheel_errors=len(errors),
                          wheel_fault=errors[0] if errors else "")
        return status
