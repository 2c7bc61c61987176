"""Malformed and forged packets into the hardware client, through a UDP proxy between it and the emulator (all on
127.0.0.1): the client (`quadcal drop-test --backend hardware`, a process of its own) talks to the proxy as its
robot; the proxy forwards each LowCmd to the emulator and each LowState back, and once the robot is falling
(the emulator lets go at 0.3 s, the wheels turn it upright) it tampers with one state. It also listens to the
wheels' CAN bus. Whatever the fault: no traceback, the documented exit code (0 when the fault is dropped and the
run goes on, 1 for a safety stop) with one line, a finished log (the stock mcap reader reads it to its summary)
and summary.json; after a fault that stops the run, the emulator gets damping commands and zero wheel torque
only (but for the one command the client may have had in flight, computed from the state before)."""

from __future__ import annotations

import json
import select
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from quadcal.backends.hardware import can_odrive
from quadcal.backends.hardware.backend import SAFE_STOP_REPEATS, HardwareBackend
from quadcal.backends.hardware.can_bus import open_bus
from quadcal.backends.hardware.unitree_lowlevel import MODE_DAMPING, MODE_SERVO, LowCmd, LowState
from quadcal.cli.common import HardwareOptions, with_hardware_addresses
from quadcal.errors import SafetyStop
from quadcal.profile import load_profile

HOST = "127.0.0.1"
FAULT_AT_STATE = 500  # 0.5 s of robot time: the robot is falling, the wheels are turning it
RUN_TIMEOUT_S = 60.0
REPLAY_AGE_STATES = 100
WILD_HIP_RAD = 2.5  # far outside the hip's ±0.8 rad: a state carrying it, if taken, would stop the run itself
N_JOINTS = 12
QUIET_S = 0.1  # five safe-stop periods and more: no command after that long is still to come
REPLY_WAIT_MS = 50.0  # the client waits for the answer to each command: lockstep, so when the fault comes at
# most the one command sent after the last trusted state read is in flight


def _tamper(data: bytes, change: Callable[[LowState], None]) -> bytes:
    """The state with `change` applied, re-sealed with a correct CRC."""
    state = LowState.unpack(data)
    change(state)
    return state.pack()


def _flip_byte(data: bytes) -> bytes:
    damaged = bytearray(data)
    damaged[100] ^= 0x01
    return bytes(damaged)


def _jump(state: LowState) -> None:
    state.tick = (state.tick + 10**9) & 0xFFFFFFFF


def _zero_quaternion(state: LowState) -> None:
    state.imu.quat_wxyz[:] = 0.0


def _long_quaternion(state: LowState) -> None:
    state.imu.quat_wxyz *= np.float32(1.002)


def _damping_mode(state: LowState) -> None:
    state.motor.mode[:N_JOINTS] = MODE_DAMPING


def _wild_hip(state: LowState) -> None:
    state.motor.q_rad[0] = WILD_HIP_RAD


@dataclass
class Fault:
    """What the proxy does to state number FAULT_AT_STATE: replace it (`replace`), and/or send extra datagrams
    after it (`extra`: from the proxy's own address, or from another socket when `forged`)."""

    replace: Callable[[bytes], bytes] | None = None
    extra: Callable[[bytes, list[bytes]], list[bytes]] | None = None
    forged: bool = False
    watchdog_ms: float = 1000.0  # the watchdog is not under test here, and a busy 2-core test host has stalled the
    # client-proxy-emulator chain for 205 ms mid-run


FAULTS = {
    "wrong size": Fault(replace=lambda d: d[:-3]),
    "bad crc": Fault(replace=_flip_byte),
    "forged sender": Fault(extra=lambda d, _: [_tamper(d, lambda s: (setattr(s, "tick", s.tick + 1), _wild_hip(s)))],
                           forged=True),
    "replayed": Fault(extra=lambda _, history: [history[-REPLAY_AGE_STATES]]),
    "tick jump": Fault(replace=lambda d: _tamper(d, _jump)),
    "zero quaternion": Fault(replace=lambda d: _tamper(d, _zero_quaternion)),
    "quaternion of norm 1.002": Fault(replace=lambda d: _tamper(d, _long_quaternion)),
    # the damping sent in the open handshake must be out of the link's trust window (watchdog + period) by the fault
    "motors in damping": Fault(replace=lambda d: _tamper(d, _damping_mode), watchdog_ms=200.0),
}


