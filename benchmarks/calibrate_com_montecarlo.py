"""Monte Carlo of `quadcal calibrate-com`: the 20 seeded payloads of commands/calibrate_com_montecarlo.yaml,
each run through the CLI in its own process; prints JSON statistics (planar and height error with their 95th
percentiles, how often the truth lies inside the reported 95 % intervals, wall time).

    python benchmarks/calibrate_com_montecarlo.py [--workers 2] [--out DIR] [--seeds N] [--first-seed S]
                                                  [--sim realistic|ideal] [--calibrate-feet]

The payloads are drawn exactly as `quadcal sweep` draws them (quadcal.sweep.draw, seed S..S+N-1), so the two
agree run for run. --calibrate-feet first runs `quadcal calibrate-feet` with the same seed and no payload (the
sensors are the robot's, not the payload's) and calibrates the CoM with its profile, as a technician would.
Progress goes to stderr, the statistics to stdout.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from quadcal.runfile import load_runfile
from quadcal.sweep import draw

RUNFILE = Path(__file__).resolve().parent.parent / "commands" / "calibrate_com_montecarlo.yaml"


def run_one(seed: int, payload: list[float], params: dict, profile: str, out_root: Path, sim: str,
            calibrate_feet: bool) -> dict:
    """One calibrate-com run in a child process (after calibrate-feet, if asked); its metrics plus the payload
    and the process wall time."""
    out = out_root / f"seed_{seed:02d}"
    if calibrate_feet:
        feet = out_root / f"feet_{seed:02d}"
        subprocess.run([sys.executable, "-m", "quadcal", "calibrate-feet", "--profile", profile, "--sim", sim,
                        "--seed", str(seed), "--out", str(feet), "--quiet"], capture_output=True,
                       stdin=subprocess.DEVNULL, check=True)
        profile = str(feet / "calibrated_profile.yaml")
    argv = [sys.executable, "-m", "quadcal", "calibrate-com", "--profile", profile, "--backend", "mujoco",
            "--sim", sim, "--seed", str(seed), "--out", str(out), "--json", "--sim-payload", *map(str, payload)]
    for key, value in params.items():
        argv += [f"--{key.replace('_', '-')}", str(value)]
    t0 = time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    row = {"seed": seed, "payload": payload, "process_wall_s": wall, "returncode": proc.returncode}
    try:
        row.update(json.loads(proc.stdout)["metrics"])
    except (json.JSONDecodeError, KeyError):
        row["failure"] = proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else "no output"
    print(f"seed {seed:2d} payload {payload}: "
          f"{row.get('com_error_mm') or row.get('failure')}  ({wall:.1f} s)", file=sys.stderr)
    return row


def stats(values: list[float]) -> dict[str, float] | None:
    a = np.asarray([v for v in values if v is not None], dtype=float)
    if a.size == 0:
        return None
    return {"max": float(a.max()), "p95": float(np.percentile(a, 95)), "mean": float(a.mean()),
            "median": float(np.median(a))}


def coverage(rows: list[dict], axis: str) -> float | None:
    """The share of runs whose truth lies inside their reported 95 % interval on `axis`."""
    hits = [r["com_true_in_interval"][axis] for r in rows if (r.get("com_true_in_interval") or {}).get(axis)
            is not None]
    return sum(hits) / len(hits) if hits else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seeds", type=int, default=None, help="default: the run file's sweep.seeds")
    parser.add_argument("--out", type=Path, default=None, help="keep the runs here (default: a temporary folder)")
    parser.add_argument("--first-seed", type=int, default=0, help="seeds first-seed .. first-seed + N - 1")
    parser.add_argument("--sim", choices=("realistic", "ideal"), default="realistic")
    parser.add_argument("--calibrate-feet", action="store_true", help="calibrate the feet first (same seed)")
    args = parser.parse_args()
    runfile = load_runfile(RUNFILE)
    n = args.seeds or runfile.sweep["seeds"]
    random = runfile.sweep["random"]
    seeds = range(args.first_seed, args.first_seed + n)
    payloads = [draw(random, seed)["sim_payload"] for seed in seeds]
    with tempfile.TemporaryDirectory() as tmp:
        out_root = args.out or Path(tmp)
        with ThreadPoolExecutor(max_workers=args.workers) as pool:
            rows = list(pool.map(lambda sp: run_one(sp[0], sp[1], runfile.params, runfile.profile, out_root,
                                                    args.sim, args.calibrate_feet), zip(seeds, payloads)))
    ok = [r for r in rows if not r.get("failure") and r.get("com_error_mm")]
    result = {
        "runs": n, "completed": len(ok), "failures": [{"seed": r["seed"], "failure": r["failure"]}
                                                     for r in rows if r.get("failure")],
        "planar_error_mm": stats([r["com_error_mm"]["planar"] for r in ok]),
        "z_error_mm": stats([r["com_error_mm"]["z"] for r in ok]),
        "planar_within_1mm": sum(r["com_error_mm"]["planar"] <= 1.0 for r in ok),
        "planar_within_1_5mm": sum(r["com_error_mm"]["planar"] <= 1.5 for r in ok),
        "z_within_5mm": sum((r["com_error_mm"]["z"] or 0.0) <= 5.0 for r in ok),
        "truth_in_interval95": {a: coverage(ok, a) for a in "xyz"},
        "sim": args.sim, "calibrate_feet": args.calibrate_feet,
        "wall_time_s": stats([r["wall_time_s"] for r in ok]),
        "process_wall_s": stats([r["process_wall_s"] for r in rows]),
        "probes": stats([r["probes"] for r in ok]),
        "workers": args.workers,
        "runs_detail": [{k: r.get(k) for k in ("seed", "payload", "com_error_mm", "com_true_in_interval",
                                               "wall_time_s", "failure")}
                        for r in rows],
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
