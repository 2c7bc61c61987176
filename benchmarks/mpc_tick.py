"""Benchmark the convex MPC tick (build + solve) on recorded MPC input sequences; prints JSON.

Each sequence is recorded first, on MuJoCo with the profile (default a1_rw; `--sim`, default realistic, seed 0):
`trot`, run-mpc's trot at 0.3 m/s, its steady part (after the standing start and the speed ramp); `impulse`,
the same trot taking a 350 N push along body y at 3.6 s (saturated roll wheel, contact changes), from 0.1 s
before the push; `beam`, beam-walk's narrow trot on the 6 cm beam with its 15 N pushes, from the same steady
time, with the narrow-support MPC weights (`mpc_narrow`), always on the ideal plant (the realistic robot does
not stay on the beam yet), at most BEAM_TICKS inputs (seed 0's walk falls later than that).
`--save-states DIR` writes each as DIR/NAME.npz,
`--states DIR` replays them (one array per `MpcInput` field, leading tick axis). The profile's MPC for the
sequence, with and without the wheels (the base MPC gets the same states, its wheel momenta dropped), is solved
on every tick by each of: the structured solver (`riccati_admm`) at its settings and at the OSQP path's eps, the
OSQP path at its settings and at eps 1e-3, and a tight OSQP reference (eps 1e-8, untimed); a naive version that
rebuilds the sparse QP with scipy and sets OSQP up from scratch runs on every n-th tick. The solvers take turns
within each tick, in a rotating order, so that other processes' load falls on all of them alike; the load
average is reported before and after. A tick is one whole `solve()` call (build and solve are its two timed
parts); force error is the largest first-step force difference from the reference, in newtons.
"""

import argparse
import json
import os
import tempfile
import time
from dataclasses import fields, replace
from pathlib import Path
from unittest.mock import patch

import numpy as np
import osqp
import scipy.sparse as sp

from quadcal.control import convex_mpc
from quadcal.control import srb_model as srb
from quadcal.control.convex_mpc import ConvexMpc, MpcConfig, MpcInput
from quadcal.control.riccati_admm import AdmmSettings
from quadcal.control.locomotion import mpc_config
from quadcal.experiments.run_mpc import TIMELINE
from quadcal.profile import load_profile

STEADY_FROM_S = TIMELINE.walk_start_s + 0.5  # half a second into the trot at full speed



class _InputTap:
    """A ConvexMpc that keeps a copy of every input it is asked to solve."""

    def __init__(self, mpc: ConvexMpc, sink: list[tuple[float, MpcInput]], clock: list[float]) -> None:
        self._mpc, self._sink, self._clock = mpc, sink, clock

    def solve(self, inp: MpcInput):
        self._sink.append((self._clock[0], inp))
        return self._mpc.solve(inp)

    def __getattr__(self, name: str):
        return getattr(self._mpc, name)


SEQUENCES = ("trot", "impulse", "beam")
IMPULSE_N, IMPULSE_AT_S = 350.0, 3.6
BEAM_PUSH_N = 15.0
BEAM_TICKS = 1000  # 2 s of the steady beam walk; a 2000-tick recording of seed 0 fell before its end


