"""Benchmark the convex MPC tick (build + solve) on a trotting state sequence; prints JSON.

Runs the in-place, warm-started `ConvexMpc` with and without reaction wheels, and side by side a naive
version that rebuilds the sparse QP with scipy and sets OSQP up from scratch every tick. A tick is one
whole `solve()` call; build and solve are its two timed parts. The fast version runs `--passes` times and
the pass with the lowest median is reported (other processes share this machine), with every pass's median.

The sequence is synthetic by default (trot with a 0.3 s period, small attitude oscillations, feet moving);
`--states FILE.npz` replays a recorded one: one array per `MpcInput` field with a leading tick axis.
"""

import argparse
import json
import os
import time
from dataclasses import fields

import numpy as np
import osqp
import scipy.sparse as sp

from quadcal.control import srb_model as srb
from quadcal.control.convex_mpc import ConvexMpc, MpcConfig, MpcInput, WheelModel

GAIT_PERIOD_S = 0.3
HIPS_REL_COM_BASE_M = np.array([[0.18, -0.13], [0.18, 0.13], [-0.18, -0.13], [-0.18, 0.13]])  # FR FL RR RL
STANCE_GROUP = np.array([0, 1, 1, 0])  # trot: FR+RL, then FL+RR


def a1_config(with_wheels: bool, horizon: int = 20, dt_s: float = 0.025) -> MpcConfig:
    """A1 with the reaction-wheel backpack (FACTS §1–2; thesis Table 4.1 inertia); wheels optional."""
    q_base = [10.0, 10.0, 2.0, 1.0, 1.0, 50.0, 0.2, 0.2, 0.5, 2.0, 2.0, 1.0]
    wheel = WheelModel(
        axes_in_base=np.eye(3)[:2],
        torque_max_nm=5.0,
        momentum_max_nms=np.array([1.89e-3, 5.28e-3]) * 398.0,
    )
    return MpcConfig(
        horizon=horizon,
        dt_s=dt_s,
        mass_kg=18.3,
        inertia_base_kgm2=np.diag([0.116, 0.349, 0.399]),
        q_weights=np.array(q_base + ([0.5, 0.5] if with_wheels else [])),
        r_force=1e-5,
        r_wheel_torque=1e-3,
        wheel=wheel if with_wheels else None,
        k_phi_rad_per_nms=0.05 if with_wheels else 0.0,
    )


def _stance(t_s: np.ndarray) -> np.ndarray:
    """(…, 4) bool trot contact at times t."""
    group = (np.asarray(t_s)[..., None] % GAIT_PERIOD_S) >= GAIT_PERIOD_S / 2
    return group == STANCE_GROUP.astype(bool)


def synthetic_trot(n_ticks: int, tick_s: float, horizon: int, dt_s: float, n_wheels: int) -> dict[str, np.ndarray]:
    """A trotting-like sequence of MPC inputs (one array per MpcInput field, leading tick axis)."""
    t = np.arange(n_ticks) * tick_s
    w = 2 * np.pi / GAIT_PERIOD_S
    speed, yaw_rate, height = 0.3, 0.2, 0.28
    rpy = np.stack([0.03 * np.sin(w * t), 0.02 * np.sin(w * t + 1.0), yaw_rate * t], axis=1)
    ang_vel = np.stack([0.03 * w * np.cos(w * t), 0.02 * w * np.cos(w * t + 1.0), np.full_like(t, yaw_rate)], axis=1)
    heading = np.stack([np.cos(yaw_rate * t), np.sin(yaw_rate * t)], axis=1)
    com_xy = np.cumsum(speed * heading * tick_s, axis=0)
    com = np.column_stack([com_xy, height + 0.005 * np.sin(2 * w * t)])
    lin_vel = np.column_stack([speed * heading, 0.01 * w * np.cos(2 * w * t)])

    # Feet: hips placed by yaw; stance feet held where they landed, swing feet sweep forward and lift.
    hips = com_xy[:, None, :] + np.einsum("tij,lj->tli", srb.rot_z(rpy[:, 2])[:, :2, :2], HIPS_REL_COM_BASE_M)
    phase = ((t[:, None] + STANCE_GROUP * GAIT_PERIOD_S / 2) % GAIT_PERIOD_S) / (GAIT_PERIOD_S / 2)  # 0..2
    in_swing = phase >= 1.0
    step_xy = speed * heading[:, None, :] * GAIT_PERIOD_S / 4
    sweep = np.where(in_swing, phase - 1.5, 0.5 - phase)[..., None] * 2  # −1 … 1 over each phase
    feet_xy = hips + sweep * step_xy
    feet_z = np.where(in_swing, 0.06 * np.sin(np.pi * (phase - 1.0)), 0.0)
    feet = np.concatenate([feet_xy, feet_z[..., None]], axis=2) - com[:, None, :]

    k = np.arange(1, horizon + 1) * dt_s
    return {
        "rpy_rad": rpy,
        "com_world_m": com,
        "ang_vel_world_rad_s": ang_vel,
        "lin_vel_world_m_s": lin_vel,
        "wheel_momentum_nms": 0.05 * np.sin(np.outer(w * t, np.ones(n_wheels)) + np.arange(n_wheels)),
        "feet_rel_com_world_m": feet,
        "contact_schedule": _stance(t[:, None] + k[None, :] - dt_s),
        "ref_rpy_rad": np.stack(np.broadcast_arrays(0.0 * k, 0.0 * k, rpy[:, 2:3] + yaw_rate * k), axis=2),
        "ref_com_world_m": com[:, None, :] * [1, 1, 0] + [0, 0, height] + lin_vel[:, None, :] * [1, 1, 0] * k[:, None],
        "ref_ang_vel_world": np.broadcast_to([0.0, 0.0, yaw_rate], (n_ticks, horizon, 3)),
        "ref_lin_vel_world": np.broadcast_to(lin_vel[:, None, :] * [1, 1, 0], (n_ticks, horizon, 3)),
    }


