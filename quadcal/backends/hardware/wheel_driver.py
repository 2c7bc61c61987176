"""The small interface every reaction-wheel motor driver offers the hardware backend."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class WheelFeedback:
    """Wheel speeds (n,) in rad/s, the age of the oldest of them (inf before any arrived), and one line per
    fault the drivers report (empty when all is well)."""

    speed_rad_s: np.ndarray
    age_s: float
    errors: tuple[str, ...]


@runtime_checkable
class WheelDriver(Protocol):
    """Torque-controlled wheel motors on one CAN bus, in wheel order (roll, pitch). The driver owns the bus."""

    def enable(self) -> None:
        """Put the motors into torque control with zero torque."""
        ...

    def set_torque(self, tau_nm: np.ndarray) -> None:
        """Command the motor torques (n,), in N·m."""
        ...

    def poll(self) -> WheelFeedback:
        """Read every frame received so far, without waiting."""
        ...

    def safe_stop(self) -> None:
        """Zero torque, then idle / leave motor mode; tries every motor before raising."""
        ...

    def close(self) -> None:
        """Shut the bus down."""
        ...
