"""The robot's data: joint tables, what its sensors report, what its motors are commanded, and a simulator's
ground truth. The bottom layer: every other package imports it, it imports none of them.

Joint order everywhere is FR, FL, RR, RL and, per leg, hip, thigh, calf (12 joints), which is also the
Unitree motor order. Wheel order is (roll wheel, pitch wheel) when a wheel module is fitted.

A controller sees only `SensorState` (encoders, IMU, wheel speeds), exactly what the real robot reports.
`GroundTruth` exists only in simulation and is for metrics, never for control.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

N_JOINTS = 12
LEG_NAMES = ("FR", "FL", "RR", "RL")
JOINT_NAMES = tuple(f"{leg}_{j}" for leg in LEG_NAMES for j in ("hip", "thigh", "calf"))


@dataclass(frozen=True)
class SensorState:
    """What the robot's own sensors report at one control tick.

    Shapes: joints (12,), IMU quaternion (4,) as (w, x, y, z) of base in world, gyro and accelerometer (3,)
    in the IMU (= base) frame, the accelerometer giving specific force (reads +g upward at rest, 0 in free fall).
    `foot_force_raw` (4,): the foot contact sensors as the A1 reports them (`footForce`, int16 pressure units,
    held as float64 integers), not newtons: raw = k F_z + offset, offsets drifting and possibly negative,
    saturating at the int16 range. Newtons come from quadcal.control.contact_force.
    """

    t_s: float
    q_joint_rad: np.ndarray
    dq_joint_rad_s: np.ndarray
    tau_joint_nm: np.ndarray
    imu_quat_wxyz: np.ndarray
    imu_gyro_rad_s: np.ndarray
    imu_acc_m_s2: np.ndarray
    wheel_speed_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    foot_force_raw: np.ndarray = field(default_factory=lambda: np.zeros(4))


@dataclass
class Command:
    """One control tick's command, applied by the motor drivers as
    tau = tau_ff + kp (q_des - q) + kd (dq_des - dq) per joint (the Unitree servo law), and wheel torques.

    `damping_only` asks for the motors' passive damping mode (the safe stop on hardware).
    """

    tau_joint_nm: np.ndarray
    q_des_rad: np.ndarray
    dq_des_rad_s: np.ndarray
    kp_nm_per_rad: np.ndarray
    kd_nm_s_per_rad: np.ndarray
    tau_wheel_nm: np.ndarray
    damping_only: bool = False

    @staticmethod
    def zero(n_wheels: int) -> "Command":
        """Zero torque, zero gains: the motors do nothing."""
        z = np.zeros(N_JOINTS)
        return Command(z.copy(), z.copy(), z.copy(), z.copy(), z.copy(), np.zeros(n_wheels))

    @staticmethod
    def joint_pd(q_des_rad: np.ndarray, kp: float, kd: float, n_wheels: int) -> "Command":
        """Hold joints at q_des with PD gains and no feed-forward torque."""
        cmd = Command.zero(n_wheels)
        cmd.q_des_rad = np.asarray(q_des_rad, dtype=float).copy()
        cmd.kp_nm_per_rad[:] = kp
        cmd.kd_nm_s_per_rad[:] = kd
        return cmd


@dataclass(frozen=True)
class GroundTruth:
    """Simulator ground truth, for metrics only. Base pose in world, velocities: linear in world, angular in base."""

    t_s: float
    base_pos_world_m: np.ndarray
    base_quat_wxyz: np.ndarray
    base_lin_vel_world_m_s: np.ndarray
    base_ang_vel_base_rad_s: np.ndarray
    com_world_m: np.ndarray
    foot_contact: np.ndarray
    non_foot_contact: bool
    foot_pos_world_m: np.ndarray = field(default_factory=lambda: np.zeros((4, 3)))
    foot_force_n: np.ndarray = field(default_factory=lambda: np.zeros(4))  # true normal contact force per foot


@dataclass(frozen=True)
class StartPose:
    """Where a simulated run starts; a real robot is placed by hand and ignores it."""

    base_pos_world_m: tuple[float, float, float] = (0.0, 0.0, 0.30)
    base_rpy_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    q_joint_rad: tuple[float, ...] | None = None


@dataclass(frozen=True)
class SceneSpec:
    """A simulated world: a scene MJCF from models/ and attribute overrides of its named geoms
    (e.g. {"beam": {"size": "1.5 0.03 0.15"}}). A real robot's world is arranged by hand."""

    mjcf: str
    geom_overrides: tuple[tuple[str, str, str], ...] = ()  # (geom name, attribute, value)
