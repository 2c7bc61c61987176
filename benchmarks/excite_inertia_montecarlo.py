"""Monte Carlo of `quadcal excite-inertia` graded against a wrong model: random payloads that only MuJoCo knows,
each moving the inertia the profile believes by at least 10 % on some axis; prints JSON statistics (per axis the
estimate's and the belief's error against the truth, whether the estimate beats the belief, how often the truth
lies inside the reported 95 % interval).

    python benchmarks/excite_inertia_montecarlo.py [--runs N] [--first-seed S] [--workers 2] [--out DIR]
                                                   [--sim realistic|ideal] [--no-calibrate-com]

Payloads: mass U[2, 3.5] kg at x U[±0.12], y U[±0.09], z U[0.06, 0.10] m (base frame, on top of the trunk),
drawn from numpy's default_rng(seed); a draw that moves no axis of the composite inertia by 10 % (truth against
the profile's belief, in the stand pose) is skipped and the next seed drawn, so the runs are seeds S, S+1, … that
qualify. Each run is the technician's chain (quadcal.calibration.calibrated_profile): `calibrate-com` with the
payload (the parameters of commands/calibrate_com_montecarlo.yaml, bounds ±40 mm), then `excite-inertia` from
the calibrated profile it wrote; --no-calibrate-com starts from the profile alone, whose CoM is then off by the
payload's shift.
The controller's compute time is charged to the plant as a fixed COMPUTE_FIXED_MS per tick (simulation.timing
compute: fixed_ms, in a profile written to the output folder that inherits a1_rw): measured on this shared
machine it follows the load (at load 5, 6700 of 8200 excitation commands were dropped and the fits' R² fell
to 0.2–0.5), which is not the robot's. --compute-measured keeps the measured time.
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

from quadcal.calibration.stance import StanceKinematics
from quadcal.calibration.truth import mass_truth
from quadcal.model.kinematics import RobotKinematics
from quadcal.profile import Payload, load_profile
from quadcal.runfile import load_runfile

PROFILE = "a1_rw"
COM_RUNFILE = Path(__file__).resolve().parent.parent / "commands" / "calibrate_com_montecarlo.yaml"
MASS_KG, X_M, Y_M, Z_M = (2.0, 3.5), (-0.12, 0.12), (-0.09, 0.09), (0.06, 0.10)
MIN_BELIEF_ERROR = 0.10
COM_BOUNDS_MM = (-40.0, 40.0)  # these payloads shift the CoM up to ~25 mm, past calibrate-com's default ±25
COMPUTE_FIXED_MS = 0.5  # about the median step of these commands here at load ≤ 2 (excite-inertia: 0.45 ms)


def belief_error(payload: list[float]) -> dict[str, float]:
    """Per axis believed/true − 1 of the composite inertia in the stand pose with this payload."""
    source = load_profile(PROFILE)
    kin = RobotKinematics(source.profile)
    q = StanceKinematics(kin, source.profile).q_stand_rad
    believed = np.diag(kin.composite_inertia_base(q))
    simulated = source.with_payloads((Payload(mass_kg=payload[0], pos_in_base_m=tuple(payload[1:])),)).profile
    true = np.diag(mass_truth(simulated, q).inertia_about_com_kgm2)
    return {a: float(b / t - 1.0) for a, b, t in zip("xyz", believed, true)}


def qualifying_payloads(first_seed: int, runs: int) -> list[tuple[int, list[float], dict[str, float]]]:
    out, seed = [], first_seed
    while len(out) < runs:
        rng = np.random.default_rng(seed)
        payload = [round(float(rng.uniform(*r)), 4) for r in (MASS_KG, X_M, Y_M, Z_M)]
        errors = belief_error(payload)
        if max(abs(e) for e in errors.values()) >= MIN_BELIEF_ERROR:
            out.append((seed, payload, errors))
        seed += 1
    return out


def _quadcal(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "quadcal", *args], capture_output=True, text=True,
                          stdin=subprocess.DEVNULL)


def simulated_profile(out_root: Path, measured: bool) -> str:
    """The profile the runs start from: a1_rw, with the fixed compute time unless `measured`."""
    if measured:
        return PROFILE
    path = out_root / "a1_rw_fixed_compute.yaml"
    path.write_text(f"inherits: {PROFILE}\nname: {PROFILE}_fixed_compute\nsimulation:\n"
                    f"  timing: {{compute: fixed_ms, compute_fixed_ms: {COMPUTE_FIXED_MS}}}\n")
    return str(path)


def run_one(seed: int, payload: list[float], out_root: Path, sim: str, calibrate_com: bool, start: str) -> dict:
    profile = start
    row: dict = {"seed": seed, "payload": payload}
    t0 = time.perf_counter()
    common = ["--sim", sim, "--seed", str(seed), "--sim-payload", *map(str, payload), "--quiet"]
    if calibrate_com:
        com = out_root / f"com_{seed:03d}"
        params = load_runfile(COM_RUNFILE).params
        options = [x for k, v in params.items() for x in (f"--{k.replace('_', '-')}", str(v))]
        proc = _quadcal("calibrate-com", "--profile", start, "--out", str(com), *common, *options,
                        "--bounds-mm", *map(str, COM_BOUNDS_MM))
        if proc.returncode != 0:
            row["failure"] = "calibrate-com: " + (proc.stderr.strip().splitlines() or ["no output"])[-1]
            print(f"seed {seed:3d} payload {payload}: {row['failure']}", file=sys.stderr)
            return row
        profile = str(com / "calibrated_profile.yaml")
    proc = _quadcal("excite-inertia", "--profile", profile, "--out", str(out_root / f"inertia_{seed:03d}"),
                    "--json", *common)
    row["process_wall_s"] = time.perf_counter() - t0
    try:
        row.update(json.loads(proc.stdout)["metrics"])
    except (json.JSONDecodeError, KeyError):
        row["failure"] = "excite-inertia: " + (proc.stderr.strip().splitlines() or ["no output"])[-1]
    errors = row.get("inertia_error_frac") or {}
    print(f"seed {seed:3d} payload {payload}: " + (", ".join(f"{a} {100 * e:+.1f} %" for a, e in errors.items())
                                                   or row.get("failure", "?"))
          + f"  ({row.get('process_wall_s', 0.0):.0f} s)", file=sys.stderr)
    return row


def axis_stats(rows: list[dict], axis: str) -> dict:
    est = np.array([r["inertia_error_frac"][axis] for r in rows])
    bel = np.array([r["believed_error_frac"][axis] for r in rows])
    return {"estimate_error_pct": {"max_abs": float(100 * np.abs(est).max()), "mean": float(100 * est.mean()),
                                   "p95_abs": float(100 * np.percentile(np.abs(est), 95))},
            "believed_error_pct": {"min_abs": float(100 * np.abs(bel).min()), "mean": float(100 * bel.mean())},
            "within_5pct": int(np.sum(np.abs(est) <= 0.05)),
            "beats_belief": int(np.sum(np.abs(est) < np.abs(bel))),
            "truth_in_interval95": float(np.mean([r["inertia_true_in_interval"][axis] for r in rows])),
            "interval95_half_pct_median": float(100 * np.median(
                [(r["inertia_interval95_kgm2"][axis][1] - r["inertia_interval95_kgm2"][axis][0]) / 2
                 / r["inertia_true_kgm2"][axis] for r in rows]))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--first-seed", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None, help="keep the runs here (default: a temporary folder)")
    parser.add_argument("--sim", choices=("realistic", "ideal"), default="realistic")
    parser.add_argument("--no-calibrate-com", action="store_true", help="start from the profile's CoM")
    parser.add_argument("--compute-measured", action="store_true", help="charge the measured compute time")
    args = parser.parse_args()
    draws = qualifying_payloads(args.first_seed, args.runs)
    with tempfile.TemporaryDirectory() as tmp:
        out_root = args.out or Path(tmp)
        out_root.mkdir(parents=True, exist_ok=True)
        start = simulated_profile(out_root, args.compute_measured)
        with ThreadPoolExecutor(max_workers=args.workers) as pool:
            rows = list(pool.map(lambda d: run_one(d[0], d[1], out_root, args.sim, not args.no_calibrate_com,
                                                   start), draws))
    ok = [r for r in rows if not r.get("failure") and r.get("inertia_error_frac")]
    result = {
        "runs": len(rows), "completed": len(ok), "sim": args.sim, "calibrate_com_first": not args.no_calibrate_com,
        "compute": "measured" if args.compute_measured else f"fixed {COMPUTE_FIXED_MS} ms",
        "failures": [{"seed": r["seed"], "failure": r["failure"]} for r in rows if r.get("failure")],
        "per_axis": {a: axis_stats(ok, a) for a in "xyz"} if ok else None,
        "all_axes_within_5pct_and_beat_belief": int(sum(
            all(abs(r["inertia_error_frac"][a]) <= 0.05 and r["inertia_gain_over_belief_frac"][a] > 0 for a in "xyz")
            for r in ok)),
        "runs_detail": [{"seed": s, "payload": p, "believed_error_pct": {a: 100 * e for a, e in errs.items()},
                         **{k: r.get(k) for k in ("inertia_error_frac", "inertia_true_in_interval", "fit_r2",
                                                  "failure")}}
                        for (s, p, errs), r in zip(draws, rows)],
        "workers": args.workers,
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
