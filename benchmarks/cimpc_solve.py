"""Benchmark: CI-MPC policy solve time vs horizon on the trot reference with disturbances.

Runs the centroidal simulator in closed loop with the policy for each horizon (default 2, 5, 10),
kicking the body velocity every few steps, and times every policy solve (wall clock and process CPU).
Prints one JSON document (or writes it with --out). BLAS is pinned to one thread before numpy loads:
the solves use small matrices, where multi-threaded BLAS only adds contention on a 2-core machine.

    python benchmarks/cimpc_solve.py [--steps 96] [--horizons 2 5 10] [--out result.json]
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from quadcal.cimpc import refgen  # noqa: E402
from quadcal.cimpc.policy import CIMPCPolicy, PolicyOptions  # noqa: E402
from quadcal.cimpc.reference import Reference  # noqa: E402

TARGET_MEDIAN_S = {2: 0.002, 10: 0.005}
WARMUP_SOLVES = 4
KICK_EVERY = 8
KICK_BODY_VELOCITY_M_S = 0.05
KICK_ANGULAR_RATE_RAD_S = 0.1


def run_horizon(ref: Reference, horizon: int, steps: int, seed: int) -> dict:
    """Closed-loop run; returns timing statistics and tracking/contact health for one horizon."""
    dyn = ref.dynamics()
    policy = CIMPCPolicy(ref, PolicyOptions(horizon=horizon), linearized=ref.linearize())
    rng = np.random.default_rng(seed)
    q_prev, q_now = ref.q[0].copy(), ref.q[1].copy()
    wall, cpu, statuses = [], [], []
    min_phi = np.inf
    max_body_err = 0.0
    for t in range(steps):
        if t > 0 and t % KICK_EVERY == 0:
            kick = np.zeros(18)
            kick[0:3] = rng.normal(0.0, KICK_BODY_VELOCITY_M_S, 3)
            kick[3:6] = rng.normal(0.0, KICK_ANGULAR_RATE_RAD_S, 3)
            q_now = q_now + kick * ref.dt_s
        w0, c0 = time.perf_counter(), time.process_time()
        out = policy.solve(q_prev, q_now, t)
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
        statuses.append(out.status)
        q_next = dyn.step(q_prev, q_now, out.u).q2
        q_prev, q_now = q_now, q_next
        min_phi = min(min_phi, float(dyn.residual.signed_distances(q_now).min()))
        k = (t + 2) % ref.n_knots
        offset = ((t + 2) // ref.n_knots) * ref.shift()
        max_body_err = max(max_body_err, float(np.abs(q_now[:3] - ref.q[k, :3] - offset[:3]).max()))
    wall_s = np.array(wall[WARMUP_SOLVES:])
    cpu_s = np.array(cpu[WARMUP_SOLVES:])
    median = float(np.median(wall_s))
    p99 = float(np.percentile(wall_s, 99))
    result = {
        "horizon": horizon,
        "solves": len(wall_s),
        "wall_median_ms": 1e3 * median,
        "wall_p90_ms": 1e3 * float(np.percentile(wall_s, 90)),
        "wall_p99_ms": 1e3 * p99,
        "wall_max_ms": 1e3 * float(wall_s.max()),
        "cpu_median_ms": 1e3 * float(np.median(cpu_s)),
        "cpu_p99_ms": 1e3 * float(np.percentile(cpu_s, 99)),
        "p99_over_median": p99 / median,
        "statuses": {s: statuses.count(s) for s in sorted(set(statuses))},
        "overruns": policy.overruns,
        "fallbacks": policy.fallbacks,
        "min_signed_distance_m": min_phi,
        "max_body_position_error_m": max_body_err,
    }
    if horizon in TARGET_MEDIAN_S:
        result["target_median_ms"] = 1e3 * TARGET_MEDIAN_S[horizon]
        result["meets_median_target"] = median <= TARGET_MEDIAN_S[horizon]
    result["meets_p99_target"] = p99 <= 3.0 * median
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=96)
    parser.add_argument("--horizons", type=int, nargs="+", default=[2, 5, 10])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=str, default=None)
    args = parser.parse_args()
    ref = refgen.trot_reference()
    report = {
        "benchmark": "cimpc_solve",
        "reference": {"name": ref.name, "dt_s": ref.dt_s, "knots": ref.n_knots},
        "disturbance": {"every_steps": KICK_EVERY, "body_velocity_sigma_m_s": KICK_BODY_VELOCITY_M_S,
                        "angular_rate_sigma_rad_s": KICK_ANGULAR_RATE_RAD_S},
        "machine": {"cpus": os.cpu_count(), "load_average_1min": os.getloadavg()[0],
                    "python": platform.python_version(), "numpy": np.__version__,
                    "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS")},
        "results": [run_horizon(ref, h, args.steps, args.seed) for h in args.horizons],
    }
    text = json.dumps(report, indent=2)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    else:
        print(text)


if __name__ == "__main__":
    main()
