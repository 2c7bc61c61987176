"""Holding reaction wheels still when they are not in use: tau = −k ω (a light speed damper)."""

from __future__ import annotations

import numpy as np

WHEEL_HOLD_GAIN_NM_S = 0.05


def wheel_hold_torque_nm(wheel_speed_rad_s: np.ndarray) -> np.ndarray:
    """Torque on each wheel that brakes it toward rest."""
    return -WHEEL_HOLD_GAIN_NM_S * wheel_speed_rad_s
