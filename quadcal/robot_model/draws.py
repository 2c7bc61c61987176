"""What one realistic run draws from its seed: the robot's own constants for that run (IMU biases, foot-sensor
scales and offsets, motor strengths and torque-constant errors, the ground's friction), and one independent random
stream per model for its noise.

Each model's stream is spawned from `np.random.SeedSequence(seed)` by a fixed index, so a model's noise does not
change when another model is added or its parameters change. The drawn values go into the run's log metadata and
summary (`as_dict`), so a run can be reproduced and compared.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.robot import N_JOINTS
from quadcal.robot_model.config import RobotModelConfig

# Stream index of each use; fixed forever (see module docstring).
STREAMS = ("draws", "imu", "encoders", "foot_sensors")


@dataclass(frozen=True)
class ModelDraw:
    """One run's drawn constants. Shapes: IMU biases (3,) in the IMU frame; feet (4,) FR, FL, RR, RL; joints (12,)."""

    gyro_bias_rad_s: np.ndarray
    acc_bias_m_s2: np.ndarray
    foot_scale_raw_per_n: np.ndarray
    foot_offset_raw: np.ndarray
    joint_strength_scale: np.ndarray
    joint_torque_constant_error: np.ndarray
    ground_friction: float | None

    def as_dict(self) -> dict[str, object]:
        """Plain values (lists, floats) for metadata and summary.json."""
        return {"gyro_bias_rad_s": self.gyro_bias_rad_s.tolist(), "acc_bias_m_s2": self.acc_bias_m_s2.tolist(),
                "foot_scale_raw_per_n": self.foot_scale_raw_per_n.tolist(),
                "foot_offset_raw": self.foot_offset_raw.tolist(),
                "joint_strength_scale": self.joint_strength_scale.tolist(),
                "joint_torque_constant_error": self.joint_torque_constant_error.tolist(),
                "ground_friction": self.ground_friction}


def _uniform(rng: np.random.Generator, lo_hi: tuple[float, float], n: int) -> np.ndarray:
    """n uniform draws lo + (hi − lo)·u; a degenerate range gives exactly lo. The n draws are always taken, so
    the values drawn after these do not depend on this range."""
    lo, hi = lo_hi
    u = rng.random(n)
    return np.full(n, float(lo)) if lo == hi else lo + (hi - lo) * u


def model_streams(seed: int) -> dict[str, np.random.Generator]:
    """One independent Generator per name in STREAMS."""
    children = np.random.SeedSequence(seed).spawn(len(STREAMS))
    return {name: np.random.default_rng(child) for name, child in zip(STREAMS, children)}


def draw_model(cfg: RobotModelConfig, rng: np.random.Generator) -> ModelDraw:
    """Draw a run's constants: biases ~ N(0, σ²) per axis, ranges uniform, always the same number of draws in a
    fixed order (so a changed parameter changes only its own values)."""
    imu, enc, feet = cfg.imu, cfg.encoders, cfg.foot_sensors
    gyro_bias = imu.gyro_bias_std_rad_s * rng.standard_normal(3)
    acc_bias = imu.acc_bias_std_m_s2 * rng.standard_normal(3)
    friction = cfg.contact.ground_friction_range
    ground = _uniform(rng, friction if friction is not None else (0.0, 0.0), 1)
    return ModelDraw(
        gyro_bias_rad_s=gyro_bias,
        acc_bias_m_s2=acc_bias,
        foot_scale_raw_per_n=_uniform(rng, feet.scale_raw_per_n, 4),
        foot_offset_raw=np.round(_uniform(rng, feet.offset_raw, 4)),
        joint_strength_scale=_uniform(rng, cfg.joint_actuators.strength_scale_range, N_JOINTS),
        joint_torque_constant_error=_uniform(rng, enc.torque_constant_error_range, N_JOINTS),
        ground_friction=None if friction is None else float(ground[0]),
    )
