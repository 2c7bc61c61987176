"""Sweeps: the points a sweep section makes, a local sweep with a failing point, reruns, and Dask."""

from __future__ import annotations

import csv
import json
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from quadcal.errors import InputError
from quadcal.record.reader import read_log
from quadcal.runfile import load_runfile
from quadcal.sweep import draw, execute, parse_sweep, plan

Cli = Callable[..., tuple[int, str, str]]
# Two short drops (0.2 m) and two points the drop test refuses (5 m): 4 runs, 2 of them failing fast. On the
# realistic robot with the compute time charged as none, so that the same point gives the same run anywhere.
REPRODUCIBLE_PROFILE = "inherits: a1_rw\nname: a1_rw_reproducible\nsimulation:\n  timing: {compute: none}\n"
SWEEP = """\
command: drop-test
profile: reproducible.yaml
params: {height: 0.2}
sweep:
  grid: {height: [0.2, 5.0]}
  seeds: 2
  random: {pitch: [0.2, 0.5]}
  metrics: [touchdown_attitude_error_rad.norm, fall_time_s, wheel_speed_max_rpm]
"""


def _runfile(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "sweep.yaml"
    path.write_text(text)
    (tmp_path / "reproducible.yaml").write_text(REPRODUCIBLE_PROFILE)
    return path


def test_points_are_the_grid_times_the_seeds(tmp_path: Path) -> None:
    runfile = load_runfile(_runfile(tmp_path, "command: drop-test\nparams: {pitch: 0.1}\nsweep:\n"
                                              "  grid: {height: [0.2, 0.3], no_wheels: [false, true]}\n  seeds: 3\n"
                                              "  random: {roll: [-0.1, 0.1]}\n"))
    tasks = plan(runfile, parse_sweep(runfile), tmp_path / "out")
    assert len(tasks) == 12 and len({t.name for t in tasks}) == 12
    assert [t.values["seed"] for t in tasks[:3]] == [0, 1, 2]
    assert {t.values["roll"] for t in tasks if t.values["seed"] == 1} == {draw({"roll": [-0.1, 0.1]}, 1)["roll"]}
    assert all(t.invocation["params"]["pitch"] == 0.1 for t in tasks)
    assert [t.name for t in plan(runfile, parse_sweep(runfile), tmp_path / "out")] == [t.name for t in tasks]
    assert "height=0.2" in tasks[0].assignments and "no_wheels=false" in tasks[0].assignments


def test_draws_depend_on_the_seed_alone() -> None:
    spec = {"pitch": [0.2, 0.5], "speed": [[0.1, 0.3], 0.0, [-0.2, 0.2]]}
    assert draw(spec, 7) == draw(spec, 7) != draw(spec, 8)
    first = draw(spec, 7)
    assert 0.2 <= first["pitch"] <= 0.5 and first["speed"][1] == 0.0 and 0.1 <= first["speed"][0] <= 0.3


@pytest.mark.parametrize("section, needle", [
    ("{grid: {height: 0.2}}", "sweep.grid: expected a mapping of parameter -> non-empty list"),
    ("{random: {pitch: [0.5, 0.2]}}", "sweep.random.pitch: expected [low, high] with low ≤ high"),
    ("{seeds: 0}", "sweep.seeds: expected a whole number ≥ 1"),
    ("{seed: 3}", "sweep.seed: unknown key (did you mean 'seeds'?)"),
    ("{grid: {pitch: [0.1]}, random: {pitch: [0, 1]}}", "pitch: in both grid and random"),
])
def test_bad_sweep_section(tmp_path: Path, section: str, needle: str) -> None:
    runfile = load_runfile(_runfile(tmp_path, f"command: drop-test\nsweep: {section}\n"))
    with pytest.raises(InputError) as info:
        parse_sweep(runfile)
    assert needle in str(info.value)


def test_bad_value_type_stops_the_sweep_before_running(tmp_path: Path, quadcal: Cli) -> None:
    path = _runfile(tmp_path, "command: drop-test\nsweep:\n  grid: {height: [0.2, tall]}\n")
    code, _, err = quadcal("sweep", str(path), "--out", str(tmp_path / "out"))
    assert code == 2 and "params.height: Invalid value for '--height': 'tall'" in err
    assert not (tmp_path / "out").exists()


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict]:
    root = tmp_path_factory.mktemp("sweep")
    path = _runfile(root, SWEEP)
    report = _sweep(path, root / "local", "--workers", "2")
    return path, root / "local", report


