"""Benchmark the drop test's attitude controller tick (quadcal.control.attitude_bang_bang); prints JSON.

The fall is recorded first: `quadcal drop-test`'s experiment drops the robot (default a1_rw, 0.5 m, pitch 0.6 rad)
on the ideal MuJoCo plant and every SensorState the controller is given during the fall is kept. A fresh
controller then replays that sequence `--passes` times; each `compute()` call is timed by the wall clock
(perf_counter: what the runner charges a tick, so it includes this process being preempted) and by this thread's
CPU time (thread_time: the controller's own work). The pass with the lowest wall median is reported, with every
pass's median (other processes share this machine).

    python benchmarks/attitude_tick.py [--profile a1_rw] [--pitch 0.6] [--roll 0.0] [--passes 20]
"""

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from quadcal.control.attitude_bang_bang import BangBangAttitude
from quadcal.profile import load_profile
from quadcal.robot import SensorState


def record_fall(profile_ref: str, pitch_rad: float, roll_rad: float) -> tuple[BangBangAttitude, list[SensorState]]:
    """The drop test's controller as set up for the run, and the states it was given during the fall."""
    from quadcal.backends.mujoco_sim import MujocoBackend
    from quadcal.experiments.drop_test import DropTest, DropTestParams
    from quadcal.experiments.runner import run_experiment

    seen: list[SensorState] = []

    class Tapped(DropTest):
        def step(self, ctx, state):
            cmd = super().step(ctx, state)
            if self.phase == "fall":
                seen.append(state)
            return cmd

    profile_file = load_profile(profile_ref)
    params = DropTestParams(pitch_rad=pitch_rad, roll_rad=roll_rad)
    experiment = Tapped(params)
    backend = MujocoBackend(profile_file.profile, start=experiment.start_pose(profile_file), sim="ideal")
    with tempfile.TemporaryDirectory() as out:
        run_experiment(experiment, backend, profile_file, params, Path(out), command_line="attitude_tick")
    assert experiment.attitude is not None
    return experiment.attitude, seen


def time_pass(ctrl: BangBangAttitude, states: list[SensorState]) -> tuple[np.ndarray, np.ndarray]:
    """(wall ms, thread CPU ms) of each compute() over the recorded fall."""
    ctrl.reset(states[0])
    wall, cpu = np.empty(len(states)), np.empty(len(states))
    for i, state in enumerate(states):
        w0, c0 = time.perf_counter(), time.thread_time()
        ctrl.compute(state, state.t_s)
        wall[i], cpu[i] = (time.perf_counter() - w0) * 1e3, (time.thread_time() - c0) * 1e3
    return wall, cpu


def stats(ms: np.ndarray) -> dict[str, float]:
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)), "max": float(ms.max())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", default="a1_rw")
    parser.add_argument("--pitch", type=float, default=0.6)
    parser.add_argument("--roll", type=float, default=0.0)
    parser.add_argument("--passes", type=int, default=20)
    args = parser.parse_args()
    ctrl, states = record_fall(args.profile, args.pitch, args.roll)
    passes = [time_pass(ctrl, states) for _ in range(args.passes)]
    wall, cpu = min(passes, key=lambda p: float(np.median(p[0])))
    all_wall = np.concatenate([p[0] for p in passes])
    print(json.dumps({"ticks_per_pass": len(states), "passes": args.passes, "best_pass_wall_ms": stats(wall),
                      "best_pass_cpu_ms": stats(cpu), "all_passes_wall_ms": stats(all_wall),
                      "all_passes_cpu_ms": stats(np.concatenate([p[1] for p in passes])),
                      "pass_wall_medians_ms": [float(np.median(p[0])) for p in passes],
                      "load_average_1min": os.getloadavg()[0]}, indent=2))


if __name__ == "__main__":
    main()
