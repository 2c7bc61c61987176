"""Every headline experiment on the ideal and the realistic simulator, side by side on the same seeds; prints JSON.

Each case is one of the shipped run files in commands/ (or a small one written here), swept with `sim: [ideal,
realistic]` added to its grid, through `quadcal sweep` (so each point is the same `quadcal run` a user makes). For
every grid point without the seed, each reported value is the single run's value, or with several seeds
{min, median, max} over them (booleans: how many of the seeds were true). Values are read from each run's
summary.json: `metrics.*`, `timing.*` (deadline misses, dropped commands, compute time) and `realtime_factor`.

    python benchmarks/sim_realism.py [--cases drop,trot,...] [--seeds N] [--workers 2] [--out DIR] [--markdown]

--markdown prints the same as tables, ideal and realistic side by side, instead of JSON.

--seeds caps the seeds of cases that sweep seeds (the beam walk, the CoM Monte Carlo, the impulse sweep).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from quadcal import yaml_text
from quadcal.resources import data_root

COMMANDS = data_root() / "commands"
TIMING = ("timing.deadline_misses", "timing.commands_dropped", "timing.compute_ms_median", "timing.compute_ms_p99")

# name -> (run file in commands/ or an inline run file, extra grid, values to report)
CASES: dict[str, tuple[str | dict[str, Any], dict[str, list[Any]], tuple[str, ...]]] = {
    "drop_pitch": ("drop_test_pitch.yaml", {}, (
        "metrics.fraction_of_limit.pitch", "metrics.touchdown_attitude_error_rad.pitch", "metrics.fall_time_s",
        *TIMING)),
    "drop_roll": ("drop_test_roll.yaml", {}, (
        "metrics.fraction_of_limit.roll", "metrics.touchdown_attitude_error_rad.roll", "metrics.fall_time_s",
        *TIMING)),
    "trot": ("run_mpc_trot.yaml", {"no_wheels": [False, True]}, (
        "metrics.fell", "metrics.mean_speed_error_mps", "metrics.distance_m", "metrics.rms_attitude_error_rad",
        "metrics.mpc_tick_ms.p99", "realtime_factor", *TIMING)),
    # four of the file's forces and three of its held-out seeds: 48 runs instead of the file's 180
    "impulse": ("run_mpc_impulse_sweep.yaml", {"push_n": [350, 450, 550, 650], "seed": [10, 11, 12]}, (
        "metrics.fell", "safety_stop", "metrics.peak_roll_error_rad", "timing.deadline_misses")),
    "beam": ("beam_walk_seeds.yaml", {"com_error_mm": [0]}, (
        "metrics.completed", "metrics.fell", "metrics.distance_m", "metrics.max_roll_error_rad",
        "metrics.min_foot_distance_m", "metrics.foot_outside_top_s", "timing.deadline_misses")),
    "calibrate_com": ("calibrate_com_montecarlo.yaml", {}, (
        "metrics.com_error_mm.planar", "metrics.com_error_mm.z", "metrics.com_true_in_interval", "metrics.probes",
        "timing.deadline_misses")),
    "excite_inertia": ({"command": "excite-inertia", "profile": "a1_rw", "params": {}}, {}, (
        "metrics.inertia_error_pct", "timing.deadline_misses")),
    "cimpc": ("run_cimpc_trot.yaml", {"policy": ["trot", "box-climb", "wall-lean"]}, (
        "metrics.fell", "metrics.distance_m", "metrics.solve_ms.median", "timing.deadline_misses",
        "timing.commands_dropped")),
}


def _sweep_file(case: str, out: Path, seeds_cap: int | None) -> tuple[Path, list[str]]:
    """The case's run file with `sim` in its grid, written into `out`; and the grid's keys."""
    source, grid_extra, _ = CASES[case]
    if isinstance(source, str):
        data = dict(yaml_text.load((COMMANDS / source).read_text(), str(COMMANDS / source)))
    else:
        data = dict(source)
    sweep = dict(data.get("sweep") or {})
    grid = dict(sweep.get("grid") or {})
    grid.update(grid_extra)
    grid["sim"] = ["ideal", "realistic"]
    sweep["grid"] = grid
    if seeds_cap is not None and sweep.get("seeds"):
        sweep["seeds"] = min(int(sweep["seeds"]), seeds_cap)
    sweep.pop("metrics", None)
    data["sweep"] = sweep
    path = out / f"{case}.yaml"
    path.write_text(json.dumps(data, indent=2) + "\n")  # JSON is YAML
    return path, [key for key in grid if key != "seed"]


def _get(summary: dict[str, Any], dotted: str) -> Any:
    value: Any = summary
    for key in dotted.split("."):
        if not isinstance(value, dict) or key not in value:
            return None
        value = value[key]
    return value


def _aggregate(values: list[Any]) -> Any:
    if len(values) == 1:
        return values[0]
    if all(isinstance(v, bool) for v in values):
        return {"true": sum(values), "of": len(values)}
    numbers = [v for v in values if isinstance(v, (int, float)) and not isinstance(v, bool)]
    if len(numbers) == len(values):
        return {"min": min(numbers), "median": statistics.median(numbers), "max": max(numbers)}
    return values


def run_case(case: str, out: Path, workers: int, seeds_cap: int | None) -> dict[str, Any]:
    sweep_dir = out / case
    sweep_dir.mkdir(parents=True, exist_ok=True)
    path, grid_keys = _sweep_file(case, out, seeds_cap)
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "quadcal", "sweep", str(path), "--workers", str(workers),
                           "--out", str(sweep_dir), "--json"], capture_output=True, text=True)
    groups: dict[str, dict[str, list[Any]]] = {}
    for point in sorted(sweep_dir.glob("runs/*/point.json")):
        summary_path = point.parent / "summary.json"
        if not summary_path.exists():
            continue
        params = json.loads(point.read_text())["params"]
        key = json.dumps({k: params.get(k) for k in grid_keys}, sort_keys=True)
        summary = json.loads(summary_path.read_text())
        bucket = groups.setdefault(key, {})
        for name in CASES[case][2]:
            bucket.setdefault(name, []).append(_get(summary, name))
    return {"sweep_exit_code": proc.returncode, "wall_s": round(time.monotonic() - t0, 1),
            "points": [{"values": json.loads(key), **{name: _aggregate(v) for name, v in bucket.items()}}
                       for key, bucket in groups.items()]}


def _cell(value: Any) -> str:
    if isinstance(value, dict) and "of" in value:
        return f"{value['true']}/{value['of']}"
    if isinstance(value, dict) and "median" in value:
        return f"{_cell(value['median'])} ({_cell(value['min'])}–{_cell(value['max'])})"
    if isinstance(value, bool) or value is None:
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def markdown(results: dict[str, Any]) -> str:
    """Per case, one row per grid point (without sim) and value: ideal | realistic."""
    lines = []
    for case, result in results.items():
        lines += [f"### {case} (sweep exit {result['sweep_exit_code']}, {result['wall_s']} s)", "",
                  "| point | value | ideal | realistic |", "|---|---|---|---|"]
        by_point: dict[str, dict[str, dict[str, Any]]] = {}
        for point in result["points"]:
            values = dict(point["values"])
            sim = values.pop("sim")
            label = ", ".join(f"{k}={v}" for k, v in values.items()) or "-"
            by_point.setdefault(label, {})[sim] = {k: v for k, v in point.items() if k != "values"}
        for label, sims in by_point.items():
            for name in CASES[case][2]:
                lines.append(f"| {label} | {name} | {_cell(sims.get('ideal', {}).get(name))} | "
                             f"{_cell(sims.get('realistic', {}).get(name))} |")
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default=",".join(CASES), help=f"comma-separated, of: {', '.join(CASES)}")
    parser.add_argument("--seeds", type=int, default=None, help="cap on the seeds of seeded sweeps")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("logs/sim_realism"))
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args()
    cases = [c for c in args.cases.split(",") if c]
    unknown = set(cases) - set(CASES)
    if unknown:
        parser.error(f"unknown cases: {', '.join(sorted(unknown))}")
    args.out.mkdir(parents=True, exist_ok=True)
    results = {case: run_case(case, args.out, args.workers, args.seeds) for case in cases}
    if args.markdown:
        print(f"load {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs\n\n{markdown(results)}")
        return
    print(json.dumps({"machine": {"cpus": os.cpu_count(), "load_avg_1min": round(os.getloadavg()[0], 2)},
                      "cases": results}, indent=2))


if __name__ == "__main__":
    main()
