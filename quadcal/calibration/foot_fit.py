"""Offset and scale of each raw foot sensor from still stances on four and on three feet (calibrate-feet).

Each stance s gives, averaged over a still window, the raw readings r_s (4,), the feet's horizontal positions
X_s (4, 2) and the model's CoM c_s (2,), both in the heading frame (quadcal.calibration.probe), and the set L_s of
feet on the ground. The sensor is r = o + k F (F the normal force, N). The robot's weight W is known; its CoM is
the model's plus an unknown constant horizontal offset δ.

1. **Offsets.** A lifted foot carries no load: o_i is its reading in the stances where it is in the air.
2. **Scales and δ, linear least squares.** At rest the feet carry the weight about the CoM:
       Σ_{j∈L_s} u_j (r_sj − o_j) = W,   Σ_{j∈L_s} u_j (r_sj − o_j) X_sj − W δ = W c_s,
   linear in (u_1…u_4, δ_x, δ_y) with u = 1/k; every stance (four feet or three) gives three rows, the moment
   rows divided by MOMENT_LENGTH_M so that they weigh like the force row.
3. **Loads and the line per foot.** On three feet the statics fix each load: [1; X_x; X_y] F = W [1; c + δ]
   (the 3×3 system of the support triangle). Per foot, the line r = o + k F goes through the unloaded reading o
   (step 1, measured directly) and fits the n loaded points (F_sj, r_sj) of the three-foot stances by least
   squares: k = Σ F (r − o) / Σ F². Its residuals are the linearity check (largest |residual| as a share of the
   reading at the largest load) and its noise, s² = RSS / (n − 1) (the scatter of one reading: sensor noise and
   drift, and the loads' error, e.g. the moment a foot pad's rolling friction holds): the 95 % intervals are
   k ± t₀.₉₇₅(n − 1) · s / √Σ F² and o ± t₀.₉₇₅(n − 1) · s / √(unloaded readings).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from quadcal.errors import SolverFailed

N_FEET = 4
MOMENT_LENGTH_M = 0.15  # ≈ half the A1's stance: moment rows (N·m) scaled to weigh like the force row (N)


@dataclass(frozen=True)
class StanceReading:
    """One still stance: mean raw readings (4,), feet (4, 2) and model CoM (2,) horizontal in the heading frame
    (m), and which feet stand on the ground (4 bools)."""

    raw: np.ndarray
    feet_xy_m: np.ndarray
    com_model_xy_m: np.ndarray
    on_ground: np.ndarray


@dataclass(frozen=True)
class FootFit:
    """Per foot (FR, FL, RR, RL): the line r = offset + scale · F and what the run says about it."""

    offset_raw: np.ndarray
    scale_raw_per_n: np.ndarray
    scale_interval95: np.ndarray     # (4, 2) low, high
    offset_interval95_raw: np.ndarray  # (4, 2)
    residual_std_raw: np.ndarray
    linearity: np.ndarray            # largest |residual| / (scale · largest load)
    max_load_n: np.ndarray           # the largest load each foot was calibrated at
    com_offset_xy_m: np.ndarray      # δ of step 2
    points: tuple[tuple[np.ndarray, np.ndarray], ...]  # per foot (loads N, readings raw)

    def forces_n(self, raw: np.ndarray) -> np.ndarray:
        """F = (raw − offset) / scale, per foot."""
        return (np.asarray(raw, dtype=float) - self.offset_raw) / self.scale_raw_per_n


def three_foot_loads_n(reading: StanceReading, com_xy_m: np.ndarray, weight_n: float) -> np.ndarray:
    """(4,) loads of a three-foot stance from its statics (0 on the lifted foot); SolverFailed if the CoM lies
    outside the support triangle (a negative load: the stance could not have stood still)."""
    idx = np.flatnonzero(reading.on_ground)
    if idx.size != 3:
        raise ValueError(f"three_foot_loads_n: expected 3 feet on the ground, got {idx.size}")
    a = np.vstack([np.ones(3), reading.feet_xy_m[idx, 0], reading.feet_xy_m[idx, 1]])
    loads = np.zeros(N_FEET)
    loads[idx] = np.linalg.solve(a, weight_n * np.array([1.0, com_xy_m[0], com_xy_m[1]]))
    if loads.min() < 0.0:
        raise SolverFailed("a three-foot stance's statics give a negative load: its CoM is outside the support "
                           "triangle (shift the body further, --shift-mm)")
    return loads


def fit_feet(readings: list[StanceReading], weight_n: float) -> FootFit:
    """The module docstring's steps 1–3; SolverFailed when a foot was never lifted or its points cannot fix a
    line."""
    on = np.array([r.on_ground for r in readings], dtype=bool)
    raw = np.array([r.raw for r in readings], dtype=float)
    offsets = np.empty(N_FEET)
    for i in range(N_FEET):
        lifted = ~on[:, i]
        if not lifted.any():
            raise SolverFailed(f"foot {i} was never lifted: no reading of its unloaded sensor")
        offsets[i] = raw[lifted, i].mean()

    rows, rhs = [], []
    for r, on_s in zip(readings, on):
        net = np.where(on_s, r.raw - offsets, 0.0)
        rows.append(np.concatenate([net, [0.0, 0.0]]))
        rhs.append(weight_n)
        for axis in range(2):
            rows.append(np.concatenate([net * r.feet_xy_m[:, axis], -weight_n * np.eye(2)[axis]]) / MOMENT_LENGTH_M)
            rhs.append(weight_n * r.com_model_xy_m[axis] / MOMENT_LENGTH_M)
    theta, *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)
    delta = theta[4:6]

    loads_f: list[list[float]] = [[] for _ in range(N_FEET)]
    reads_f: list[list[float]] = [[] for _ in range(N_FEET)]
    for r, on_s in zip(readings, on):
        if on_s.sum() == 3:
            loads = three_foot_loads_n(r, r.com_model_xy_m + delta, weight_n)
            for i in range(N_FEET):
                loads_f[i].append(float(loads[i]))
                reads_f[i].append(float(r.raw[i]))
    return _lines(loads_f, reads_f, delta)


def _lines(loads_f: list[list[float]], reads_f: list[list[float]], delta: np.ndarray) -> FootFit:
    """Per foot: the offset is the mean unloaded reading, the scale the least-squares line through it and the
    loaded points, with the 95 % intervals of step 3."""
    offset, scale, s_int, o_int, res_std, lin, f_max, points = ([] for _ in range(8))
    for i in range(N_FEET):
        f, r = np.array(loads_f[i]), np.array(reads_f[i])
        zero, loaded = f == 0.0, f > 0.0
        n = int(loaded.sum())
        if n < 2:
            raise SolverFailed(f"foot {i}: {n} loaded stance(s) cannot fix its scale and check it (two at least)")
        o = float(r[zero].mean())
        k = float(f[loaded] @ (r[loaded] - o) / (f[loaded] @ f[loaded]))
        resid = r[loaded] - o - k * f[loaded]
        s = float(np.sqrt(resid @ resid / (n - 1)))
        t = float(stats.t.ppf(0.975, n - 1))
        half_k = t * s / np.sqrt(f[loaded] @ f[loaded])
        half_o = t * s / np.sqrt(zero.sum())
        offset.append(o)
        scale.append(k)
        o_int.append((o - half_o, o + half_o))
        s_int.append((k - half_k, k + half_k))
        res_std.append(s)
        lin.append(float(np.abs(resid).max() / (k * f.max())))
        f_max.append(float(f.max()))
        points.append((f, r))
    return FootFit(np.array(offset), np.array(scale), np.array(s_int), np.array(o_int), np.array(res_std),
                   np.array(lin), np.array(f_max), delta.copy(), tuple(points))
