"""Sweeps: a grid and/or Monte Carlo over a run file's parameters and seeds, each point one `quadcal run`.

The run file's `sweep:` section:
    grid:    {param: [values...]}           cartesian product over the listed keys
    seeds:   N                              seed 0..N-1 for every grid point
    random:  {param: [low, high]}           uniform draw from the seed (same seed, same draw);
             {param: [[lo, hi], 0, ...]}    per component: a range or a fixed value
    metrics: [dotted.metric.name, ...]      the table's metric columns (default: every scalar metric)

Each point runs in its own process (`python -m quadcal run FILE --set ... --out DIR --json`), on a local
pool or on a Dask cluster, in its own folder named from its values and a hash of the whole invocation.
A folder whose summary.json exists and whose point.json matches is complete and is not run again; any
other point folder is run again with `--overwrite` (which leaves the sweep's point.json and stderr.txt).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import re
import subprocess
import sys
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadcal.errors import BackendError, InputError, brief
from quadcal.runfile import RunFile, did_you_mean

SWEEP_KEYS = ("grid", "seeds", "random", "metrics")
MAX_POINTS = 10_000  # runs in one sweep (each is a process of seconds to minutes)
RANDOM_DECIMALS = 6  # drawn values are rounded so names, tables and --set stay readable
SINGLE_THREADED = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@dataclass(frozen=True)
class SweepSpec:
    grid: dict[str, list[Any]]
    seeds: int | None
    random: dict[str, Any]
    metrics: tuple[str, ...]


@dataclass(frozen=True)
class RunTask:
    """One point, as a worker needs it (plain, picklable data)."""

    name: str
    values: dict[str, Any]
    runfile: str
    out_dir: str
    invocation: dict[str, Any]

    @property
    def assignments(self) -> tuple[str, ...]:
        return tuple(f"{key}={json.dumps(value)}" for key, value in self.values.items())


@dataclass
class RunResult:
    name: str
    status: str  # "ok" or "failed"
    ran: bool  # False when a complete earlier run was kept
    error: str | None = None
    summary: dict[str, Any] | None = field(default=None, repr=False)


def parse_sweep(runfile: RunFile) -> SweepSpec:
    """The checked `sweep:` section; errors name the file and the key."""
    where = f"{runfile.path}: sweep"
    section = runfile.sweep
    if not section:
        raise InputError(f"{where}: the run file has no sweep section (grid, seeds, random)")
    for key in section:
        if key not in SWEEP_KEYS:
            raise InputError(f"{where}.{str(key)[:60]}: unknown key{did_you_mean(str(key)[:60], SWEEP_KEYS)}")
    grid = section.get("grid") or {}
    random = section.get("random") or {}
    seeds = section.get("seeds")
    metrics = section.get("metrics") or []
    if not isinstance(grid, dict) or not all(isinstance(v, list) and v for v in grid.values()):
        raise InputError(f"{where}.grid: expected a mapping of parameter -> non-empty list of values")
    if not isinstance(random, dict):
        raise InputError(f"{where}.random: expected a mapping of parameter -> [low, high]")
    for key, spec in random.items():
        _check_range(spec, f"{where}.random.{str(key)[:60]}")
    both = set(grid) & set(random)
    if both:
        raise InputError(f"{where}: {sorted(map(str, both))[0][:60]}: in both grid and random")
    if seeds is not None and (isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1):
        raise InputError(f"{where}.seeds: expected a whole number ≥ 1, got {brief(seeds)}")
    if "seed" in grid and seeds is not None:
        raise InputError(f"{where}: seed: give either grid.seed or seeds, not both")
    if not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics):
        raise InputError(f"{where}.metrics: expected a list of dotted metric names")
    points = math.prod(len(values) for values in grid.values()) * (seeds or 1)
    if points > MAX_POINTS:
        raise InputError(f"{where}: {points} points, more than the cap of {MAX_POINTS} runs in one sweep")
    return SweepSpec(grid=dict(grid), seeds=seeds, random=dict(random), metrics=tuple(metrics))


def _check_range(spec: Any, where: str) -> None:
    if _is_range(spec):
        return
    per_component = isinstance(spec, list) and any(isinstance(c, list) for c in spec)
    if per_component and all(_is_range(c) or _is_number(c) for c in spec):
        return
    raise InputError(f"{where}: expected [low, high] with low ≤ high, or a list of such ranges and fixed numbers")


def _is_number(value: Any) -> bool:
    """A finite number (a draw from an infinite range has no value)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _is_range(value: Any) -> bool:
    return isinstance(value, list) and len(value) == 2 and all(map(_is_number, value)) and value[0] <= value[1]


def draw(random: dict[str, Any], seed: int) -> dict[str, Any]:
    """Uniform draws for every `random` key, in file order, from `seed` alone."""
    rng = np.random.default_rng(seed)

    def one(spec: Any) -> float:
        return round(float(rng.uniform(spec[0], spec[1])), RANDOM_DECIMALS)

    out: dict[str, Any] = {}
    for key, spec in random.items():
        out[key] = one(spec) if _is_range(spec) else [one(c) if isinstance(c, list) else c for c in spec]
    return out