def inputs_at(seq: dict[str, np.ndarray], i: int, n_wheels: int) -> MpcInput:
    """The i-th MpcInput of a sequence, with the wheel momenta cut to n_wheels."""
    kw = {f.name: np.asarray(seq[f.name][i]) for f in fields(MpcInput)}
    kw["wheel_momentum_nms"] = kw["wheel_momentum_nms"][:n_wheels]
    return MpcInput(**kw)


class NaiveMpc:
    """Reference: the same QP (explicit A_d, B_d form, world frame, newtons) rebuilt with scipy.sparse and set up
    in a fresh OSQP with default settings every tick (cold start)."""

    def __init__(self, cfg: MpcConfig) -> None:
        self.cfg = cfg
        self.model = srb.SrbModel(cfg.mass_kg, cfg.inertia_base_kgm2, cfg.wheel_axes)

    def solve(self, inp: MpcInput) -> tuple[float, float]:
        """Build and solve one tick; returns (build_ms, solve_ms)."""
        cfg = self.cfg
        n, nx, nu, mu = cfg.horizon, cfg.nx, cfg.nu, cfg.mu
        t0 = time.perf_counter()
        x0 = np.concatenate([inp.rpy_rad, inp.com_world_m, inp.ang_vel_world_rad_s, inp.lin_vel_world_m_s,
                             inp.wheel_momentum_nms])
        ref_rpy = np.array(inp.ref_rpy_rad, float)
        if cfg.wheel is not None:
            ref_rpy[:, 0] += cfg.k_phi_rad_per_nms * (cfg.wheel_axes.T @ x0[12:])[0]
        x_ref = np.concatenate([ref_rpy, inp.ref_com_world_m, inp.ref_ang_vel_world, inp.ref_lin_vel_world,
                                np.zeros((n, cfg.n_wheels))], axis=1)
        feet = np.broadcast_to(inp.feet_rel_com_world_m, (n, 4, 3))
        yaw = np.r_[x0[2], ref_rpy[:-1, 2]]
        ad, bd, cd = self.model.discrete(yaw, feet, cfg.dt_s)

        shift = sp.eye(n, k=-1)
        dyn = sp.hstack([sp.eye(n * nx) - sp.block_diag([sp.csc_matrix(m) for m in ad]) @ sp.kron(shift, sp.eye(nx)),
                         -sp.block_diag([sp.csc_matrix(m) for m in bd])])
        rhs = cd.copy()
        rhs[0] += ad[0] @ x0
        foot = sp.csc_matrix([[0, 0, 1], [1, 0, -mu], [1, 0, mu], [0, 1, -mu], [0, 1, mu]])
        per_step = sp.block_diag([foot] * 4 + [sp.eye(cfg.n_wheels)] * (cfg.n_wheels > 0))
        ineq = sp.hstack([sp.csc_matrix((per_step.shape[0] * n, n * nx)), sp.kron(sp.eye(n), per_step)])
        mom = sp.hstack([sp.kron(sp.eye(n), sp.csc_matrix(np.eye(nx)[12:])), sp.csc_matrix((n * cfg.n_wheels, n * nu))])
        stance = np.asarray(inp.contact_schedule, bool)[:, :, None]
        lo_f = np.where(stance, [cfg.fz_min_n, -np.inf, 0, -np.inf, 0], 0.0).reshape(n, -1)
        hi_f = np.where(stance, [cfg.fz_max_n, 0, np.inf, 0, np.inf], 0.0).reshape(n, -1)
        tau = cfg.wheel.torque_max_nm if cfg.wheel is not None else 0.0
        h = np.tile(cfg.wheel.momentum_max_nms, n) if cfg.wheel is not None else np.zeros(0)
        lo = np.concatenate([rhs.ravel(), np.hstack([lo_f, np.full((n, cfg.n_wheels), -tau)]).ravel(), -h])
        hi = np.concatenate([rhs.ravel(), np.hstack([hi_f, np.full((n, cfg.n_wheels), tau)]).ravel(), h])
        r_diag = np.r_[np.full(12, cfg.r_force), np.full(cfg.n_wheels, cfg.r_wheel_torque)]
        p = sp.diags(np.concatenate([np.tile(cfg.q_weights, n), np.tile(r_diag, n)]))
        q = np.concatenate([-(x_ref * cfg.q_weights).ravel(), np.zeros(n * nu)])
        solver = osqp.OSQP()
        solver.setup(sp.csc_matrix(p), q, sp.vstack([dyn, ineq, mom], format="csc"), lo, hi, verbose=False)
        t1 = time.perf_counter()
        solver.solve(raise_error=False)
        return 1e3 * (t1 - t0), 1e3 * (time.perf_counter() - t1)


