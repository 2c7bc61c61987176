"""The realistic robot model's parameters: the profile's `simulation:` sub-sections imu, encoders, foot_sensors,
joint_actuators, wheel_motors, timing and contact.

Every value is ground truth of the simulated robot, never read by a controller. Each default cites its source in
docs/REALISM.md (section §n, tag [DS] vendor spec, [SDK] vendor code, [MEAS] measured by someone, [SIM] another
simulator's choice, [DER] derived, [NONE] an assumption to be measured on the robot). A range (lo, hi) is drawn
uniformly once per run from the run's seed; a *_std value is the standard deviation of a per-run draw or of
white noise per sample, as its name says. `--sim ideal` ignores all of it; `RobotModelConfig.zero()` is the model
that adds nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from quadcal.schema import rng

Range = tuple[float, float]


@dataclass(frozen=True)
class ImuConfig:
    """6-axis IMU and the onboard attitude filter that turns its readings into the reported quaternion."""

    # [NONE] between MEMS datasheet class and EKF tunings (§3)
    gyro_noise_std_rad_s: float = field(default=0.01, metadata=rng(0.0, 1.0))
    gyro_bias_std_rad_s: float = field(default=0.005, metadata=rng(0.0, 0.5))  # [NONE] per-run turn-on bias
    gyro_bias_walk_rad_s_per_sqrt_s: float = field(default=2e-4, metadata=rng(0.0, 0.1))  # [SIM] Cerberus gyr_w (§3)
    acc_noise_std_m_s2: float = field(default=0.1, metadata=rng(0.0, 5.0))  # [NONE] MEMS class at 1 kHz (§3)
    acc_bias_std_m_s2: float = field(default=0.05, metadata=rng(0.0, 2.0))  # [NONE] per-run turn-on bias
    acc_bias_walk_m_s2_per_sqrt_s: float = field(default=4e-4, metadata=rng(0.0, 0.1))  # [SIM] Cerberus acc_w (§3)
    # Onboard filter (Unitree's is unpublished, §3 [NONE]): a complementary filter that integrates the gyro and
    # pulls roll and pitch toward the accelerometer's gravity direction at this rate while |acc| is near g.
    filter_gain_per_s: float = field(default=1.0, metadata=rng(0.0, 100.0))
    filter_acc_window_m_s2: float = field(default=1.0, metadata=rng(0.0, 10.0))  # trust acc within g ± this


@dataclass(frozen=True)
class EncoderConfig:
    """Joint encoders and the motor board's reports (Unitree MotorState q, dq, tauEst)."""

    position_quantum_rad: float = field(default=4.2e-5, metadata=rng(0.0, 0.1))  # [DER] 2π/(16384·9.1) (§2)
    velocity_quantum_rad_s: float = field(default=8.6e-4, metadata=rng(0.0, 1.0))  # [DER] rotor W×128 / 9.1 (§2)
    velocity_noise_std_rad_s: float = field(default=0.02, metadata=rng(0.0, 5.0))  # [NONE] "very noisy" (§2)
    torque_quantum_nm: float = field(default=0.036, metadata=rng(0.0, 1.0))  # [DER] 9.1/256 (§1)
    torque_noise_std_nm: float = field(default=0.05, metadata=rng(0.0, 5.0))  # [NONE] (§1)
    torque_constant_error_range: Range = field(default=(-0.05, 0.05), metadata=rng(-0.5, 0.5))  # [NONE] per motor


@dataclass(frozen=True)
class FootSensorConfig:
    """Pneumatic foot-pad pressure sensors: raw = scale·F_z + offset + drift + noise, int16, saturating (§4)."""

    scale_raw_per_n: Range = field(default=(4.0, 6.0), metadata=rng(0.0, 1000.0))  # [NONE] drawn per foot
    offset_raw: Range = field(default=(-22.0, -1.0), metadata=rng(-32768.0, 32767.0))  # [MEAS] unloaded −1 to −22
    drift_walk_raw_per_sqrt_s: float = field(default=0.5, metadata=rng(0.0, 1000.0))  # [MEAS] drifts; size [NONE]
    noise_std_raw: float = field(default=2.0, metadata=rng(0.0, 1000.0))  # [NONE]
    saturation_raw: float = field(default=1500.0, metadata=rng(1.0, 32767.0))  # [NONE] pad pressure range


