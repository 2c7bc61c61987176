"""Small statistics shared by experiments' metrics."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from quadcal.units import RAD_S_TO_RPM


def timing_stats(samples_ms: Sequence[float]) -> dict[str, float] | None:
    """{median, p99, max} of a list of durations in ms; None when empty."""
    if len(samples_ms) == 0:
        return None
    a = np.asarray(samples_ms, dtype=float)
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}


SATURATED_FRACTION = 0.99  # a wheel torque at 99 % of its limit counts as saturated


def wheel_speed_max_rpm(speeds_rad_s: np.ndarray | Sequence[np.ndarray]) -> float:
    """Largest |wheel speed| over the rows (ticks × wheels), in RPM; 0 when empty."""
    a = np.abs(np.asarray(speeds_rad_s, dtype=float))
    return float(a.max() * RAD_S_TO_RPM) if a.size else 0.0


def wheel_torque_saturation_frac(torques_nm: np.ndarray | Sequence[np.ndarray], torque_max_nm: np.ndarray) -> float:
    """Fraction of ticks (rows) in which any wheel's torque is at its limit; 0 when empty."""
    if len(torques_nm) == 0:
        return 0.0
    a = np.abs(np.asarray(torques_nm, dtype=float))
    return float(np.mean(np.any(a >= SATURATED_FRACTION * np.asarray(torque_max_nm), axis=1)))