@dataclass
class Seen:
    """What crossed the proxy and the CAN bus, each with the number of states forwarded before it."""

    lowcmd_modes: list[tuple[int, int]] = field(default_factory=list)  # (states before, joint mode)
    wheel_torques: list[tuple[int, float]] = field(default_factory=list)  # (states before, N·m)
    states: int = 0
    fault_sent: bool = False


class Proxy:
    """Client <-> front socket (the client's robot) | back socket <-> emulator; one thread, one select loop,
    also reading the torque setpoints to our wheel nodes off the CAN bus."""

    def __init__(self, emulator_port: int, fault: Fault, wheel_nodes: tuple[int, ...]) -> None:
        self.front = self._socket()
        self.back = self._socket()
        self.forger = self._socket()
        self.bus = open_bus("udp_multicast", None)
        self._emulator = (HOST, emulator_port)
        self._fault = fault
        self._torque_ids = {can_odrive.arbitration_id(n, can_odrive.CMD_SET_INPUT_TORQUE) for n in wheel_nodes}
        self._client: tuple[str, int] | None = None
        self._history: list[bytes] = []
        self.seen = Seen()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    @staticmethod
    def _socket() -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind((HOST, 0))
        return sock

    @property
    def robot(self) -> str:
        return f"{HOST}:{self.front.getsockname()[1]}"

    def _serve(self) -> None:
        while not self._stop.is_set():
            readable, _, _ = select.select([self.front, self.back, self.bus], [], [], 0.05)
            if self.bus in readable:  # first: frames sent before a state's command count as before that state
                while (msg := self.bus.recv(0.0)) is not None:
                    if msg.arbitration_id in self._torque_ids and not msg.is_remote_frame:
                        self.seen.wheel_torques.append((self.seen.states, struct.unpack("<f", msg.data[:4])[0]))
            if self.front in readable:
                data, self._client = self.front.recvfrom(4096)
                mode = int(LowCmd.unpack(data).motor.mode[0])
                self.seen.lowcmd_modes.append((self.seen.states, mode))
                self.back.sendto(data, self._emulator)
            if self.back in readable:
                self._forward_state(self.back.recv(4096))

    def _forward_state(self, data: bytes) -> None:
        assert self._client is not None
        self.seen.states += 1
        out = [data]
        if self.seen.states == FAULT_AT_STATE:
            fault = self._fault
            if fault.replace is not None:
                out = [fault.replace(data)]
            if fault.extra is not None:
                extra = fault.extra(data, self._history)
                if fault.forged:
                    for datagram in extra:
                        self.forger.sendto(datagram, self._client)
                else:
                    out += extra
            self.seen.fault_sent = True
        for datagram in out:
            self.front.sendto(datagram, self._client)
        self._history.append(data)

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        for sock in (self.front, self.back, self.forger):
            sock.close()
        self.bus.shutdown()


def _wait_until_quiet(received: list[int], quiet_s: float, timeout_s: float = 5.0) -> None:
    """Return once `received` has not grown for quiet_s (or after timeout_s)."""
    give_up_s = time.monotonic() + timeout_s
    count, since_s = len(received), time.monotonic()
    while time.monotonic() < give_up_s and time.monotonic() - since_s < quiet_s:
        time.sleep(0.002)
        if len(received) != count:
            count, since_s = len(received), time.monotonic()


def _run_client(profile: Path, proxy: Proxy, out: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "quadcal", "drop-test", "--profile", str(profile), "--backend",
                           "hardware", "--robot", proxy.robot, "--can", "udp_multicast", "--yes", "--quiet",
                           "--out", str(out)],
                          capture_output=True, text=True, timeout=RUN_TIMEOUT_S)


