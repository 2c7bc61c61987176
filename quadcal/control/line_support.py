"""Footholds and CoM reference on a line support (a beam along world x, its centre line y = y_line).

Across the line, footholds step within a band about it (`line_foothold_y`). Along it, the two feet of one end
(FR/FL at the front, RR/RL at the rear) are staggered: the right foot leads, ahead of the left one along the
heading. `keep_feet_apart` keeps every swing foot's target at least `min_gap_m` from its end partner along
the heading: a leading foot's target at least that far ahead of where the partner is (its stance position, or
its target when it swings too), a trailing foot's at least that far behind. A swing path moves monotonically
along the heading from its lift-off point to its target (quadcal.control.swing.swing_reference), and the
partner stands still meanwhile, so when both ends of a swing keep the gap the whole swing does: the feet of
one end are never closer than the gap, in the plane or in space.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LEAD_TRAIL_PAIRS = ((0, 1), (2, 3))  # (leading, trailing) legs of each end: (FR, FL) and (RR, RL)


@dataclass(frozen=True)
class LineSupport:
    """A line support y = y_line (world): footholds within ±half_width_m of it, stepping aside by
    k_momentum_m_per_nms per unit roll-wheel momentum, the feet of one end kept min_gap_m apart along the
    heading (0: not kept apart)."""

    y_world_m: float
    half_width_m: float = 0.0
    k_momentum_m_per_nms: float = 0.0
    min_gap_m: float = 0.0


def line_com_reference_y(line_y_m: float, com_height_m: float, k_phi_rad_per_nms: float, rho_x_nms: float) -> float:
    """CoM reference across a line support: y = y_line − h sin(K_φ ρ_x).

    The eq. 2.19 roll offset K_φ ρ_x tilts the body about the line, which moves the CoM sideways by
    −h sin(K_φ ρ_x) (h: CoM height above the feet); the CoM reference moves with it so the two agree.
    """
    return line_y_m - com_height_m * float(np.sin(k_phi_rad_per_nms * rho_x_nms))


def line_foothold_y(foothold_y_m: np.ndarray, hip_y_m: np.ndarray, line_y_m: float, half_width_m: float,
                    k_momentum_m_per_nms: float, rho_x_nms: float) -> np.ndarray:
    """Footholds on a line support: y = y_line + clip(p_d,y − p_hip,y − K_ρ ρ_x, ±half_width).

    p_d − p_hip is the velocity step of eq. 2.20, taken from the line instead of the hip, so footholds sit on
    the line at rest (0 half-width: always). −K_ρ ρ_x moves the support line to the side where gravity on the
    CoM unloads the roll wheel (L̇ = −m g (y_CoM − y_support) about the line), without first having to roll
    the body the other way.
    """
    step = foothold_y_m - hip_y_m - k_momentum_m_per_nms * rho_x_nms
    return line_y_m + np.clip(step, -half_width_m, half_width_m)


def keep_feet_apart(targets_world_m: np.ndarray, feet_world_m: np.ndarray, stance: np.ndarray,
                    heading_world: np.ndarray, min_gap_m: float) -> np.ndarray:
    """Swing targets (4, 3) moved along the heading (a horizontal unit vector) so that each end's leading foot
    is at least min_gap_m ahead of its trailing foot: s_lead ≥ s_trail + gap, s = heading · p, where a stance
    foot counts where it is and a swing foot where it is going (the leading foot is placed first). Stance
    rows are returned unchanged."""
    out = targets_world_m.copy()
    at = np.where(stance[:, None], feet_world_m, out)  # where each foot is, or is going
    for lead, trail in LEAD_TRAIL_PAIRS:
        if not stance[lead]:
            short = float(heading_world @ (at[trail] - at[lead])) + min_gap_m
            if short > 0.0:
                out[lead] += short * heading_world
                at[lead] = out[lead]
        if not stance[trail]:
            short = float(heading_world @ (at[trail] - at[lead])) + min_gap_m
            if short > 0.0:
                out[trail] -= short * heading_world
    return out
