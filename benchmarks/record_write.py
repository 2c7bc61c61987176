"""What recording costs the control loop: a run-mpc-like tick's `Recorder.write()` calls at 1 kHz; prints JSON.

Each tick writes /state (9 arrays of 3–12 floats), /command, /truth and /mpc as the runner does, then stands in
for `mujoco.mj_step` with a call that releases the GIL for a fixed CPU time (sha256 of a buffer sized to
--step-us), then sleeps to the next 1 ms tick. Reported: the caller's CPU time per `write()` (its thread's CPU
clock), the wall time per tick's writes, the step's wall time against its calibrated CPU time (the gap is what
other work holding the GIL costs the loop), the whole process's CPU per tick (the caller plus any recorder thread)
and the CPU of child processes (a writer process) per tick. With --live [HOST:]PORT the writer process also
serves the channels live, to a client (tests/record/ws_client.py) subscribed to all four; its counts are printed.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from quadcal.record.live import parse_live_address
from quadcal.record.schemas import COMMAND_SCHEMA, MPC_SCHEMA, STATE_SCHEMA, TRUTH_SCHEMA
from quadcal.record.writer import Recorder

CLIENT = Path(__file__).resolve().parents[1] / "tests" / "record" / "ws_client.py"


def calibrated_step(step_us: float) -> tuple[bytes, float]:
    """A buffer whose sha256 takes about `step_us` of CPU, and that CPU time (µs, best of 200)."""
    size = 1 << 16
    best_s = min(_cpu_s(bytes(size)) for _ in range(50))
    data = bytes(max(4096, int(size * step_us * 1e-6 / best_s)))
    return data, 1e6 * min(_cpu_s(data) for _ in range(200))


def _cpu_s(data: bytes) -> float:
    t0 = time.thread_time()
    hashlib.sha256(data)
    return time.thread_time() - t0


def children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=3000)
    parser.add_argument("--step-us", type=float, default=77.0, help="CPU time of the stand-in for mj_step")
    parser.add_argument("--live", metavar="[HOST:]PORT", help="also serve the channels live, to a client")
    args = parser.parse_args()
    live = parse_live_address(args.live) if args.live else None
    client = subprocess.Popen([sys.executable, str(CLIENT), live.host, str(live.port), "60", "/state", "/command",
                               "/truth", "/mpc"], stdout=subprocess.PIPE, text=True) if live else None
    step_data, step_cpu_us = calibrated_step(args.step_us)
    rng = np.random.default_rng(0)
    state = {"q_joint_rad": rng.normal(size=12), "dq_joint_rad_s": rng.normal(size=12),
             "tau_joint_nm": rng.normal(size=12), "imu_quat_wxyz": rng.normal(size=4),
             "imu_gyro_rad_s": rng.normal(size=3), "imu_acc_m_s2": rng.normal(size=3),
             "wheel_speed_rad_s": rng.normal(size=4), "foot_force_raw": rng.normal(size=4),
             "base_rpy_rad": rng.normal(size=3)}
    command = {name: rng.normal(size=12) for name in ("tau_joint_nm", "q_des_rad", "dq_des_rad_s",
                                                       "kp_nm_per_rad", "kd_nm_s_per_rad")}
    truth = {"base_pos_world_m": rng.normal(size=3), "base_quat_wxyz": rng.normal(size=4),
             "base_lin_vel_world_m_s": rng.normal(size=3), "base_ang_vel_base_rad_s": rng.normal(size=3),
             "com_world_m": rng.normal(size=3)}
    contact = np.array([1, 0, 1, 0])
    mpc = {"forces_world_n": rng.normal(size=12), "wheel_torque_nm": rng.normal(size=2)}
    write_cpu_s, write_wall_s, step_wall_us = [], [], []
    children0_s = children_cpu_s()
    with tempfile.TemporaryDirectory() as out:
        process0_s = time.process_time()
        with Recorder(Path(out) / "bench.mcap", metadata={"run": {"command": "record_write"}}, live=live) as rec:
            rec.add_channel("/state", "quadcal.SensorState", STATE_SCHEMA)
            rec.add_channel("/command", "quadcal.Command", COMMAND_SCHEMA)
            rec.add_channel("/truth", "quadcal.GroundTruth", TRUTH_SCHEMA)
            rec.add_channel("/mpc", "quadcal.mpc", MPC_SCHEMA)
            next_s = time.perf_counter()
            for i in range(args.ticks):
                t_s, t_ns = i * 1e-3, i * 1_000_000
                for arrays in (state, command, truth, mpc):
                    for value in arrays.values():
                        value += 1e-3  # the next tick's values, in the same buffers
                wall0, cpu0 = time.perf_counter(), time.thread_time()
                rec.write("/state", t_ns, {"t_s": t_s, **state})
                rec.write("/command", t_ns, {**command, "tau_wheel_nm": mpc["wheel_torque_nm"], "damping_only": 0})
                rec.write("/truth", t_ns, {"t_s": t_s, **truth, "foot_contact": contact,
                                         "non_foot_contact": 0})
                rec.write("/mpc", t_ns, {"status": "solved", "build_ms": 0.1, "solve_ms": 0.3, "fallback": False,
                                         **mpc})
                write_cpu_s.append(time.thread_time() - cpu0)
                write_wall_s.append(time.perf_counter() - wall0)
                step0 = time.perf_counter()
                hashlib.sha256(step_data)
                step_wall_us.append(1e6 * (time.perf_counter() - step0))
                next_s += 1e-3
                time.sleep(max(0.0, next_s - time.perf_counter()))
        process_s = time.process_time() - process0_s
        child_s = children_cpu_s() - children0_s  # the writer process, reaped by close(); not the client
        size_kib = (Path(out) / "bench.mcap").stat().st_size / 1024
    writes = 4 * args.ticks
    live_figures = {}
    if client is not None:
        seen = json.loads(client.communicate(timeout=60)[0])
        live_figures = {"live": rec.live_stats.__dict__ if rec.live_stats else None,
                        "client_received": {topic: len(m) for topic, m in seen["messages"].items()}}
    print(json.dumps({
        "load_avg_1min": round(os.getloadavg()[0], 2), "ticks": args.ticks, "log_kib": round(size_kib),
        "caller_cpu_us_per_write": round(1e6 * sum(write_cpu_s) / writes, 2),
        "writes_wall_us_per_tick": {"median": round(1e6 * float(np.median(write_wall_s)), 1),
                                    "p99": round(1e6 * float(np.percentile(write_wall_s, 99)), 1)},
        "step_cpu_us": round(step_cpu_us, 1),
        "step_wall_us": {"median": round(float(np.median(step_wall_us)), 1),
                         "p99": round(float(np.percentile(step_wall_us, 99)), 1)},
        "process_cpu_us_per_tick": round(1e6 * process_s / args.ticks, 1),
        "child_cpu_us_per_tick": round(1e6 * child_s / args.ticks, 1), **live_figures,
    }, indent=2))


if __name__ == "__main__":
    main()
