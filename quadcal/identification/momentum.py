"""A joint's momentum balance over a window, the rows the actuator fit is built from.

Integrating the joint's equation of motion s τ − F_c sign q̇ − b q̇ = Σ_k M_jk q̈_k + c_j(q, q̇) over a window
[t_a, t_b] of length T (q̇ of one sign, M_jk constant over the window: a joint's row of the mass matrix does not
depend on its own angle, and the other joints are held) and dividing by T:

    s τ̄ − F_c sign v̄ − b v̄ = Σ_k M_jk (q̇_k(t_b) − q̇_k(t_a)) / T + c̄,    v̄ = (q_j(t_b) − q_j(t_a)) / T

with τ̄ the mean torque over the window and c̄ the mean of gravity and Coriolis. Only the end states need
velocities; whatever the motion does in between (a tracking transient that rings, which a quadratic fit of the
whole window would read as a wrong mean acceleration, odd in the direction and so aliased into b) enters
through the exact mean velocity v̄ and the end-point momentum difference.

The torque that moved the joint is a zero-order hold: each command τ_k, sent at t_k, acts for one control
period from t_k + delay on. Its mean over [t_a, t_b] is the difference of its running integral, which is
piecewise linear through (t_k + delay, Σ_{i<k} τ_i Δt).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EndState:
    """Positions (rad) and velocities (rad/s) of all joints at one instant (s), from a local fit."""

    t_s: float
    q_rad: np.ndarray
    dq_rad_s: np.ndarray


def local_state(t_s: np.ndarray, q_rad: np.ndarray, t_from_s: float, t_to_s: float) -> EndState:
    """q and q̇ at the midpoint of [t_from, t_to] from a least-squares parabola through the samples in it (q of
    shape (n,) or (n, joints)); three or more samples."""
    t = np.asarray(t_s, dtype=float)
    q = np.asarray(q_rad, dtype=float)
    sel = (t >= t_from_s) & (t <= t_to_s)
    if sel.sum() < 3:
        raise ValueError(f"local_state: {int(sel.sum())} samples in [{t_from_s:.4f}, {t_to_s:.4f}] s, need three")
    mid = 0.5 * (t_from_s + t_to_s)
    coef = np.polyfit(t[sel] - mid, q[sel], 2)
    return EndState(mid, coef[2], coef[1])


def held_mean(t_sent_s: np.ndarray, value: np.ndarray, period_s: float, delay_s: float,
              t_from_s: float, t_to_s: float) -> float:
    """Mean over [t_from, t_to] (t_from < t_to, inside the commands' span) of the zero-order hold of the module
    docstring: value[k] acting on [t_sent[k] + delay, t_sent[k] + delay + period)."""
    t = np.asarray(t_sent_s, dtype=float)
    v = np.asarray(value, dtype=float)
    if not t_from_s < t_to_s:
        raise ValueError(f"held_mean: empty window [{t_from_s}, {t_to_s}]")
    knots = np.concatenate((t, [t[-1] + period_s])) + delay_s
    running = np.concatenate(([0.0], np.cumsum(v * np.diff(knots))))
    if t_from_s < knots[0] or t_to_s > knots[-1]:
        raise ValueError(f"held_mean: window [{t_from_s:.4f}, {t_to_s:.4f}] s outside the commands' "
                         f"[{knots[0]:.4f}, {knots[-1]:.4f}] s")
    return float((np.interp(t_to_s, knots, running) - np.interp(t_from_s, knots, running)) / (t_to_s - t_from_s))
