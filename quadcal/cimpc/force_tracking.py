"""Force-tracking controller of the full robot for CI-MPC (thesis §3.5, eq. 3.32).

Per foot i, with J_i the leg Jacobian of the foot centre in the base frame (∂p_i,b/∂q_i), R the base
orientation (base → world) and everything else in the world frame:

    τ_i = J_iᵀ Rᵀ (K_p (p_i^d − p_i) + K_d (ṗ_i^d − ṗ_i) + F_i) + g_i(q)                      (3.32)

F_i = −u_i is the force the policy plans on the virtual foot mass (u_i, the leg's force on the body).
The leg pushes its foot with F_i; in stance the ground answers with u_i, which is the locomotion
controller's τ = −Jᵀ Rᵀ f for a ground force f = u_i on the foot (eq. 2.18): the two conventions agree.
Eq. 3.32 maps forces through massless legs; the last term (not in the thesis) gives the A1's legs what they
need themselves: g_i, the torques that hold the leg's links against gravity (belief model). Without it a leg's
weight (28 % of the robot's) bends the feet's forces sideways, which rolls the body when its CoM shifts. The
joint damping is left to the robot (quadcal.cimpc.observer says why it is not cancelled).
There is no stance or swing logic: every foot gets the same law.

Between policy ticks (every h) u and F are held and the position target moves along the plan's first
step: with the tick at t_k, the plan's next feet p(t_k + h) and ṗ^d = (p(t_k + h) − p(t_k)) / h,

    p^d(t) = p(t_k + h) − (t_k + h − t) ṗ^d    for t_k ≤ t ≤ t_k + h (then held at p(t_k + h)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.cimpc.model import N_FEET


@dataclass(frozen=True)
class FootTargets:
    """One policy tick's output for eq. 3.32 (world frame, (4, 3) each): the plan's feet at t_k + h,
    their velocity over the step and the planned force on each virtual foot mass; and the feet the plan loads
    over the step (4, bool; None: not said), which the observer's odometry trusts."""

    tick_time_s: float
    step_s: float
    position_m: np.ndarray
    velocity_m_s: np.ndarray
    force_n: np.ndarray
    loaded: np.ndarray | None = None

    def position_at(self, t_s: float) -> np.ndarray:
        """p^d(t): the linear path of the plan's first step, held at its end."""
        remaining_s = np.clip(self.tick_time_s + self.step_s - t_s, 0.0, self.step_s)
        return self.position_m - remaining_s * self.velocity_m_s


@dataclass(frozen=True)
class ForceTrackingGains:
    """K_p (N/m) and K_d (N·s/m) per world axis, the same for every foot."""

    kp_n_per_m: np.ndarray
    kd_n_s_per_m: np.ndarray


def foot_velocities_world(rot_base_to_world: np.ndarray, base_vel_world_m_s: np.ndarray,
                          omega_base_rad_s: np.ndarray, feet_base_m: np.ndarray,
                          feet_vel_base_m_s: np.ndarray) -> np.ndarray:
    """ṗ_i = v + R (ω_b × p_i,b + J_i q̇_i) (4, 3), with feet_vel_base = J_i q̇_i."""
    return base_vel_world_m_s + (np.cross(omega_base_rad_s, feet_base_m) + feet_vel_base_m_s) @ rot_base_to_world.T


def joint_torques(leg_jacobians_base: np.ndarray, rot_base_to_world: np.ndarray, foot_force_world_n: np.ndarray
                  ) -> np.ndarray:
    """τ (12) with τ_i = J_iᵀ Rᵀ f_i for a force f_i (4, 3, world) that leg i exerts on its foot."""
    forces_base = foot_force_world_n @ rot_base_to_world  # rows Rᵀ f_i
    return np.einsum("lji,lj->li", leg_jacobians_base, forces_base).reshape(3 * N_FEET)


def tracking_torques(targets: FootTargets, gains: ForceTrackingGains, t_s: float, leg_jacobians_base: np.ndarray,
                     rot_base_to_world: np.ndarray, feet_world_m: np.ndarray, feet_vel_world_m_s: np.ndarray,
                     leg_gravity_nm: np.ndarray) -> np.ndarray:
    """Eq. 3.32 for all four feet: τ (12) from the held targets, the measured feet (4, 3, world) and the
    legs' gravity torques g(q) (12)."""
    force_n = (gains.kp_n_per_m * (targets.position_at(t_s) - feet_world_m)
               + gains.kd_n_s_per_m * (targets.velocity_m_s - feet_vel_world_m_s) + targets.force_n)
    return joint_torques(leg_jacobians_base, rot_base_to_world, force_n) + leg_gravity_nm