def _stats(ms: np.ndarray) -> dict[str, float]:
    return {"median": round(float(np.median(ms)), 4), "p99": round(float(np.percentile(ms, 99)), 4),
            "max": round(float(np.max(ms)), 4)}


def _time_fast(cfg: MpcConfig, inputs: list[MpcInput]) -> tuple[np.ndarray, int]:
    """One pass of a fresh ConvexMpc: (ticks × [build, solve, whole call] ms, fallbacks)."""
    mpc = ConvexMpc(cfg)
    times = []
    for inp in inputs:
        t0 = time.perf_counter()
        res = mpc.solve(inp)
        times.append((res.build_ms, res.solve_ms, 1e3 * (time.perf_counter() - t0)))
    return np.array(times), mpc.failures


def _report(cfg: MpcConfig, inputs: list[MpcInput], runs: list[tuple[np.ndarray, int]], naive_every: int) -> dict:
    """Statistics of the best fast pass (by median tick) next to NaiveMpc over every naive_every-th tick."""
    fast_ms, fallbacks = min(runs, key=lambda r: np.median(r[0][:, 2]))
    naive = NaiveMpc(cfg)
    slow = []
    for inp in inputs[::naive_every]:
        t0 = time.perf_counter()
        build_ms, solve_ms = naive.solve(inp)
        slow.append((build_ms, solve_ms, 1e3 * (time.perf_counter() - t0)))
    slow_ms = np.array(slow)
    return {
        "ticks": len(inputs),
        "fallbacks": fallbacks,
        "tick_ms_median_per_pass": [round(float(np.median(r[0][:, 2])), 4) for r in runs],
        "build_ms": _stats(fast_ms[:, 0]),
        "solve_ms": _stats(fast_ms[:, 1]),
        "tick_ms": _stats(fast_ms[:, 2]),
        "naive": {"ticks": len(slow), "build_ms": _stats(slow_ms[:, 0]), "solve_ms": _stats(slow_ms[:, 1]),
                  "tick_ms": _stats(slow_ms[:, 2])},
        "speedup_median": round(float(np.median(slow_ms[:, 2]) / np.median(fast_ms[:, 2])), 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", help="recorded sequence (.npz, one array per MpcInput field)")
    parser.add_argument("--ticks", type=int, default=2000, help="synthetic sequence length")
    parser.add_argument("--tick-s", type=float, default=0.001, help="synthetic tick period (s)")
    parser.add_argument("--naive-every", type=int, default=10, help="time the naive version on every n-th tick")
    parser.add_argument("--passes", type=int, default=3, help="passes of the fast MPC; the best median is reported")
    args = parser.parse_args()
    if args.states:
        with np.load(args.states) as data:
            seq = {k: data[k] for k in data.files}
    else:
        seq = synthetic_trot(args.ticks, args.tick_s, 20, 0.025, n_wheels=2)
    horizon = seq["contact_schedule"].shape[1]
    configs = {"wheels": a1_config(True, horizon), "base": a1_config(False, horizon)}
    inputs = {name: [inputs_at(seq, i, cfg.n_wheels) for i in range(len(seq["rpy_rad"]))]
              for name, cfg in configs.items()}
    runs: dict[str, list] = {name: [] for name in configs}
    for _ in range(args.passes):  # interleaved, so that both see the same share of other processes' load
        for name, cfg in configs.items():
            runs[name].append(_time_fast(cfg, inputs[name]))
    report = {"machine": {"cpus": os.cpu_count(), "load_avg_1min": round(os.getloadavg()[0], 2)}}
    for name, cfg in configs.items():
        report[name] = _report(cfg, inputs[name], runs[name], args.naive_every)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
