"""The emulator: the MuJoCo robot behind the robot's own protocols (Unitree low-level UDP for the legs, the
wheel drivers' CAN protocol for the wheels), so the hardware backend can run without a robot.

Lockstep: each LowCmd received advances the physics by one control period (n commands that arrive together: n
periods under the last of them) and is answered with one LowState whose tick is the simulated time in µs, as the
robot's tick is its clock, and whose joint motors report the modes that command set. A run goes at the client's
pace, and is deterministic while every answer is in before the client gives up waiting for it
(hardware.reply_wait_ms): a late one makes the client act on the previous state.
Between commands it waits in select on the socket, so it wakes when a command arrives and leaves the CPU to the
client meanwhile. Wheel torques are the simulated drivers' (OdriveSim / MitMotorSim) after the CAN frames of the
period: the client sends them before the LowCmd, but on two sockets a LowCmd may overtake them (4 of 5010 periods in
a 5 s trot here), so the emulator waits up to WHEEL_SETPOINT_WAIT_S for each armed wheel's setpoint
(`late_wheel_setpoints` counts the periods it gave up). The ODrive's encoder estimates go out after the step. Legs
in damping mode zero the wheel torque too (the MuJoCo backend's damping command).
The robot behind the wire is the MuJoCo backend's, `sim` ideal or realistic (the same robot model: noisy IMU and
its filter, quantized encoders, raw int16 foot sensors, actuator envelope, latency; the client's compute time is
its own, spent in real time, so none is charged here).
Set-up, as a technician does it by hand: `stand` (on the ground) or `drop` (held in the air at a height and
attitude by a stiff hold on the trunk, let go after release_after_s of robot time).
Faults, on the replies: each is dropped with probability drop_rate, else corrupted (one byte flipped, so its
CRC fails) with probability corrupt_rate, and sent delay_ms late; after stop_after_s of robot time the emulator
stops answering on UDP and CAN and the physics stops, but commands are still counted.
"""

from __future__ import annotations

import gc
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Literal

import mujoco
import numpy as np
from can import BusABC

from quadcal.robot import SceneSpec, StartPose
from quadcal.backends.hardware import can_odrive
from quadcal.backends.hardware.backend import mit_ranges, period_ticks
from quadcal.backends.hardware.can_bus import open_bus
from quadcal.backends.hardware.mit_sim import MitMotorSim
from quadcal.backends.hardware.odrive_sim import OdriveSim
from quadcal.backends.hardware.udp_link import UdpRobotEndpoint
from quadcal.backends.hardware.unitree_lowlevel import LOWSTATE_SIZE, MOTOR_OF_JOINT, LowCmd, lowcmd_to_command, \
    sensors_to_lowstate
from quadcal.backends.mujoco_sim import MujocoBackend
from quadcal.errors import InputError
from quadcal.model.standing import DROP_ATTITUDE_RANGE_RAD, standing_start
from quadcal.rotations import rpy_to_quat_wxyz
from quadcal.profile import Profile
from quadcal.schema import check_fields, param

STOP_CHECK_S = 0.01  # the longest wait for a command between two looks at should_stop()
WHEEL_SETPOINT_WAIT_S = 0.002  # the longest wait for a period's wheel setpoints after its LowCmd
HOLD_KP_N_PER_M = 4000.0  # the technician's hold on the trunk before a drop
HOLD_KD_N_S_PER_M = 400.0
HOLD_KP_NM_PER_RAD = 300.0
HOLD_KD_NM_S_PER_RAD = 30.0
TRUNK = "trunk"


@dataclass(frozen=True)
class WorldSetup:
    """How the robot is placed: standing on the ground, or held in the air for a drop (height of the feet
    above the ground, attitude roll/pitch) and let go after release_after_s."""

    start: Literal["stand", "drop"] = "stand"
    height_m: float = 0.5
    roll_rad: float = param(0.0, "--roll", range=DROP_ATTITUDE_RANGE_RAD)
    pitch_rad: float = param(0.6, "--pitch", range=DROP_ATTITUDE_RANGE_RAD)
    release_after_s: float = 1.2
    scene: SceneSpec | None = None

    def validate(self) -> None:
        if not 0.0 <= self.height_m <= 3.0:
            raise InputError(f"--height: expected 0 to 3 m, got {self.height_m:g}")
        check_fields(self)  # roll and pitch: the drop test's range
        if not 0.0 <= self.release_after_s <= 600.0:
            raise InputError(f"--release-after: expected 0 to 600 s, got {self.release_after_s:g}")


