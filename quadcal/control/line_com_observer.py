"""Lateral CoM error on a line support, observed from the angular momentum about the line.

With all stance feet on the line y = y_l, z = z_l (world x direction; z_l at the feet's contact points, a foot
radius below their centres), the robot's angular momentum about the line (SRB, small roll and pitch, h = z − z_l
the CoM height above the line)

    L = ρ_x + I_xx ω_x − m h v_y

changes only through gravity and the moments of the contact forces:

    L̇ = −m g (y + b − y_l) + Σ_stance (y_i − y_l) f_z,i,

y the CoM of the controller's model (before the b̂ correction) and b = true − model: a constant lateral CoM
error of the model (world y ≈ base y on a beam along x). Lateral contact forces act on the line and have no
moment about it. The observer integrates the model with a correction on e = L − L̂,

    L̂̇ = τ_known − m g b̂ + l₁ e,   b̂̇ = −l₂ e / (m g),   l₁ = 2ω₀, l₂ = ω₀²,

whose error dynamics s² + l₁ s + l₂ are critically damped at ω₀.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.constants import GRAVITY_M_S2



@dataclass(frozen=True)
class LineSupportState:
    """One tick's inputs (world frame): the model's CoM (without the b̂ correction) and the best CoM velocity, roll
    rate, roll-wheel momentum, stance feet (centres) and their planned normal forces."""

    model_com_world_m: np.ndarray
    com_vel_world_m_s: np.ndarray
    ang_vel_world_rad_s: np.ndarray
    roll_momentum_nms: float
    stance_feet_world_m: np.ndarray  # (k, 3)
    stance_fz_n: np.ndarray  # (k,)


class LineComObserver:
    """b̂ (m): how far the true CoM lies to +y of the model's."""

    def __init__(self, mass_kg: float, inertia_xx_kgm2: float, line_y_world_m: float, foot_radius_m: float,
                 bandwidth_rad_s: float):
        self.mass_kg = mass_kg
        self.foot_radius_m = foot_radius_m
        self.inertia_xx_kgm2 = inertia_xx_kgm2
        self.line_y_world_m = line_y_world_m
        self.l1, self.l2 = 2.0 * bandwidth_rad_s, bandwidth_rad_s ** 2
        self.bias_y_m = 0.0
        self._momentum_hat: float | None = None

    def momentum_about_line_nms(self, s: LineSupportState, line_z_m: float) -> float:
        """L = ρ_x + I_xx ω_x − m h v_y."""
        h = float(s.model_com_world_m[2]) - line_z_m
        return s.roll_momentum_nms + self.inertia_xx_kgm2 * float(s.ang_vel_world_rad_s[0]) \
            - self.mass_kg * h * float(s.com_vel_world_m_s[1])

    def known_torque_nm(self, s: LineSupportState) -> float:
        """−m g (y − y_l) + Σ (y_i − y_l) f_z,i: gravity on the model's CoM and the contact moments."""
        weight = self.mass_kg * GRAVITY_M_S2
        lateral = s.stance_feet_world_m[:, 1] - self.line_y_world_m
        return -weight * (float(s.model_com_world_m[1]) - self.line_y_world_m) + float(lateral @ s.stance_fz_n)

    def update(self, s: LineSupportState, dt_s: float) -> float:
        """One observer step; returns b̂. The first call only initialises L̂ = L."""
        if not len(s.stance_feet_world_m):  # no support: nothing to observe this tick
            return self.bias_y_m
        line_z = float(s.stance_feet_world_m[:, 2].mean()) - self.foot_radius_m
        momentum = self.momentum_about_line_nms(s, line_z)
        if self._momentum_hat is None:
            self._momentum_hat = momentum
            return self.bias_y_m
        weight = self.mass_kg * GRAVITY_M_S2
        err = momentum - self._momentum_hat
        self._momentum_hat += dt_s * (self.known_torque_nm(s) - weight * self.bias_y_m + self.l1 * err)
        self.bias_y_m -= dt_s * self.l2 * err / weight
        return self.bias_y_m