@dataclass(frozen=True)
class JointActuatorConfig:
    """Leg motors: torque–speed envelope, friction, rotor inertia, per-motor strength."""

    peak_torque_nm: float = field(default=33.5, metadata=rng(0.0, 100.0))  # [DS] (§1)
    # τ_max(ω) = peak·clip(1 − ω/no_load, 0, 1) in the driving direction (None: a flat ±peak) [DS] 21 rad/s, [SIM]
    no_load_speed_rad_s: float | None = field(default=21.0, metadata=rng(0.1, 100.0))
    coulomb_friction_nm: float = field(default=0.2, metadata=rng(0.0, 5.0))  # [SIM] frictionloss 0.2 (§1)
    # None keeps the MJCF's value (models/a1.xml: damping 1, armature 0.01)
    viscous_friction_nm_s_per_rad: float | None = field(default=0.01, metadata=rng(0.0, 5.0))  # [SIM] URDF (§1)
    armature_kgm2: float | None = field(default=0.01, metadata=rng(0.0, 1.0))  # [SIM]; [DER] 9.3e-3 (§1)
    strength_scale_range: Range = field(default=(0.9, 1.1), metadata=rng(0.0, 2.0))  # [SIM] RMA, walk-these-ways


@dataclass(frozen=True)
class WheelMotorConfig:
    """Reaction-wheel motors and their drivers (ODrive defaults, §5)."""

    # None: no current-loop lag / no back-EMF limit
    current_bandwidth_rad_s: float | None = field(default=1000.0, metadata=rng(1.0, 1e6))  # [SDK] ODrive (§5)
    no_load_speed_rad_s: float | None = field(default=398.0, metadata=rng(1.0, 5000.0))  # [DS] 3800 RPM (FACTS §2)
    bearing_friction_nm: float = field(default=0.005, metadata=rng(0.0, 1.0))  # [NONE] measure by spin-down (§5)
    feedback_period_s: float = field(default=0.01, metadata=rng(0.0, 1.0))  # [SDK] ODrive encoder estimates (§5)


@dataclass(frozen=True)
class TimingConfig:
    """Link latency each way and the controller's own compute time.

    compute: `measured` delays each command by the time its step took (rounded up to physics steps); `fixed_ms`
    by compute_fixed_ms; `none` not at all. A step longer than the control period is a deadline miss: the
    previous command stays in force until the late one arrives.
    """

    state_latency_s: float = field(default=0.0005, metadata=rng(0.0, 0.1))  # [NONE] 1–2 ms round trip (§5)
    command_latency_s: float = field(default=0.0005, metadata=rng(0.0, 0.1))  # [NONE] 1–2 ms round trip (§5)
    can_frame_bits: int = field(default=125, metadata=rng(0, 1000))  # [DER] 111–135 bits per 8-byte frame (§5)
    compute: str = field(default="measured", metadata={"choices": ("measured", "fixed_ms", "none")})
    compute_fixed_ms: float = field(default=0.0, metadata=rng(0.0, 1000.0))


@dataclass(frozen=True)
class ContactConfig:
    """Ground friction drawn per run (independent of the controller's μ), foot compliance, self-collision."""

    # None keeps the scene's and the MJCF's values
    ground_friction_range: Range | None = field(default=(0.6, 0.85), metadata=rng(0.0, 5.0))  # [handbook] (§7)
    foot_solref_timeconst_s: float | None = field(default=0.02, metadata=rng(0.001, 1.0))  # [NONE] ~1.6 mm sink
    self_collision: bool = True  # legs with legs and with the trunk (§8)


@dataclass(frozen=True)
class RobotModelConfig:
    """All of the realistic model, as the profile gives it."""

    imu: ImuConfig = ImuConfig()
    encoders: EncoderConfig = EncoderConfig()
    foot_sensors: FootSensorConfig = FootSensorConfig()
    joint_actuators: JointActuatorConfig = JointActuatorConfig()
    wheel_motors: WheelMotorConfig = WheelMotorConfig()
    timing: TimingConfig = TimingConfig()
    contact: ContactConfig = ContactConfig()

    @staticmethod
    def zero() -> "RobotModelConfig":
        """Every model parameter zero (no noise, bias, quantum, friction, latency, compute delay; unit strength and
        foot scale, no offset): the realistic path with nothing to add, which must reproduce `ideal` exactly."""
        return RobotModelConfig(
            imu=ImuConfig(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, filter_gain_per_s=0.0),
            encoders=EncoderConfig(0.0, 0.0, 0.0, 0.0, 0.0, (0.0, 0.0)),
            foot_sensors=FootSensorConfig((1.0, 1.0), (0.0, 0.0), 0.0, 0.0, 32767.0),
            joint_actuators=JointActuatorConfig(33.5, None, 0.0, None, None, (1.0, 1.0)),
            wheel_motors=WheelMotorConfig(None, None, 0.0, 0.0),
            timing=TimingConfig(0.0, 0.0, 0, "none", 0.0),
            contact=ContactConfig(None, None, False))
