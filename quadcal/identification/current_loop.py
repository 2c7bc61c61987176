"""The current loop's bandwidth of a torque-controlled motor from torque steps seen in its speed readings.

A torque change Δu sent at t_i reaches the motor a latency L later (command and reading links together: only
their sum shows in the readings) and the motor's torque follows it as a first-order lag of bandwidth b. Relative
to the trend before the change, the speed then moves by A·G(t − t_i − L), A = s Δu / I:

    ω(t) = c₀ + c₁ (t − t_i) + A G(t − t_i − L; b),   G = 0 before the change reaches the motor,

G the integral of the lag's unit step response. Continuous: G(x) = x − (1 − e^{−bx})/b. Advanced once per update
period h and held over it (a simulator's physics step, a driver's control period; the first period after the
change already has 1 − a, a = e^{−bh}):

    G_h(x) = h (k − a (1 − a^k)/(1 − a)) + (x − k h)(1 − a^{k+1}),   k = ⌊x/h⌋.

Long after the change G is the line x − 1/b: one step fixes only L + 1/b. The curvature over the first few 1/b
separates L from b, and readings T apart (CAN feedback frames, T ≥ 1/b) see it only when the changes fall at
every phase of the reading grid (equivalent-time sampling): events at different offsets share L and b. The fit:
least squares over every event's window in (L, ln b), each event's c₀, c₁, A solved linearly inside (variable
projection), from the starting latency of a grid with the smallest residual; the 95 % intervals are t intervals on
the delete-one jackknife over the events (n − 2 degrees of freedom).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from quadcal.identification.estimate import Estimate, t_estimate

MIN_EVENTS = 4           # the jackknife needs events left over at every phase
START_LATENCIES_S = tuple(0.25e-3 * k for k in range(21))  # 0 to 5 ms: where the search for L starts
START_BANDWIDTH_RAD_S = 1000.0


@dataclass(frozen=True)
class StepEvent:
    """One torque change: when it was sent, and the speed readings (new frames only) around it, times on the
    same clock."""

    t_sent_s: float
    t_read_s: np.ndarray
    omega_rad_s: np.ndarray


@dataclass(frozen=True)
class CurrentLoopFit:
    bandwidth_rad_s: Estimate
    latency_s: Estimate   # command to reading
    residual_rms_rad_s: float


def lag_integral(x_s: np.ndarray, bandwidth_rad_s: float, hold_s: float) -> np.ndarray:
    """G (continuous, hold_s = 0) or G_h of the module docstring at x_s (0 where x_s ≤ 0)."""
    x = np.maximum(np.asarray(x_s, dtype=float), 0.0)
    b = bandwidth_rad_s
    if hold_s == 0.0:
        return x + np.expm1(-b * x) / b
    k = np.floor(x / hold_s)
    a = math.exp(-b * hold_s)
    return hold_s * (k - a * (1.0 - a ** k) / (1.0 - a)) + (x - k * hold_s) * (1.0 - a ** (k + 1.0))


@dataclass(frozen=True)
class _Stacked:
    """Every event's readings in one array: time since the change was sent, speed, and the event's index."""

    dt_s: np.ndarray
    omega_rad_s: np.ndarray
    event: np.ndarray
    n_events: int

    @staticmethod
    def of(events: list[StepEvent]) -> "_Stacked":
        return _Stacked(np.concatenate([e.t_read_s - e.t_sent_s for e in events]),
                        np.concatenate([e.omega_rad_s for e in events]),
                        np.concatenate([np.full(e.t_read_s.size, i) for i, e in enumerate(events)]), len(events))

    def residuals(self, latency_s: float, bandwidth_rad_s: float, hold_s: float) -> np.ndarray:
        """Each event's least-squares fit of c₀ + c₁ dt + A G(dt − L) less its readings (normal equations, one
        3 × 3 system per event)."""
        design = np.column_stack((np.ones_like(self.dt_s), self.dt_s,
                                  lag_integral(self.dt_s - latency_s, bandwidth_rad_s, hold_s)))
        gram = np.zeros((self.n_events, 3, 3))
        moment = np.zeros((self.n_events, 3))
        np.add.at(gram, self.event, design[:, :, None] * design[:, None, :])
        np.add.at(moment, self.event, design * self.omega_rad_s[:, None])
        coef = np.linalg.solve(gram, moment[:, :, None])[:, :, 0]
        return np.einsum("ij,ij->i", design, coef[self.event]) - self.omega_rad_s


def _fit(data: _Stacked, hold_s: float, starts: tuple[tuple[float, float], ...]) -> tuple[float, float, float]:
    """(L, b, cost) of the least-squares fit from the (L, b) start with the smallest residual."""
    start = min(starts, key=lambda p: float(np.sum(data.residuals(p[0], p[1], hold_s) ** 2)))
    r = least_squares(lambda p: data.residuals(p[0], math.exp(p[1]), hold_s), [start[0], math.log(start[1])],
                      x_scale=[1e-3, 1.0])
    return float(r.x[0]), float(math.exp(r.x[1])), float(r.cost)


def fit_current_loop(events: list[StepEvent], hold_s: float) -> CurrentLoopFit:
    """b and L of the module docstring from MIN_EVENTS or more events (each with at least four readings), the lag
    advanced every hold_s (0: continuously)."""
    if len(events) < MIN_EVENTS:
        raise ValueError(f"fit_current_loop: {len(events)} torque steps; needs {MIN_EVENTS} or more")
    if any(e.t_read_s.size < 4 for e in events):
        raise ValueError("fit_current_loop: a torque step has fewer than four readings around it")
    latency_s, bandwidth, cost = _fit(_Stacked.of(events), hold_s,
                                      tuple((s, START_BANDWIDTH_RAD_S) for s in START_LATENCIES_S))
    n = len(events)
    loo = np.array([_fit(_Stacked.of(events[:i] + events[i + 1:]), hold_s, ((latency_s, bandwidth),))[:2]
                    for i in range(n)])
    dev = loo - loo.mean(axis=0)
    se = np.sqrt((n - 1) / n * (dev ** 2).sum(axis=0))
    samples = sum(e.t_read_s.size for e in events)
    return CurrentLoopFit(t_estimate(bandwidth, float(se[1]), n - 2), t_estimate(latency_s, float(se[0]), n - 2),
                          math.sqrt(2.0 * cost / samples))