def plan(runfile: RunFile, spec: SweepSpec, out_root: Path) -> list[RunTask]:
    """Every distinct point in a fixed order (grid in file order, then seeds), each with its own run folder."""
    seeds = list(range(spec.seeds)) if spec.seeds else [None]
    tasks = []
    names: set[str] = set()
    for combo in itertools.product(*spec.grid.values()):
        for seed in seeds:
            values = dict(zip(spec.grid, combo))
            draw_seed = seed if seed is not None else values.get("seed", runfile.params.get("seed", 0))
            values.update(draw(spec.random, draw_seed))
            if seed is not None:
                values["seed"] = seed
            invocation = {"command": runfile.command, "profile": runfile.profile, "backend": runfile.backend,
                          "params": {**runfile.params, **values}}
            name = run_name(values, invocation)
            if name in names:  # a value listed twice in the grid: one run
                continue
            names.add(name)
            tasks.append(RunTask(name=name, values=values, runfile=str(runfile.path.resolve()),
                                 out_dir=str((out_root / "runs" / name).resolve()), invocation=invocation))
    return tasks


def run_name(values: dict[str, Any], invocation: dict[str, Any]) -> str:
    """A folder name from the point's values plus a short hash of the whole invocation."""
    digest = hashlib.sha256(json.dumps(invocation, sort_keys=True).encode()).hexdigest()[:8]
    parts = [f"{key.replace('_', '-')}-{_short(value)}" for key, value in values.items()]
    return re.sub(r"[^A-Za-z0-9.,_-]", "", "_".join(parts + [digest]))


def _short(value: Any) -> str:
    if isinstance(value, list):
        return ",".join(map(_short, value))
    if isinstance(value, float):
        return f"{value:.4g}"
    return json.dumps(value) if isinstance(value, bool) else str(value)


def run_task(task: RunTask) -> RunResult:
    """Run one point in a child process unless its folder is already complete; never raises for a failed run."""
    out = Path(task.out_dir)
    if is_complete(out, task.invocation):
        return _result(task.name, out, ran=False, returncode=0, stderr="")
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").unlink(missing_ok=True)
    (out / "point.json").write_text(json.dumps(task.invocation, indent=2) + "\n")
    # The child runs in its folder and is given relative paths, so its log names no folder of this machine.
    argv = [sys.executable, "-m", "quadcal", "run", os.path.relpath(task.runfile, out)]
    for assignment in task.assignments:
        argv += ["--set", assignment]
    argv += ["--out", ".", "--overwrite", "--json"]  # an incomplete earlier run there is replaced
    proc = subprocess.run(argv, capture_output=True, text=True, env=_child_env(), stdin=subprocess.DEVNULL, cwd=out)
    (out / "stderr.txt").write_text(proc.stderr)
    return _result(task.name, out, ran=True, returncode=proc.returncode, stderr=proc.stderr)


def _child_env() -> dict[str, str]:
    """Single-threaded maths, and this quadcal first on the import path (the child starts in another folder,
    where neither a checkout's `python -m` nor a relative PYTHONPATH would find it)."""
    package_root = str(Path(__file__).resolve().parent.parent)
    path = os.pathsep.join(p for p in (package_root, os.environ.get("PYTHONPATH", "")) if p)
    return {**SINGLE_THREADED, **os.environ, "PYTHONPATH": path}


def is_complete(out: Path, invocation: dict[str, Any]) -> bool:
    """summary.json present (and not from an interrupted run) and point.json matching this invocation."""
    try:
        point = json.loads((out / "point.json").read_text())
        summary = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        return False
    return point == invocation and not summary.get("interrupted")


def _result(name: str, out: Path, *, ran: bool, returncode: int, stderr: str) -> RunResult:
    try:
        summary = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        summary = None
    lines = [line for line in stderr.splitlines() if line.strip()]
    if summary is not None and summary.get("safety_stop"):
        return RunResult(name, "failed", ran, f"safety stop: {summary['safety_stop']}", summary)
    if returncode == 0 and summary is not None:
        return RunResult(name, "ok", ran, None, summary)
    error = lines[-1].removeprefix("quadcal: error: ") if lines else f"exit code {returncode}"
    return RunResult(name, "failed", ran, error, summary)


def execute(tasks: list[RunTask], workers: int, scheduler: str | None = None) -> Iterator[RunResult]:
    """Results as runs finish: on `workers` local processes, or on the Dask scheduler at `scheduler`."""
    if scheduler is not None:
        yield from _execute_dask(tasks, scheduler)
        return
    with ThreadPoolExecutor(max_workers=workers) as pool:  # each thread waits on one child process
        for future in as_completed([pool.submit(run_task, task) for task in tasks]):
            yield future.result()


def _execute_dask(tasks: list[RunTask], scheduler: str) -> Iterator[RunResult]:
    try:
        from distributed import Client, as_completed as dask_completed
    except ImportError:
        raise InputError("--scheduler needs Dask: pip install 'quadcal[cluster]'") from None
    try:
        client = Client(scheduler, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise BackendError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({exc})") from None
    with client:
        for future in dask_completed(client.map(run_task, tasks, pure=False)):
            yield future.result()
