"""Where a `run-mpc` tick's time goes: the real run (runner, safety layer, recorder, MuJoCo), stage by stage;
prints JSON.

Runs `quadcal run-mpc`'s experiment (trot at 0.3 m/s, MPC every 1 ms tick) through the experiment runner and
times each stage of every tick with the thread's CPU clock, so other processes' load inflates the figures
less than it inflates wall time: reading the state, the estimator, the MPC (build + solve), the rest of the
controller, the experiment's own bookkeeping and trace row, the safety filter, recording (encoding and batching; the
recorder's writer process is not counted), MuJoCo's step, and (with --sim realistic, the default) the robot model
as its own stages: its sensor models inside reading the state, its command delay line and wheel motors inside
the MuJoCo step. The report written after the loop is timed apart.
The wall time and real-time factor of the whole run are reported beside them (a real-time factor of 1 needs a
tick under 1 ms). The timers wrap methods of the run's own objects; they add about 1 µs per call.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from quadcal.backends import open_backend
from quadcal.control.convex_mpc import ConvexMpc
from quadcal.control.estimator import LegImuEstimator
from quadcal.control.locomotion import LocomotionController
from quadcal.experiments import runner
from quadcal.experiments.run_mpc import RunMpc, RunMpcParams
from quadcal.profile import load_profile
from quadcal.robot_model.robot_model import RobotModel
from quadcal.safety import SafetyLayer

# (label, class, method): each stage's CPU time is its method's time minus the stages nested inside it.
STAGES = (
    ("experiment step (bookkeeping)", RunMpc, "step"),
    ("experiment observe (trace row, falls)", RunMpc, "observe"),
    ("controller (gait, swing, stance torques)", LocomotionController, "compute"),
    ("estimator (kinematics, Kalman filter)", LegImuEstimator, "update"),
    ("MPC build + solve", ConvexMpc, "solve"),
    ("safety filter", SafetyLayer, "filter"),
    ("recording", runner._Recording, "tick"),
    ("robot model: sensors", RobotModel, "sense"),
    ("robot model: commands in flight", RobotModel, "send"),
    ("robot model: command in force", RobotModel, "leg_command"),
    ("robot model: wheel motors", RobotModel, "wheel_torque_nm"),
)
MODEL_STAGES = tuple(label for label, cls, _ in STAGES if cls is RobotModel)
NESTED = {"experiment step (bookkeeping)": ("controller (gait, swing, stance torques)",),
          "controller (gait, swing, stance torques)": ("estimator (kinematics, Kalman filter)", "MPC build + solve"),
          "read state": ("robot model: sensors",),
          "MuJoCo step": ("robot model: command in force", "robot model: wheel motors")}


def _timed(totals: dict[str, float], label: str, method):
    def wrapper(*args, **kwargs):
        t0 = time.thread_time()
        try:
            return method(*args, **kwargs)
        finally:
            totals[label] += time.thread_time() - t0
    return wrapper


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", default="a1_rw")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds")
    parser.add_argument("--no-wheels", action="store_true")
    parser.add_argument("--sim", choices=("realistic", "ideal"), default="realistic")
    args = parser.parse_args()

    totals: dict[str, float] = defaultdict(float)
    originals = [(cls, name, getattr(cls, name)) for _, cls, name in STAGES]
    for label, cls, name in STAGES:
        setattr(cls, name, _timed(totals, label, getattr(cls, name)))
    write_report = runner.write_summary_and_report
    after: dict[str, float] = defaultdict(float)
    runner.write_summary_and_report = _timed(after, "report", write_report)
    profile_file = load_profile(args.profile)
    params = RunMpcParams(duration_s=args.duration, wheels=not args.no_wheels)
    experiment = RunMpc(params)
    backend = open_backend("mujoco", profile_file, experiment.start_pose(profile_file), sim=args.sim, seed=0)
    backend_cls = type(backend)
    for label, name in (("read state", "read_state"), ("MuJoCo step", "advance")):
        originals.append((backend_cls, name, getattr(backend_cls, name)))
        setattr(backend_cls, name, _timed(totals, label, getattr(backend_cls, name)))
    try:
        with tempfile.TemporaryDirectory() as out:
            t0 = time.thread_time()
            outcome = runner.run_experiment(experiment, backend, profile_file, params, Path(out),
                                            command_line="run_mpc_loop")
            loop_cpu_s = time.thread_time() - t0 - after["report"]
    finally:
        for cls, name, method in originals:
            setattr(cls, name, method)
        runner.write_summary_and_report = write_report
    summary = outcome.summary
    ticks = max(summary["ticks"], 1)
    own = {label: total - sum(totals[n] for n in NESTED.get(label, ())) for label, total in totals.items()}
    per_tick_ms = {label: round(1e3 * s / ticks, 4) for label, s in sorted(own.items(), key=lambda kv: -kv[1])}
    accounted = sum(own.values())
    model_s = sum(own.get(label, 0.0) for label in MODEL_STAGES)
    print(json.dumps({
        "machine": {"cpus": os.cpu_count(), "load_avg_1min": round(os.getloadavg()[0], 2)},
        "run": {"profile": args.profile, "sim": args.sim, "wheels": not args.no_wheels,
                "simulated_s": summary["duration_s"],
                "ticks": summary["ticks"], "fell": summary["metrics"]["fell"],
                "wall_s": round(summary["wall_time_s"], 2), "realtime_factor": round(summary["realtime_factor"], 3)},
        "cpu_ms_per_tick": {**per_tick_ms,
                            "other (runner loop, events, set-up, metrics)": round(1e3 * (loop_cpu_s - accounted)
                                                                                 / ticks, 4),
                            "total": round(1e3 * loop_cpu_s / ticks, 4)},
        "robot_model": {"cpu_ms_per_tick": round(1e3 * model_s / ticks, 4),
                        "share_of_control_period": round(model_s / ticks / backend.control_dt_s, 4),
                        "share_of_loop_cpu": round(model_s / max(loop_cpu_s, 1e-9), 4)},
        "timing": summary["timing"],
        "report_after_the_loop_cpu_s": round(after["report"], 2),
        "mpc_tick_ms": summary["metrics"]["mpc_tick_ms"],
    }, indent=2))


if __name__ == "__main__":
    main()
