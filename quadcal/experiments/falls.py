"""Fall detection for the walking experiments, with the profile's thresholds (`falls` section).

A run has fallen at the first sample with the trunk's height h < falls.height_min_m or max(|roll|, |pitch|) >
falls.attitude_max_rad, or, where a simulator reports it, with a body other than a foot touching the world.
Experiments keep two detectors: one on the robot's own estimate, which may end the run (as it would on the
robot), and one on ground truth where there is one, which grades it in the metrics.
"""

from __future__ import annotations

from quadcal.profile import FallThresholds


class FallDetector:
    """The first fall in a stream of samples (see the module notes)."""

    def __init__(self, thresholds: FallThresholds) -> None:
        self.thresholds = thresholds
        self.fell_at_s: float | None = None
        self.reason = ""

    @property
    def fell(self) -> bool:
        return self.fell_at_s is not None

    def update(self, t_s: float, height_m: float, roll_rad: float, pitch_rad: float,
               non_foot_contact: bool = False) -> str | None:
        """Take one sample; returns the reason on the sample that is the first fall, else None."""
        if self.fell_at_s is not None:
            return None
        th = self.thresholds
        if height_m < th.height_min_m or max(abs(roll_rad), abs(pitch_rad)) > th.attitude_max_rad:
            self.reason = f"height {height_m:.3f} m, roll {roll_rad:.2f}, pitch {pitch_rad:.2f} rad"
        elif non_foot_contact:
            self.reason = "a body other than a foot touched the world"
        else:
            return None
        self.fell_at_s = t_s
        return self.reason
