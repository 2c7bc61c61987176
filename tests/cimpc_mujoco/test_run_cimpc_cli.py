"""`quadcal run-cimpc` end to end: a short run of each policy on MuJoCo, the centroidal model as a backend,
making a reference and running it, and the refusal of a reference made for another robot."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from quadcal.cli.main import main
from quadcal.record.summarize import summarize

RUN_FILES = ("run.mcap", "summary.json", "report.md", "foot_heights.png", "normal_forces.png", "solve_times.png")
COMMON_METRICS = ("fell", "distance_m", "tracking_error", "solve_ms", "newton_iters_mean", "ip_failures",
                  "budget_overruns")


def _run(capsys, *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as info:
        main(["run-cimpc", *args])
    captured = capsys.readouterr()
    return info.value.code, captured.out, captured.err


def _policy_solve_s(log_path: Path) -> float:
    """The policy's logged solve times, summed (read with the mcap library, not quadcal's reader)."""
    from mcap.reader import make_reader

    with open(log_path, "rb") as f:
        return 1e-3 * sum(json.loads(m.data)["solve_ms"] for _, _, m in make_reader(f).iter_messages(["/cimpc"]))


def _summary(capsys, out_dir: Path, *args: str) -> dict:
    wall0_s = time.perf_counter()
    code, out, err = _run(capsys, *args, "--out", str(out_dir), "--json")
    command_wall_s = time.perf_counter() - wall0_s
    assert code == 0, err
    summary = json.loads(out)
    for name in RUN_FILES:
        assert (out_dir / name).is_file(), name
    assert json.loads((out_dir / "summary.json").read_text()) == summary
    metrics = summary["metrics"]
    for key in COMMON_METRICS:
        assert key in metrics, key
    assert set(metrics["tracking_error"]) == {"body_position_m", "orientation_rad", "feet_m"}
    assert set(metrics["solve_ms"]) == {"median", "p99", "max"}
    # simulated time over a loop that took less than the whole command and at least its policy solves
    sim_s = summary["duration_s"]
    assert sim_s / command_wall_s <= summary["realtime_factor"] <= sim_s / _policy_solve_s(out_dir / "run.mcap")
    assert not metrics["fell"] and metrics["ip_failures"] == 0
    return summary


@pytest.mark.parametrize("policy, extra", [
    ("trot", ()), ("stand", ()), ("box-climb", ("front_feet_on_box", "com_forward_m")),
    ("wall-lean", ("feet_on_wall", "com_shift_m"))])
def test_each_policy_runs_briefly_on_the_realistic_robot(capsys, tmp_path, policy, extra) -> None:
    # Issue 17 regression: cancelling the belief model's joint damping (1 N·m·s/rad, the realistic joints have
    # 0.01) drove a trot's swing leg past its speed limit within 0.1 s, and odometry from swinging feet read as
    # loaded sank the height estimate until the policy jumped the robot; wall-clock plan delays and dropped
    # commands (the host's load) toppled the stand. Each ended in a safety stop (exit 1) within the second.
    summary = _summary(capsys, tmp_path, "--policy", policy, "--duration", "1")
    assert summary["backend"] == "mujoco" and summary["profile"] == "a1"
    assert summary["sim"]["sim"] == "realistic" and summary["sim"]["timing"]["compute"] == "measured"
    assert summary["safety_stop"] is None
    assert summary["ticks"] in (1000, 1001) and summary["metrics"]["policy_ticks"] in (20, 21)  # 1 s at 1 kHz, 20 Hz
    for key in extra:
        assert key in summary["metrics"]
    assert summary["metrics"]["tracking_error"]["body_position_m"] < 0.05


def test_centroidal_backend_writes_the_same_run_folder_and_absorbs_a_push(capsys, tmp_path) -> None:
    # 40 N for one step h = 0.05 s (2 N·s); the same push for 0.1 s tips the centroidal trot over
    summary = _summary(capsys, tmp_path, "--backend", "centroidal", "--policy", "trot", "--duration", "2",
                       "--push-n", "40", "--push-at-s", "0.5", "--push-duration-s", "0.05")
    assert summary["backend"] == "centroidal" and summary["ticks"] == 40
    assert summary["metrics"]["tracking_error"]["body_position_m"] < 0.05
    log = summarize(tmp_path / "run.mcap")
    topics = {t.name: t.count for t in log.topics}
    assert topics["/cimpc"] == 40 and topics["/centroidal"] == 40
    assert log.metrics["fell"] is False and log.run["backend"] == "centroidal"


def test_a_made_reference_is_stored_and_runs_by_path(capsys, tmp_path) -> None:
    base = tmp_path / "refs" / "my_stand"
    code, out, err = _run(capsys, "--make-reference", "stand", "--out-reference", str(base), "--json")
    assert code == 0, err
    made = json.loads(out)
    assert made["reference"] == "stand" and made["feasibility"]["max_complementarity"] < 1e-6
    assert base.with_suffix(".npz").is_file() and base.with_suffix(".json").is_file()
    summary = _summary(capsys, tmp_path / "run", "--policy", "stand", "--reference", str(base),
                       "--backend", "centroidal", "--duration", "0.5")
    assert summary["metrics"]["reference"] == "stand"


def test_a_reference_for_another_robot_is_refused(capsys, tmp_path) -> None:
    code, _, err = _run(capsys, "--profile", "a1_rw", "--policy", "stand", "--backend", "centroidal",
                        "--out", str(tmp_path))
    assert code == 2
    assert "made for a body of" in err and "--make-reference" in err and "Traceback" not in err
