"""The walking experiments' timeline: stand, then the gait, then the commanded speed ramped in.

Standing lasts `stand_s` (the hardware soft start's SOFT_START_S by default: MPC on four feet, the same on every
backend, so the gait starts on full gains everywhere); the gait starts at stand_s; the speed command is the
target times the ramp r(t) = clip((t − stand_s) / ramp_s, 0, 1). Times are run times (s from the first tick).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.safety import SOFT_START_S


@dataclass(frozen=True)
class Timeline:
    stand_s: float = SOFT_START_S
    ramp_s: float = 1.0

    def gait_started(self, t_s: float) -> bool:
        return t_s >= self.stand_s

    def ramp(self, t_s: float) -> float:
        """r(t): 0 while standing, rising to 1 over ramp_s."""
        return min(max((t_s - self.stand_s) / self.ramp_s, 0.0), 1.0)

    def walking(self, t_s: np.ndarray) -> np.ndarray:
        """Mask of the samples from the gait's start on."""
        return t_s >= self.stand_s

    def ramped(self, t_s: np.ndarray) -> np.ndarray:
        """Mask of the samples at full commanded speed."""
        return t_s >= self.stand_s + self.ramp_s

    @property
    def walk_start_s(self) -> float:
        """When the speed reaches its target."""
        return self.stand_s + self.ramp_s