def record(sequence: str, profile_ref: str, ticks: int, sim: str) -> dict[str, np.ndarray]:
    """Run the sequence's experiment through the runner and keep `ticks` of its MPC inputs, as one array per
    MpcInput field with a leading tick axis."""
    from quadcal.backends import open_backend
    from quadcal.experiments.beam_walk import BeamWalk
    from quadcal.experiments.run_mpc import RunMpc
    from quadcal.experiments.runner import run_experiment
    from quadcal.experiments.walking_params import BeamWalkParams, RunMpcParams

    taken: list[tuple[float, MpcInput]] = []
    clock = [0.0]
    profile_file = load_profile(profile_ref)
    mpc = profile_file.profile.mpc_narrow if sequence == "beam" else profile_file.profile.mpc  # what it solves
    start_s = IMPULSE_AT_S - 0.1 if sequence == "impulse" else STEADY_FROM_S
    duration_s = start_s + ticks / mpc.rate_hz + 0.01
    experiment_class: type[RunMpc] | type[BeamWalk]
    params: RunMpcParams | BeamWalkParams
    if sequence == "beam":
        experiment_class, params = BeamWalk, BeamWalkParams(duration_s=duration_s, push_n=BEAM_PUSH_N)
    else:
        experiment_class = RunMpc
        params = RunMpcParams(duration_s=duration_s, push_n=IMPULSE_N if sequence == "impulse" else 0.0,
                              push_at_s=IMPULSE_AT_S)

    class Tapped(experiment_class):  # type: ignore[valid-type,misc]
        def setup(self, ctx):
            super().setup(ctx)
            self.ctrl.mpc = _InputTap(self.ctrl.mpc, taken, clock)

        def step(self, ctx, state):
            clock[0] = state.t_s
            return super().step(ctx, state)

    experiment = Tapped(params)
    options = {**experiment.backend_options("mujoco"), "sim": "ideal" if sequence == "beam" else sim, "seed": 0}
    backend = open_backend("mujoco", profile_file, experiment.start_pose(profile_file), **options)
    with tempfile.TemporaryDirectory() as out:
        outcome = run_experiment(experiment, backend, profile_file, params, Path(out), command_line="mpc_tick")
    if outcome.safety_stop is not None or outcome.summary["metrics"].get("fell"):
        raise SystemExit(f"the {sequence} recording did not stay up ({outcome.safety_stop or 'fell'}); "
                         "no sequence to time")
    kept = [inp for t, inp in taken if t >= start_s][:ticks]
    return {f.name: np.stack([np.asarray(getattr(inp, f.name)) for inp in kept]) for f in fields(MpcInput)}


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


def _stats(values: np.ndarray) -> dict[str, float]:
    return {"median": round(float(np.median(values)), 4), "p99": round(float(np.percentile(values, 99)), 4),
            "max": round(float(np.max(values)), 4)}


def solvers(cfg: MpcConfig) -> dict[str, ConvexMpc]:
    """The MPCs compared: the structured solver at its settings and at the OSQP path's eps, today's OSQP path at
    its own and at eps 1e-3 settings, and the tight reference (OSQP at eps 1e-8, as many iterations as it takes;
    not timed)."""
    def osqp_mpc(**settings) -> ConvexMpc:
        with patch.dict(convex_mpc._OSQP_SETTINGS, settings):
            return ConvexMpc(replace(cfg, solver="osqp"))

    structured = replace(cfg, solver="riccati_admm")
    return {"riccati_admm": ConvexMpc(structured),
            "riccati_admm_eps2e-2": ConvexMpc(structured, AdmmSettings(eps_abs=2e-2, eps_rel=1e-2)),
            "osqp": osqp_mpc(),
            "osqp_eps1e-3": osqp_mpc(eps_abs=1e-3, eps_rel=1e-3),
            "reference": osqp_mpc(eps_abs=1e-8, eps_rel=1e-8, max_iter=200000)}


def compare(cfg: MpcConfig, inputs: list[MpcInput], naive_every: int) -> dict:
    """Every tick, each solver in turn (the order rotating, so that other processes' load falls on all alike):
    whole-call tick time, its build and solve parts, fallbacks, first-step force error against the reference;
    the naive rebuild on every naive_every-th tick, in the same rotation."""
    mpcs = solvers(cfg)
    timed = [name for name in mpcs if name != "reference"] + ["naive"]
    naive = NaiveMpc(cfg)
    times: dict[str, list[tuple[float, float, float]]] = {name: [] for name in timed}
    first_forces: dict[str, list[np.ndarray]] = {name: [] for name in mpcs}
    for i, inp in enumerate(inputs):
        shift = i % len(timed)
        for name in timed[shift:] + timed[:shift]:
            if name == "naive":
                if i % naive_every == 0:
                    t0 = time.perf_counter()
                    build_ms, solve_ms = naive.solve(inp)
                    times[name].append((build_ms, solve_ms, 1e3 * (time.perf_counter() - t0)))
                continue
            t0 = time.perf_counter()
            res = mpcs[name].solve(inp)
            times[name].append((res.build_ms, res.solve_ms, 1e3 * (time.perf_counter() - t0)))
            first_forces[name].append(res.forces_world_n)
        first_forces["reference"].append(mpcs["reference"].solve(inp).forces_world_n)
    reference = np.array(first_forces["reference"])
    out: dict = {"ticks": len(inputs), "reference_fallbacks": mpcs["reference"].failures}
    for name in timed:
        ms = np.array(times[name])
        entry = {"ticks": len(ms), "tick_ms": _stats(ms[:, 2]), "build_ms": _stats(ms[:, 0]),
                 "solve_ms": _stats(ms[:, 1])}
        if name != "naive":
            error_n = np.abs(np.array(first_forces[name]) - reference).max(axis=(1, 2))
            entry.update(fallbacks=mpcs[name].failures, force_error_n=_stats(error_n))
        out[name] = entry
    base = out["osqp"]["tick_ms"]
    for name in ("riccati_admm", "riccati_admm_eps2e-2"):
        out[name]["osqp_fallbacks"] = mpcs[name].osqp_fallbacks
        out[name]["ratio_to_osqp"] = {k: round(out[name]["tick_ms"][k] / base[k], 3) for k in ("median", "p99", "max")}
    return out


