"""Unit conversions used across layers (profiles state wheel speeds in RPM; the code works in rad/s)."""

import math

RAD_S_TO_RPM = 60.0 / (2.0 * math.pi)
RPM_TO_RAD_S = 2.0 * math.pi / 60.0
