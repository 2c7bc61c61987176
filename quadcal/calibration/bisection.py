"""The search interval of thesis Algorithm 1 (FindSupportVector), free of any robot.

The support line is offset by x_m = (x_l + x_u)/2 along the body x axis (lines 2–4); a tilt toward +n (the CoM
lies on the +n side of the line) raises x_l to x_m, otherwise x_u drops to x_m (lines 13–17); the search ends
when x_u − x_l ≤ tolerance (line 1). Each probe halves the interval, so a search of width W takes exactly
⌈log₂(W / tolerance)⌉ probes whichever way the robot tips; the comparison allows a relative 1e-9 so that the
rounding of the midpoints (≈1e-16 m per probe) cannot add a probe when W / tolerance is a power of two.
"""

from __future__ import annotations

from dataclasses import dataclass

ROUNDING_SLACK = 1e-9  # relative to the tolerance: far above the midpoints' rounding, far below a micrometre


@dataclass
class Bisection:
    lower_m: float
    upper_m: float
    tolerance_m: float

    def __post_init__(self) -> None:
        if not self.upper_m > self.lower_m:
            raise ValueError("bisection needs upper > lower")
        self.initial_m = (self.lower_m, self.upper_m)

    @property
    def done(self) -> bool:
        return self.upper_m - self.lower_m <= self.tolerance_m * (1.0 + ROUNDING_SLACK)

    @property
    def midpoint_m(self) -> float:
        return 0.5 * (self.lower_m + self.upper_m)

    def update(self, com_on_positive_side: bool) -> None:
        """Narrow the interval after probing at the midpoint."""
        x_m = self.midpoint_m
        if com_on_positive_side:
            self.lower_m = x_m
        else:
            self.upper_m = x_m
