"""Reaction-wheel motors behind their drivers (ODrive, REALISM §5): current-loop lag, back-EMF limit, bearing
friction, and the wheel speed the host reads from the CAN feedback frames.

Per wheel, once per physics step of length dt, for command u and wheel speed ω:

    u'    = clip(u, −τ_max, τ_max)                         the driver's current limit
    x     ← x + a (u' − x),  a = 1 − exp(−b dt)            current loop: first-order lag of bandwidth b, x = 0 at
                                                           reset; exact for u' held over the step, so a unit
                                                           step gives x = 1 − exp(−b k dt) after k calls
    x     ← clip(x, −E(ω), E(ω)) where x·ω > 0,            back-EMF: E(ω) = τ_max clip(1 − |ω|/ω₀, 0, 1) limits
                                                           driving torque (x·ω > 0); braking and ω = 0 keep ±τ_max
    τ     = x − f tanh(ω/ω_ε)                              bearing friction f, opposing ω

The envelope limits the lag's state x, not only its output: x is the motor's actual torque, which cannot exceed
what the back-EMF leaves, and rises again at the loop's own rate when the limit lifts.

Friction near ω = 0: a sign(ω) Coulomb term flips between ±f every step once the wheel is near rest, since no step
can bring ω to exactly zero. tanh(ω/ω_ε) makes it a steep viscous term below ω_ε = 0.1 rad/s (about 1 rpm) instead.
With the explicit step ω ← ω + dt τ/I that decays monotonically while dt f/(I ω_ε) < 1, i.e. for f < 0.38 N·m with
the a1_rw wheels (I ≥ 1.89e-3 kg·m², FACTS §2) and its 0.5 ms step; the default f = 0.005 N·m is 75 times below.
Limiting f to what would stop the wheel within the step would need I, which this model is not given.

None for b or ω₀ (config) switches the lag or the envelope off; with both None and f = 0, τ = clip(u, ±τ_max)
exactly.
"""

from __future__ import annotations

import math

import numpy as np

from quadcal.jit import njit
from quadcal.robot_model.config import WheelMotorConfig

FRICTION_SMOOTHING_RAD_S = 0.1  # ω_ε above
# A frame time within this fraction of a period counts as on it: t is a sum of physics steps, so 3 × 0.01 s can
# arrive as 0.029999999999999995.
_FRAME_TOLERANCE = 1e-9


@njit
def _torque(tau_cmd_nm: np.ndarray, omega_rad_s: np.ndarray, torque_max_nm: np.ndarray, lag_nm: np.ndarray,
            lag_gain: float, no_load_speed_rad_s: float, friction_nm: float, friction_smoothing_rad_s: float
            ) -> np.ndarray:
    """Net wheel torques (n,); steps lag_nm in place. lag_gain a (< 0: no lag), no_load_speed ω₀ (< 0: none)."""
    n = tau_cmd_nm.shape[0]
    out = np.empty(n)
    for i in range(n):
        limit = torque_max_nm[i]
        u = tau_cmd_nm[i]
        if u > limit:
            u = limit
        elif u < -limit:
            u = -limit
        x = u if lag_gain < 0.0 else lag_nm[i] + lag_gain * (u - lag_nm[i])
        w = omega_rad_s[i]
        if no_load_speed_rad_s >= 0.0 and x * w > 0.0:
            envelope = limit * min(max(1.0 - abs(w) / no_load_speed_rad_s, 0.0), 1.0)
            if abs(x) > envelope:
                x = math.copysign(envelope, x)
        lag_nm[i] = x
        if friction_nm != 0.0:
            x = x - friction_nm * math.tanh(w / friction_smoothing_rad_s)
        out[i] = x
    return out


class WheelMotorModel:
    """n wheel motors (roll wheel, pitch wheel order), driven once per physics step."""

    def __init__(self, cfg: WheelMotorConfig, torque_max_nm: np.ndarray) -> None:
        """torque_max_nm: each driver's torque limit τ_max (n,), the profile's wheel torque limits."""
        self._torque_max_nm = np.array(torque_max_nm, dtype=np.float64)
        if self._torque_max_nm.ndim != 1:
            raise ValueError(f"torque_max_nm: expected shape (n,), got {self._torque_max_nm.shape}")
        self._bandwidth_rad_s = cfg.current_bandwidth_rad_s
        self._no_load_speed_rad_s = -1.0 if cfg.no_load_speed_rad_s is None else float(cfg.no_load_speed_rad_s)
        self._friction_nm = float(cfg.bearing_friction_nm)
        self._feedback_period_s = float(cfg.feedback_period_s)
        self._lag_nm = np.zeros(self._torque_max_nm.shape[0])
        self._frame = -1  # index of the feedback frame held; -1: none yet
        self._held_rad_s = np.zeros(self._torque_max_nm.shape[0])

    def reset(self) -> None:
        """Motors at zero torque, no feedback frame received (the start of a run)."""
        self._lag_nm[:] = 0.0
        self._frame = -1

    def torque_nm(self, tau_cmd_nm: np.ndarray, omega_rad_s: np.ndarray, dt_s: float) -> np.ndarray:
        """Net torque on each wheel (n,) over this physics step of dt_s, for the commanded torques (n,) in force
        and the wheel speeds ω (n,) in rad/s relative to the trunk at its start; a new array each call."""
        lag_gain = -1.0 if self._bandwidth_rad_s is None else -math.expm1(-self._bandwidth_rad_s * dt_s)
        return _torque(tau_cmd_nm, omega_rad_s, self._torque_max_nm, self._lag_nm, lag_gain,
                       self._no_load_speed_rad_s, self._friction_nm, FRICTION_SMOOTHING_RAD_S)

    def feedback_rad_s(self, omega_rad_s: np.ndarray, t_s: float) -> np.ndarray:
        """The wheel speeds (n,) the host holds at time t_s: ω as sampled by the first call at or after each
        multiple k·T of the feedback period T, held until the next; live (a copy of ω) when T = 0. A new array
        each call."""
        if self._feedback_period_s == 0.0:
            return np.array(omega_rad_s, dtype=np.float64)
        frame = math.floor(t_s / self._feedback_period_s + _FRAME_TOLERANCE)
        if frame != self._frame:
            self._frame = frame
            self._held_rad_s[:] = omega_rad_s
        return self._held_rad_s.copy()