@dataclass(frozen=True)
class Faults:
    """Faults injected on the replies (see the module notes)."""

    drop_rate: float = 0.0
    corrupt_rate: float = 0.0
    delay_ms: float = 0.0
    stop_after_s: float | None = None
    seed: int = 0

    def validate(self) -> None:
        for name, rate in (("--drop-rate", self.drop_rate), ("--corrupt-rate", self.corrupt_rate)):
            if not 0.0 <= rate <= 1.0:
                raise InputError(f"{name}: expected a probability 0 to 1, got {rate:g}")
        if not 0.0 <= self.delay_ms <= 1000.0:
            raise InputError(f"--delay-ms: expected 0 to 1000 ms, got {self.delay_ms:g}")
        if self.stop_after_s is not None and not 0 <= self.stop_after_s <= 1e6:
            raise InputError(f"--stop-after: expected seconds ≥ 0, got {self.stop_after_s:g}")
        if not 0 <= self.seed <= 2**63 - 1:  # what numpy's generators take
            raise InputError(f"--seed: expected a whole number 0 to 2^63 - 1, got {self.seed}")


@dataclass
class EmulatorStats:
    """What the emulator saw: commands (damping among them, and the mode of the last), replies sent or lost,
    periods whose wheel setpoints it stopped waiting for."""

    commands: int = 0
    damping_commands: int = 0
    last_mode: str = "none"
    bad_commands: int = 0
    states_sent: int = 0
    dropped: int = 0
    corrupted: int = 0
    sim_time_s: float = 0.0
    stopped_answering: bool = False
    late_wheel_setpoints: int = 0
    wheels_active: bool = False
    wheel_torque_nm: tuple[float, ...] = ()


def start_pose(profile: Profile, world: WorldSetup) -> StartPose:
    """The standing start (the experiments' own), on the ground or `height_m` above it with the drop's attitude."""
    if world.start == "stand":
        return standing_start(profile)
    return replace(standing_start(profile, clearance_m=world.height_m),
                   base_rpy_rad=(world.roll_rad, world.pitch_rad, 0.0))