def _sweep(path: Path, out: Path, *options: str) -> dict:
    from quadcal.cli.main import main

    with pytest.raises(SystemExit) as exit_info:
        main(["sweep", str(path), "--out", str(out), "--json", *options])
    assert exit_info.value.code == 1  # the two 5 m points fail
    return json.loads((out / "sweep.json").read_text())


def test_failed_runs_are_recorded_and_the_sweep_goes_on(local_sweep: tuple[Path, Path, dict]) -> None:
    _, out, report = local_sweep
    assert (report["runs"], report["ran"], report["failed"]) == (4, 4, 2)
    rows = {row["run"]: row for row in report["rows"]}
    for row in rows.values():
        if row["height"] == 5.0:
            assert row["status"] == "failed" and "--height: expected a number in [0.05, 3] m" in row["error"]
        else:
            assert row["status"] == "ok" and row["fall_time_s"] > 0
            assert (out / "runs" / row["run"] / "run.mcap").is_file()
    with open(out / "sweep.csv") as f:
        table = list(csv.DictReader(f))
    assert [r["run"] for r in table] == [r["run"] for r in report["rows"]]
    assert "touchdown_attitude_error_rad.norm" in table[0]
    assert "| status |" in (out / "sweep.md").read_text().splitlines()[2]
    assert (out / "sweep.png").is_file()


def test_rerun_keeps_complete_runs(local_sweep: tuple[Path, Path, dict]) -> None:
    path, out, first = local_sweep
    ok = [r["run"] for r in first["rows"] if r["status"] == "ok"]
    stamps = {name: (out / "runs" / name / "summary.json").stat().st_mtime_ns for name in ok}
    again = _sweep(path, out)
    assert (again["kept"], again["ran"]) == (2, 2)  # the failed points are tried again
    assert {name: (out / "runs" / name / "summary.json").stat().st_mtime_ns for name in ok} == stamps
    assert again["rows"] == first["rows"]


def test_dask_cluster_gives_the_local_results(local_sweep: tuple[Path, Path, dict], tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    path, _, local = local_sweep
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp",
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        remote = _sweep(path, tmp_path / "dask", "--scheduler", cluster.scheduler_address)
    assert remote["ran"] == 4
    assert remote["rows"] == local["rows"]


def test_scheduler_without_dask_is_one_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(InputError, match=r"--scheduler needs Dask: pip install 'quadcal\[cluster\]'"):
        list(execute([], 1, "tcp://127.0.0.1:8786"))


def test_point_logs_name_no_folder_of_this_machine(local_sweep: tuple[Path, Path, dict]) -> None:
    """Each point runs in its folder with relative paths: its log (command line, run file) moves with the sweep."""
    path, out, report = local_sweep
    for name in (row["run"] for row in report["rows"] if row["status"] == "ok"):
        metadata = read_log(out / "runs" / name / "run.mcap").metadata
        assert not [k for section in metadata.values() for k, v in section.items() if str(out.parent) in v]
        runfile = metadata["runfile"]["path"]
        assert (out / "runs" / name / runfile).resolve() == path.resolve()
        assert metadata["run"]["command_line"].endswith(" --out . --overwrite --json")


def test_a_point_a_killed_run_left_is_run_again_over_its_log(local_sweep: tuple[Path, Path, dict]) -> None:
    """A point folder with a log but no summary (its run was killed) is not complete: the sweep runs it again,
    replacing that log (the run folder's --overwrite), and keeps the other complete points."""
    path, out, first = local_sweep
    ok = [r["run"] for r in first["rows"] if r["status"] == "ok"]
    killed = out / "runs" / ok[0]
    (killed / "summary.json").unlink()
    (killed / "run.mcap").write_bytes(b"\x89MCAP0\r\n")  # what a run killed at once leaves
    again = _sweep(path, out)
    rows = {row["run"]: row for row in again["rows"]}
    assert (again["kept"], again["ran"]) == (1, 3) and rows[ok[0]]["status"] == "ok"
    assert (killed / "run.mcap").stat().st_size > 1000 and (killed / "summary.json").is_file()