def _stock_mcap_messages(path: Path) -> dict[str, list[dict]]:
    """Every message by topic, read with the mcap package's own reader (which also needs the summary)."""
    by_topic: dict[str, list[dict]] = {}
    with path.open("rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None  # the log was finished: summary and footer written
        for _, channel, message in reader.iter_messages():
            by_topic.setdefault(channel.topic, []).append(json.loads(message.data))
    return by_topic


@pytest.mark.parametrize("name", list(FAULTS))
def test_a_bad_packet_is_dropped_or_ends_in_the_safe_stop(name, hw_profile, emulator, tmp_path):
    path = hw_profile(watchdog_ms=FAULTS[name].watchdog_ms, reply_wait_ms=REPLY_WAIT_MS)
    nodes = load_profile(path).profile.hardware.wheel_node_ids[:2]
    em = emulator(path, "--start", "drop", "--release-after", "0.3")
    proxy = Proxy(em.port, FAULTS[name], nodes)
    try:
        run = _run_client(path, proxy, tmp_path / "run")
    finally:
        proxy.close()
    stats = em.stop()
    seen = proxy.seen
    assert seen.fault_sent, f"the run ended before the fault: {run.stderr}"
    assert "Traceback" not in run.stderr, run.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    link = summary["link"]
    log = _stock_mcap_messages(tmp_path / "run" / "run.mcap")
    states = log["/state"]
    # never a state from bad data in the log: robot time never goes back (a tick without a new state logs the
    # one before again) and goes forward a few periods at a time, the quaternion is a unit one, the hip in range
    t_s = np.array([s["t_s"] for s in states])
    assert np.all(np.diff(t_s) >= 0) and np.all(np.diff(t_s) < 0.1)
    assert np.allclose([np.linalg.norm(s["imu_quat_wxyz"]) for s in states], 1.0, atol=1e-3)
    assert max(abs(s["q_joint_rad"][0]) for s in states) < 1.0
    if name in ("wrong size", "bad crc", "forged sender", "replayed"):
        assert run.returncode == 0 and summary["safety_stop"] is None, run.stderr
        counter = {"wrong size": "bad_size", "bad crc": "bad_crc", "forged sender": "foreign", "replayed": "late"}
        assert link[counter[name]] >= 1 and link["link_fault"] == ""
        return
    assert run.returncode == 1, run.stderr
    assert run.stderr.count("\n") == 1 and run.stderr.startswith("quadcal: error: safety stop: link fault: ")
    assert summary["safety_stop"].startswith("link fault: ")
    key = {"tick jump": "tick_jumps", "motors in damping": "bad_mode"}.get(name, "bad_quaternion")
    assert link[key] == 1
    # after the fault: at most the one command in flight, computed from the state before, then damping only
    after = [mode for states_before, mode in seen.lowcmd_modes if states_before >= FAULT_AT_STATE]
    servo_in_flight = after.index(MODE_DAMPING)
    assert servo_in_flight <= 1 and all(m == MODE_SERVO for m in after[:servo_in_flight])
    assert after[servo_in_flight:] == [MODE_DAMPING] * (len(after) - servo_in_flight)
    assert len(after) - servo_in_flight >= SAFE_STOP_REPEATS
    torques = [tau for states_before, tau in seen.wheel_torques if states_before >= FAULT_AT_STATE]
    assert any(tau != 0.0 for states_before, tau in seen.wheel_torques if states_before < FAULT_AT_STATE)
    assert all(tau == 0.0 for tau in torques[2 * servo_in_flight:]) and len(torques) >= 2 * SAFE_STOP_REPEATS
    assert stats["last_mode"] == "damping" and stats["wheel_torque_nm"] == [0.0, 0.0] and not stats["wheels_active"]
    commands = log["/command"]
    assert commands[-1]["damping_only"] == 1 and not any(c["damping_only"] for c in commands[:-1])


@pytest.mark.parametrize("change, faulty", [(_zero_quaternion, True), (_damping_mode, False)])
def test_a_fault_while_opening_stops_at_once(change, faulty, hw_profile):
    """A robot whose first answer is already faulty (a zero quaternion) stops the open with the link fault on that
    answer (tick 1000): one handshake command and the safe stop's, not a second of handshake until the open
    timeout; damping only. One answering damping to damping commands opens."""
    robot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # each datagram read and answered on its own
    robot.bind((HOST, 0))
    robot.settimeout(0.01)
    modes: list[int] = []
    done = threading.Event()

    def serve() -> None:
        while not done.is_set():
            try:
                data, sender = robot.recvfrom(4096)
            except TimeoutError:
                continue
            lc = LowCmd.unpack(data)
            modes.append(int(lc.motor.mode[0]))
            state = LowState(tick=1000 * len(modes))
            state.motor.mode[:N_JOINTS] = lc.motor.mode[:N_JOINTS]
            change(state)
            robot.sendto(state.pack(), sender)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    path = hw_profile(base="a1")
    profile = with_hardware_addresses(load_profile(path), HardwareOptions(robot=robot.getsockname(), can=None))
    try:
        if not faulty:
            HardwareBackend(profile.profile).close()
        else:
            with pytest.raises(SafetyStop, match=r"link fault: IMU quaternion of norm 0 at tick 1000"):
                HardwareBackend(profile.profile)
        _wait_until_quiet(modes, QUIET_S)  # the safe stop's last commands reach the robot thread
    finally:
        done.set()
        thread.join()
        robot.close()
    assert modes and all(m == MODE_DAMPING for m in modes)
    if faulty:
        assert len(modes) == 1 + SAFE_STOP_REPEATS
