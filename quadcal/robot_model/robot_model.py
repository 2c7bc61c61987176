"""The realistic robot between a physics engine and the controller: what its sensors report, when its commands
arrive, what its wheel motors deliver. The MuJoCo backend feeds it the true readings and applies what it returns.

    sensors   true readings taken `state_latency` ago → encoders, IMU + onboard filter, raw foot sensors, wheel
              speeds held between CAN feedback frames → SensorState
    commands  each command reaches the leg motors after compute + command latency, and the wheel drivers after
              compute + its CAN frames (frame_bits / bitrate each, one frame per wheel); the newest arrived command
              is in force
    wheels    current-loop lag, back-EMF envelope and bearing friction, per physics step

The joint actuators' envelope, strength and friction, and the contact model, are applied by the backend to the
physics itself (they are properties of the plant, not of the link).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.robot import Command, SensorState
from quadcal.robot_model.config import RobotModelConfig
from quadcal.robot_model.draws import ModelDraw, draw_model, model_streams
from quadcal.robot_model.encoders import EncoderModel
from quadcal.robot_model.foot_sensors import FootSensorModel
from quadcal.robot_model.imu import ImuModel
from quadcal.robot_model.timing import DelayLine, SampleHistory, delay_steps
from quadcal.robot_model.wheel_motors import WheelMotorModel


@dataclass(frozen=True)
class TrueReadings:
    """What the physics gives at one instant, in the units and frames of SensorState; foot forces are the true
    normal forces in N, the quaternion is the base's true orientation."""

    q_joint_rad: np.ndarray
    dq_joint_rad_s: np.ndarray
    tau_joint_nm: np.ndarray
    quat_wxyz: np.ndarray
    gyro_rad_s: np.ndarray
    acc_m_s2: np.ndarray
    foot_force_n: np.ndarray
    wheel_speed_rad_s: np.ndarray


class RobotModel:
    """One run's realistic robot: models drawn from the seed, delay lines for state and commands."""

    def __init__(self, cfg: RobotModelConfig, *, seed: int, physics_dt_s: float, control_dt_s: float,
                 wheel_torque_max_nm: np.ndarray, can_bitrate_bps: float):
        self.cfg = cfg
        self.seed = seed
        self.physics_dt_s = physics_dt_s
        self.control_dt_s = control_dt_s
        streams = model_streams(seed)
        self.draw: ModelDraw = draw_model(cfg, streams["draws"])
        d = self.draw
        self.imu = ImuModel(cfg.imu, d.gyro_bias_rad_s, d.acc_bias_m_s2, streams["imu"])
        self.encoders = EncoderModel(cfg.encoders, d.joint_torque_constant_error, streams["encoders"])
        self.feet = FootSensorModel(cfg.foot_sensors, d.foot_scale_raw_per_n, d.foot_offset_raw,
                                    streams["foot_sensors"])
        self.wheels = WheelMotorModel(cfg.wheel_motors, np.asarray(wheel_torque_max_nm, dtype=float))
        t = cfg.timing
        self.state_delay_steps = delay_steps(t.state_latency_s, physics_dt_s)
        self.leg_latency_s = t.command_latency_s
        self.wheel_latency_s = len(wheel_torque_max_nm) * t.can_frame_bits / can_bitrate_bps
        self._history: SampleHistory[TrueReadings] | None = None
        self._legs: DelayLine[Command] = DelayLine(Command.zero(len(wheel_torque_max_nm)))
        self._wheels: DelayLine[np.ndarray] = DelayLine(np.zeros(len(wheel_torque_max_nm)))
        self._compute_s = 0.0

    # --- the run --------------------------------------------------------------------------------------
    def reset(self, first: TrueReadings, idle: Command) -> None:
        """A new run from rest: the filter converged at the true attitude, nothing in flight."""
        self.imu.reset(first.quat_wxyz)
        self.feet.reset()
        self.wheels.reset()
        self._history = SampleHistory(self.state_delay_steps, first)
        self._legs.reset(idle)
        self._wheels.reset(idle.tau_wheel_nm)
        self._compute_s = 0.0

    @property
    def needs_every_step(self) -> bool:
        """Whether the backend must `record` true readings at every physics step (a state latency)."""
        return self.state_delay_steps > 0

    def record(self, readings: TrueReadings) -> None:
        """The true readings of one physics step (only while `needs_every_step`)."""
        assert self._history is not None
        self._history.push(readings)

    def delayed(self) -> TrueReadings:
        """The recorded readings `state_latency` old (while `needs_every_step`)."""
        assert self._history is not None
        return self._history.delayed()

    def sense(self, t_s: float, r: TrueReadings) -> SensorState:
        """What the robot reports at this control tick from the readings it took (`delayed()` under a state
        latency, else the readings now); call once per tick."""
        q, dq, tau = self.encoders.measure(r.q_joint_rad, r.dq_joint_rad_s, r.tau_joint_nm)
        quat, gyro, acc = self.imu.measure(r.gyro_rad_s, r.acc_m_s2, self.control_dt_s, r.quat_wxyz)
        return SensorState(t_s=t_s, q_joint_rad=q, dq_joint_rad_s=dq, tau_joint_nm=tau, imu_quat_wxyz=quat,
                           imu_gyro_rad_s=gyro, imu_acc_m_s2=acc,
                           wheel_speed_rad_s=self.wheels.feedback_rad_s(r.wheel_speed_rad_s, t_s),
                           foot_force_raw=self.feet.measure(r.foot_force_n, self.control_dt_s))

    def charge_compute(self, compute_s: float) -> float:
        """The compute time the next command carries, by the timing mode: the measured one, the fixed one, or 0."""
        t = self.cfg.timing
        self._compute_s = {"measured": compute_s, "fixed_ms": t.compute_fixed_ms * 1e-3}.get(t.compute, 0.0)
        return self._compute_s

    def send(self, cmd: Command, step: int) -> None:
        """A command leaves the controller at physics step `step` (after the compute time it was charged)."""
        dt = self.physics_dt_s
        wheels = np.zeros_like(cmd.tau_wheel_nm) if cmd.damping_only else cmd.tau_wheel_nm  # damping: wheels off
        self._legs.send(cmd, step, delay_steps(self._compute_s + self.leg_latency_s, dt))
        self._wheels.send(wheels, step, delay_steps(self._compute_s + self.wheel_latency_s, dt))
        self._compute_s = 0.0

    def leg_command(self, step: int) -> Command:
        """The command the leg motors have at physics step `step`."""
        return self._legs.at(step)

    def wheel_torque_nm(self, step: int, omega_rad_s: np.ndarray) -> np.ndarray:
        """The torque the wheel motors deliver during physics step `step`."""
        return self.wheels.torque_nm(self._wheels.at(step), omega_rad_s, self.physics_dt_s)

    def summary(self) -> dict[str, object]:
        """The run's drawn values and timing, for its log and summary.json."""
        t = self.cfg.timing
        return {"seed": self.seed, "draw": self.draw.as_dict(),
                "timing": {"compute": t.compute, "compute_fixed_ms": t.compute_fixed_ms,
                           "state_latency_s": self.state_delay_steps * self.physics_dt_s,
                           "leg_command_latency_s": self.leg_latency_s,
                           "wheel_command_latency_s": self.wheel_latency_s}}
