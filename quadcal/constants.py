"""Physical constants, defined once: every model, controller and scene of quadcal uses these values."""

from __future__ import annotations

GRAVITY_M_S2 = 9.81  # magnitude of gravity; MuJoCo's default `gravity="0 0 -9.81"` in models/ matches it