def profile_configs(profile_ref: str, sequence: str = "trot") -> dict[str, MpcConfig]:
    """The profile's MPC as the sequence's experiment builds it (the beam: `mpc_narrow`), with the wheels and
    without (the base MPC)."""
    from quadcal.model.kinematics import RobotKinematics

    profile = load_profile(profile_ref).profile
    if sequence == "beam":
        profile = replace(profile, mpc=profile.mpc_narrow)
    kin, q_stand = RobotKinematics(profile), np.tile(profile.gains.stand_q_rad, 4)
    return {"wheels": mpc_config(profile, kin, q_stand, use_wheels=True),
            "base": mpc_config(profile, kin, q_stand, use_wheels=False)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", default="a1_rw", help="robot profile with the wheel module (name or path)")
    parser.add_argument("--ticks", type=int, default=2000,
                        help="MPC inputs to record per sequence (one per solve, at the profile's mpc.rate_hz)")
    parser.add_argument("--sequences", default=",".join(SEQUENCES), help=f"comma-separated, of {', '.join(SEQUENCES)}")
    parser.add_argument("--sim", default="realistic", choices=("realistic", "ideal"), help="plant to record on")
    parser.add_argument("--states", help="replay the sequences saved in this folder instead of recording them")
    parser.add_argument("--save-states", help="write the recorded sequences to this folder (NAME.npz)")
    parser.add_argument("--naive-every", type=int, default=10, help="time the naive version on every n-th tick")
    args = parser.parse_args()
    names = [name for name in args.sequences.split(",") if name]
    unknown = sorted(set(names) - set(SEQUENCES))
    if unknown:
        raise SystemExit(f"unknown sequence(s) {', '.join(unknown)}; known: {', '.join(SEQUENCES)}")
    load_before = os.getloadavg()
    report: dict = {"profile": args.profile, "sequences": {}}
    for name in names:
        if args.states:
            with np.load(Path(args.states) / f"{name}.npz") as data:
                seq = {k: data[k] for k in data.files}
            source = str(Path(args.states) / f"{name}.npz")
        else:
            ticks = min(args.ticks, BEAM_TICKS) if name == "beam" else args.ticks
            seq = record(name, args.profile, ticks, args.sim)
            plant = "ideal" if name == "beam" else args.sim
            source = f"recorded: {name} on MuJoCo --sim {plant}, seed 0, {args.profile}"
            if args.save_states:
                Path(args.save_states).mkdir(parents=True, exist_ok=True)
                np.savez_compressed(Path(args.save_states) / f"{name}.npz", **seq)
        configs = profile_configs(args.profile, name)
        if seq["contact_schedule"].shape[1] != configs["wheels"].horizon:
            raise SystemExit(f"the {name} sequence has horizon {seq['contact_schedule'].shape[1]}, "
                             f"the profile's MPC {configs['wheels'].horizon}")
        entry: dict = {"source": source, "ticks": len(seq["rpy_rad"]), "horizon": configs["wheels"].horizon}
        for config_name, cfg in configs.items():
            inputs = [inputs_at(seq, i, cfg.n_wheels) for i in range(len(seq["rpy_rad"]))]
            entry[config_name] = compare(cfg, inputs, args.naive_every)
        report["sequences"][name] = entry
    report["machine"] = {"cpus": os.cpu_count(), "load_avg_1_5_15min_before": [round(v, 2) for v in load_before],
                         "load_avg_1_5_15min_after": [round(v, 2) for v in os.getloadavg()]}
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
