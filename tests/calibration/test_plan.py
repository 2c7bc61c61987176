"""`--plan` of the three calibration commands against what a run of the same parameters logs: the plan's steps
(number of probes, poses, averaged stances, excitations, in order) match the run's /events, and its duration the
run's. `--plan` opens no backend: it works without MuJoCo being asked for anything, and with --backend hardware
(no robot on this machine)."""

from __future__ import annotations

import json
import re

import pytest

from quadcal.cli.main import main
from quadcal.record.reader import iter_messages


def _run(capsys, *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as info:
        main(list(args))
    captured = capsys.readouterr()
    return info.value.code, captured.out, captured.err


def _plan(capsys, *args: str) -> dict:
    code, out, err = _run(capsys, *args, "--plan", "--json")
    assert code == 0, err
    return json.loads(out)


def _events(run_dir) -> list[str]:
    return [m["message"] for _, _, m in iter_messages(run_dir / "run.mcap", {"/events"})]


def test_plan_opens_no_backend(capsys):
    """On hardware a run would first ask to drive the robot (or fail to reach it); the plan does neither."""
    code, out, err = _run(capsys, "calibrate-feet", "--backend", "hardware", "--plan")
    assert code == 0, err
    assert out.startswith("calibrate-feet plan for profile a1_rw: nothing moves and no backend is opened.")
    assert err == ""


def test_bad_plan_parameters_are_usage_errors(capsys):
    code, _, err = _run(capsys, "calibrate-com", "--profile", "a1", "--verify", "--plan")
    assert code == 2 and "needs them" in err


def test_excite_inertia_plan_matches_a_run(capsys, tmp_path):
    args = ("excite-inertia", "--sim", "ideal", "--axis", "x", "--axis", "z", "--cycles", "4")
    plan = _plan(capsys, *args)
    excitations = [s["what"].split(":")[0] for s in plan["steps"] if s["what"].startswith("excite")]
    assert excitations == ["excite x at 4 Hz", "excite z at 4 Hz"]
    # 1 s stand, then per axis 4 periods at 4 Hz and 0.4 s back: 1 + 2 × (1 + 0.4)
    assert plan["duration_s"] == pytest.approx(3.8, abs=1e-9) == plan["max_duration_s"]
    code, stdout, err = _run(capsys, *args, "--out", str(tmp_path / "run"), "--json", "--quiet")
    assert code == 0, err
    summary = json.loads(stdout)
    assert [e.removesuffix(" with the legs") for e in _events(tmp_path / "run")] == excitations
    # each step ends at the first 1 ms control tick at or after its planned end: up to a tick late per step
    assert plan["duration_s"] <= summary["duration_s"] <= plan["duration_s"] + 0.001 * len(plan["steps"])


def test_calibrate_feet_plan_matches_a_run(capsys, tmp_path):
    args = ("calibrate-feet", "--sim", "ideal", "--average-s", "0.2")
    plan = _plan(capsys, *args)
    averaged = [s["what"].removeprefix("average the raw readings: ") for s in plan["steps"]
                if s["what"].startswith("average")]
    assert averaged == ["four feet", "FR lifted", "FL lifted", "RR lifted", "RL lifted", "four feet again"]
    code, stdout, err = _run(capsys, *args, "--out", str(tmp_path / "run"), "--json", "--quiet")
    assert code == 0, err
    summary = json.loads(stdout)
    logged = [e.split(": raw ")[0] for e in _events(tmp_path / "run") if ": raw " in e]
    assert logged == averaged and summary["metrics"]["stances"] == len(averaged)
    assert plan["duration_s"] <= summary["duration_s"] <= plan["duration_s"] + 0.001 * len(plan["steps"])


def test_calibrate_com_plan_matches_a_run(capsys, tmp_path):
    args = ("calibrate-com", "--sim", "ideal", "--sim-payload", "1", "-0.03", "0.02", "0.02", "--tolerance-mm", "6",
            "--bounds-mm", "-24", "24", "--t-thres", "0.3", "--tilt-deg", "8")
    plan = _plan(capsys, *args)
    lines = {s["what"].split(",")[0]: s["repeat"] for s in plan["steps"] if s["what"].startswith("line")}
    assert lines == {"line FR-RL": 3, "line FL-RR": 3}  # ⌈log₂(48 / 6)⌉ a line
    poses = [s["what"].split(" — ")[0] for s in plan["steps"] if s["what"].startswith("height pose")]
    assert [p.split(":")[0] for p in poses] == [f"height pose {k}/9" for k in range(1, 10)]
    code, stdout, err = _run(capsys, *args, "--out", str(tmp_path / "run"), "--json", "--quiet")
    assert code == 0, err
    summary = json.loads(stdout)
    events = _events(tmp_path / "run")
    probes = [re.match(r"line (\S+) probe (\d+)/(\d+) at x_m", e) for e in events]
    probes = [m.groups() for m in probes if m]
    assert probes == [(line, str(k), "3") for line in ("FR-RL", "FL-RR") for k in (1, 2, 3)]
    assert summary["metrics"]["iterations"] == {name.removeprefix("line "): n for name, n in lines.items()}
    assert [e for e in events if e.startswith("height pose")] == poses  # names and angles
    # every probe's wait ends at t_thres at the latest, or earlier once the robot has clearly tipped
    waits_s = 6 * 0.3
    assert plan["duration_s"] - waits_s - 0.05 <= summary["duration_s"] <= plan["max_duration_s"]
