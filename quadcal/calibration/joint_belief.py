"""What the inertia identification assumes about the leg joints, which no profile key states, and how unsure it is.

The ground forces come from the joint torques, f_i = J_i⁻ᵀ ([M a + h]_i + friction_i − s_i τ_i) (quadcal.calibration
.stance_wrench), so two things the robot does not report enter every estimate:
- **joint friction**, b q̇ + f_c sign(q̇) per joint. Published A1 values disagree by two orders of magnitude
  (docs/REALISM.md §1): viscous 0.01 N·m·s/rad (unitree_ros, unitree_mujoco) up to the model's own (the MJCF's
  damping, 1 N·m·s/rad for models/a1.xml); Coulomb 0.2 N·m in all three models. With the feet's pads giving a
  little, q̇ is not exactly in phase with the body's rate, so a wrong b leaks into I (measured on the realistic
  robot at 4 Hz: about −9 % of I_z per N·m·s/rad).
- **the torque reading's scale** s_i = delivered / reported torque per motor: tauEst is the current times a
  nominal torque constant, and motors differ (the common stand-ins: motor strength [0.9, 1.1], torque
  constant ±5 %; REALISM §1, both [NONE] for the A1).
The estimate is the fit at the middle of each range (`nominal`); `draws` samples them (b and f_c uniform over
their ranges, s_i ~ N(1, TORQUE_SCALE_STD²) independently), and the spread of the refits is the model part of
the 95 % interval (quadcal.calibration.inertia_fit.inertia_interval95). The ranges are the published ones, which
the realistic simulation also draws its hidden values from (REALISM §1); a robot whose joint friction or torque
scales are measured narrows them, and nothing here reads a simulation's draw.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.robot import N_JOINTS

VISCOUS_LOW_NM_S_PER_RAD = 0.01  # unitree_ros / unitree_mujoco (REALISM §1); the high end is the model's damping
COULOMB_RANGE_NM = (0.0, 0.4)    # around the 0.2 N·m the three models agree on
TORQUE_SCALE_STD = 0.065         # √(0.1²/3 + 0.05²/3): strength U[0.9, 1.1] and torque constant U[±5 %] combined
MODEL_DRAWS = 200


@dataclass(frozen=True)
class JointBelief:
    """One belief about the leg joints: friction b q̇ + f_c sign(q̇) and delivered/reported torque scale s (12,)."""

    viscous_nm_s_per_rad: float
    coulomb_nm: float
    torque_scale: np.ndarray


def _viscous_range(model_damping_nm_s_per_rad: float) -> tuple[float, float]:
    high = max(model_damping_nm_s_per_rad, VISCOUS_LOW_NM_S_PER_RAD)
    return VISCOUS_LOW_NM_S_PER_RAD, high


def nominal(model_damping_nm_s_per_rad: float) -> JointBelief:
    """The middle of every range: what the estimate is fitted with."""
    lo, hi = _viscous_range(model_damping_nm_s_per_rad)
    return JointBelief(0.5 * (lo + hi), 0.5 * sum(COULOMB_RANGE_NM), np.ones(N_JOINTS))


def draws(rng: np.random.Generator, model_damping_nm_s_per_rad: float, n: int = MODEL_DRAWS) -> list[JointBelief]:
    """n beliefs drawn from the ranges of the module docstring."""
    lo, hi = _viscous_range(model_damping_nm_s_per_rad)
    return [JointBelief(float(rng.uniform(lo, hi)), float(rng.uniform(*COULOMB_RANGE_NM)),
                        1.0 + TORQUE_SCALE_STD * rng.standard_normal(N_JOINTS)) for _ in range(n)]


@dataclass(frozen=True)
class ComTorqueSamples:
    """One recording's torque about the CoM as a function of the joint belief: per sample the map G (N, 3, 12),
    the joint rows [M a + h] (N, 12), q̇ (N, 12), the reported τ (N, 12) and the wheels' reaction (N, 3)."""

    torque_map: np.ndarray
    joint_rows_nm: np.ndarray
    dq_rad_s: np.ndarray
    tau_reported_nm: np.ndarray
    wheel_reaction_nm: np.ndarray

    def torque_nm(self, belief: JointBelief) -> np.ndarray:
        """(N, 3) τ_c = G ([M a + h] + b q̇ + f_c sign(q̇) − s τ) + the wheels' reaction."""
        residual = (self.joint_rows_nm + belief.viscous_nm_s_per_rad * self.dq_rad_s
                    + belief.coulomb_nm * np.sign(self.dq_rad_s) - belief.torque_scale * self.tau_reported_nm)
        return np.einsum("nij,nj->ni", self.torque_map, residual) + self.wheel_reaction_nm