class Emulator:
    """MuJoCo behind a UdpRobotEndpoint and simulated wheel drivers on a CAN bus."""

    def __init__(self, profile: Profile, *, bind: tuple[str, int] = ("127.0.0.1", 8007),
                 can_address: tuple[str, str | None] = ("udp_multicast", None), world: WorldSetup = WorldSetup(),
                 faults: Faults = Faults(), sim: str = "ideal", seed: int = 0) -> None:
        faults.validate()
        world.validate()
        self._profile = profile
        self._world = world
        self._faults = faults
        self._sim = MujocoBackend(profile, scene=world.scene, sim=sim, seed=seed)
        self._start = start_pose(profile, world)
        self._sim.reset(self._start)
        self._quat0_wxyz = rpy_to_quat_wxyz(*self._start.base_rpy_rad)
        model = self._sim.model
        trunk = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, TRUNK)
        self._weight_n = -float(model.body_subtreemass[trunk]) * model.opt.gravity
        self._wheel_dof = np.array([model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, w.joint)]
                                    for w in profile.wheels], dtype=int)
        self._holding = world.start == "drop"
        self._rng = np.random.default_rng(faults.seed)
        self._delayed: deque[tuple[float, bytes]] = deque()
        self._periods = 0
        self._ticks_per_period = period_ticks(profile.control.control_dt_s)
        self._commands_seen = 0
        self.stats = EmulatorStats()
        self._endpoint = UdpRobotEndpoint(*bind)
        self._wheels: OdriveSim | MitMotorSim | None = None
        self._bus: BusABC | None = None
        if profile.wheels:
            try:
                self._bus = open_bus(*can_address, profile.hardware.can_bitrate, profile.hardware.can_udp_hop_limit)
            except BaseException:
                self._endpoint.close()
                raise
            self._wheels = self._wheel_sim(self._bus)

    def _wheel_sim(self, bus: BusABC) -> OdriveSim | MitMotorSim:
        """The profile's wheel drivers, simulated on the bus, reading the simulated wheel speeds."""
        hw = self._profile.hardware
        nodes = hw.wheel_node_ids[:len(self._profile.wheels)]
        if hw.wheel_driver == "mit":
            return MitMotorSim(bus, nodes, self._wheel_speeds_rad_s, mit_ranges(hw))
        # encoder estimates every half period (the call after each step is always due, the one before never), or
        # at the realistic robot's CAN feedback period when that is longer
        period_s = 0.5 * self._profile.control.control_dt_s
        if self._sim.robot_model is not None:
            period_s = max(period_s, self._profile.simulation.wheel_motors.feedback_period_s)
        return OdriveSim(bus, nodes, self._wheel_speeds_rad_s, encoder_period_s=period_s)

    def _wheel_speeds_rad_s(self) -> np.ndarray:
        """The simulated wheel speeds (n,), for the wheel driver simulators (read twice a command: the joint
        velocities alone, not the whole sensor state)."""
        return self._sim.data.qvel[self._wheel_dof].copy()

    @property
    def local_address(self) -> tuple[str, int]:
        """The UDP (host, port) the robot answers on."""
        return self._endpoint.local_address

    def serve(self, should_stop: Callable[[], bool]) -> EmulatorStats:
        """Answer commands until should_stop() is true (taking what arrived before it, to the last datagram);
        then take the last CAN frames and return the counts."""
        gc.freeze()  # keep the model and the libraries out of the collector's full passes: they stall a reply
        while True:
            stopping = should_stop()
            lowcmd = self._endpoint.poll()
            if lowcmd is not None:
                self._handle(lowcmd)
            self._send_due()
            if stopping:
                break
            self._endpoint.wait_readable(self._idle_wait_s())
        self.stats.bad_commands = self._endpoint.stats.bad_crc + self._endpoint.stats.bad_size
        if self._wheels is not None:
            self._wheels.step(float(self._sim.data.time))
            torque = self._wheels.applied_torque_nm()
            self.stats.wheel_torque_nm = tuple(float(t) for t in torque)
            self.stats.wheels_active = bool(np.any(
                self._wheels.motor_mode if isinstance(self._wheels, MitMotorSim)
                else self._wheels.axis_state == can_odrive.AXIS_STATE_CLOSED_LOOP))
        return self.stats

    def _handle(self, lowcmd: LowCmd) -> None:
        """Step the physics once per command received since the last call, under the newest; then reply."""
        n = self._endpoint.stats.received - self._commands_seen
        self._commands_seen += n
        cmd = lowcmd_to_command(lowcmd, len(self._profile.wheels))
        self.stats.commands += n
        self.stats.damping_commands += n if cmd.damping_only else 0
        self.stats.last_mode = "damping" if cmd.damping_only else "servo"
        if self.stats.stopped_answering:
            return
        data = self._sim.data
        if self._faults.stop_after_s is not None and data.time >= self._faults.stop_after_s:
            self.stats.stopped_answering = True
            return
        if self._wheels is not None:
            self.stats.late_wheel_setpoints += not self._wheels.await_setpoints(WHEEL_SETPOINT_WAIT_S)
            cmd.tau_wheel_nm = self._wheels.step(float(data.time))
        for _ in range(n):
            self._hold_or_release()
            self._sim.write_command(cmd)
            self._sim.advance()
        self._periods += n
        if self._wheels is not None:
            self._wheels.step(float(data.time))
        self.stats.sim_time_s = float(data.time)
        self._reply(sensors_to_lowstate(self._sim.read_state(), self._periods * self._ticks_per_period,
                                        lowcmd.motor.mode[MOTOR_OF_JOINT]).pack())

    def _hold_or_release(self) -> None:
        """While held, a stiff spring-damper wrench keeps the trunk at its start pose (carrying the weight, so
        the accelerometer reads +g); at release_after_s it lets go."""
        if not self._holding:
            return
        if self._sim.data.time >= self._world.release_after_s:
            self._holding = False
            self._sim.apply_wrench(TRUNK, np.zeros(3), np.zeros(3))
            return
        truth = self._sim.truth()
        rot_flat = np.zeros(9)
        mujoco.mju_quat2Mat(rot_flat, truth.base_quat_wxyz)
        rot = rot_flat.reshape(3, 3)
        err_base = np.zeros(3)
        mujoco.mju_subQuat(err_base, self._quat0_wxyz, truth.base_quat_wxyz)
        pos0 = np.asarray(self._start.base_pos_world_m)
        force = self._weight_n + HOLD_KP_N_PER_M * (pos0 - truth.base_pos_world_m) - \
            HOLD_KD_N_S_PER_M * truth.base_lin_vel_world_m_s
        torque = rot @ (HOLD_KP_NM_PER_RAD * err_base - HOLD_KD_NM_S_PER_RAD * truth.base_ang_vel_base_rad_s)
        com_in_base = rot.T @ (truth.com_world_m - truth.base_pos_world_m)
        self._sim.apply_wrench(TRUNK, force, torque, com_in_base)

    def _reply(self, packet: bytes) -> None:
        """Send a LowState through the fault injection."""
        drop, corrupt = self._rng.random(2)
        if drop < self._faults.drop_rate:
            self.stats.dropped += 1
            return
        if corrupt < self._faults.corrupt_rate:
            self.stats.corrupted += 1
            damaged = bytearray(packet)
            damaged[int(self._rng.integers(LOWSTATE_SIZE - 4))] ^= 0xFF
            packet = bytes(damaged)
        self._delayed.append((time.monotonic() + 1e-3 * self._faults.delay_ms, packet))
        self._send_due()

    def _idle_wait_s(self) -> float:
        """How long to wait for the next command: until the next delayed reply is due, at most STOP_CHECK_S."""
        if not self._delayed:
            return STOP_CHECK_S
        return min(self._delayed[0][0] - time.monotonic(), STOP_CHECK_S)

    def _send_due(self) -> None:
        """Send the replies whose delay is over."""
        now_s = time.monotonic()
        while self._delayed and self._delayed[0][0] <= now_s:
            if self._endpoint.reply(self._delayed.popleft()[1]):
                self.stats.states_sent += 1

    def close(self) -> None:
        """Close the socket and the bus."""
        self._endpoint.close()
        if self._bus is not None:
            self._bus.shutdown()

