"""The drop test end to end: CLI runs with and without wheels on the ideal plant and one on the realistic robot,
the run folder, the metrics (the fraction against the true attitude the log's /truth holds, read with the mcap
library, and the saturation against its commands), input errors, and `quadcal log summarize` on the log it wrote.
The bounds themselves are checked against a simulated gyrostat in tests/control/test_attitude_bang_bang.py."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from quadcal.cli.main import cli
from quadcal.experiments.drop_test import GRAVITY_M_S2, free_end_limit_rad, rest_to_rest_limit_rad

METRIC_KEYS = ("fall_time_s", "initial_attitude_rad", "touchdown_attitude_error_rad", "touchdown_rate_rad_s",
               "free_end_limit_rad", "rest_to_rest_limit_rad", "fraction_of_limit", "wheel_speed_max_rpm",
               "wheel_torque_saturation_frac", "attitude_controller_ms", "attitude_controller_cpu_ms",
               "estimated_touchdown_attitude_error_rad")
IDEAL = ("--sim", "ideal")


# --- CLI runs -----------------------------------------------------------------------------------------
def _run(tmp_path_factory, name, *args):
    out = tmp_path_factory.mktemp(name) / "run"
    result = CliRunner().invoke(cli, ["drop-test", "--out", str(out), "--json", *args])
    assert result.exit_code == 0, (result.output, result.exception)
    return out, json.loads(result.stdout)


@pytest.fixture(scope="module")
def pitch_run(tmp_path_factory):
    return _run(tmp_path_factory, "pitch", *IDEAL)


@pytest.fixture(scope="module")
def roll_run(tmp_path_factory):
    return _run(tmp_path_factory, "roll", *IDEAL, "--roll", "0.6", "--pitch", "0")


@pytest.fixture(scope="module")
def baseline_run(tmp_path_factory):
    return _run(tmp_path_factory, "baseline", *IDEAL, "--no-wheels")


def test_run_folder_contents(pitch_run):
    out, summary = pitch_run
    for name in ("run.mcap", "summary.json", "report.md", "drop_test.png"):
        assert (out / name).is_file(), name
    assert (out / "drop_test.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((out / "summary.json").read_text()) == summary
    report = (out / "report.md").read_text()
    assert "drop-test" in report and "fraction" in report and "drop_test.png" in report
    assert summary["safety_stop"] is None and summary["interrupted"] is False
    assert summary["profile"] == "a1_rw" and summary["command"] == "drop-test"


def test_metrics_complete_and_consistent(pitch_run):
    _, summary = pitch_run
    metrics = summary["metrics"]
    for key in METRIC_KEYS:
        assert key in metrics and metrics[key] is not None, key
    assert set(metrics["initial_attitude_rad"]) >= {"roll", "pitch"}
    assert set(metrics["touchdown_attitude_error_rad"]) >= {"roll", "pitch", "norm"}
    for key in ("free_end_limit_rad", "rest_to_rest_limit_rad", "fraction_of_limit", "touchdown_rate_rad_s"):
        assert set(metrics[key]) >= {"roll", "pitch"}, key
    assert metrics["attitude_source"] == "truth"
    e0, e_td = metrics["initial_attitude_rad"], metrics["touchdown_attitude_error_rad"]
    assert e0["pitch"] == pytest.approx(0.6, abs=1e-6) and e0["roll"] == pytest.approx(0.0, abs=1e-6)
    assert e_td["norm"] == pytest.approx(math.hypot(e_td["roll"], e_td["pitch"]), rel=1e-9)
    # fall time: the lowest foot of the pitched robot is a little below the drop height
    t_fall = metrics["fall_time_s"]
    assert 0.7 * math.sqrt(2 * 0.5 / GRAVITY_M_S2) < t_fall <= 1.02 * math.sqrt(2 * 0.5 / GRAVITY_M_S2)
    assert metrics["fraction_of_limit"]["pitch"] >= 0.95  # the ideal plant: the bang-bang law reaches the bound
    assert 0.0 < metrics["wheel_speed_max_rpm"] <= 1900.0 * 1.02
    # the 0.5 ms per-tick target is measured by benchmarks/attitude_tick.py, not here (a timed test would
    # measure the machine's load)
    cpu = metrics["attitude_controller_cpu_ms"]
    assert 0.0 < cpu["median"] <= cpu["p99"] <= cpu["max"]


# --- the metrics against references the experiment does not share ------------------------------------
PITCH_WHEEL = (5.0, 5.28e-3 * 1900 * 2 * math.pi / 60, 5.28e-3)  # τ_max (N·m), h = J ω_max (N·m·s), J (kg·m²)
ROLL_WHEEL = (5.0, 1.89e-3 * 1900 * 2 * math.pi / 60, 1.89e-3)
SATURATED = 0.99  # a torque at 99 % of its limit counts as saturated (the metric's definition)


def _log_of_the_fall(out):
    """(release s, touchdown s, {t: true quaternion}, {t: wheel torques}) read from run.mcap with the mcap
    library and json, not quadcal's reader."""
    from mcap.reader import make_reader

    events, quats, torques = {}, {}, {}
    with open(out / "run.mcap", "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=["/truth", "/command", "/events"]):
            data = json.loads(message.data)
            t_ns = message.log_time
            if channel.topic == "/events":
                events.setdefault(data["message"].split(":")[0], t_ns)
            elif channel.topic == "/truth":
                quats[t_ns] = np.array(data["base_quat_wxyz"])
            else:
                torques.setdefault(t_ns, np.array(data["tau_wheel_nm"]))
    return events["free fall detected"], events["touchdown"], quats, torques


def _pitch_rad(q):
    w, x, y, z = q
    return math.asin(2 * (w * y - z * x))  # ZYX Euler pitch of a unit quaternion


def _roll_rad(q):
    w, x, y, z = q
    return math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))


@pytest.mark.parametrize("run, axis, wheel, angle", [("pitch_run", "pitch", PITCH_WHEEL, _pitch_rad),
                                                     ("roll_run", "roll", ROLL_WHEEL, _roll_rad)])
def test_limit_and_fraction_against_an_optimal_manoeuvre_and_the_log(request, run, axis, wheel, angle):
    out, summary = request.getfixturevalue(run)
    metrics = summary["metrics"]
    t_release_ns, t_touchdown_ns, quats, torques = _log_of_the_fall(out)
    fall_s = (t_touchdown_ns - t_release_ns) * 1e-9
    assert metrics["fall_time_s"] == pytest.approx(fall_s, abs=1e-9)
    # the bounds for this wheel, the locked inertia and the logged fall time
    tau, h, spin = wheel
    inertia = metrics["locked_inertia_kgm2"][axis]
    limit = free_end_limit_rad(tau, h, inertia, spin, fall_s)
    assert metrics["bound_no_load_speed_rad_s"] is None  # the ideal plant's wheels give a flat torque
    assert metrics["free_end_limit_rad"][axis] == pytest.approx(limit, rel=1e-12)
    assert metrics["free_end_limit_flat_torque_rad"][axis] == metrics["free_end_limit_rad"][axis]
    assert metrics["rest_to_rest_limit_rad"][axis] == pytest.approx(
        rest_to_rest_limit_rad(tau, h, inertia, spin, fall_s), rel=1e-12)
    # the fraction of the free-end bound removed, from the true attitude logged at release and at touchdown
    e0, e_td = angle(quats[t_release_ns]), angle(quats[t_touchdown_ns])
    assert abs(e0) == pytest.approx(0.6, abs=1e-6)
    # the log holds the quaternion at float32 (about 1e-7 rad): the metric came from the float64 one
    assert metrics["touchdown_attitude_error_rad"][axis] == pytest.approx(e_td, abs=1e-6)
    assert metrics["fraction_of_limit"][axis] == pytest.approx((abs(e0) - abs(e_td)) / min(abs(e0), limit),
                                                               rel=1e-4)
    # saturation: the fall's logged commands with a wheel at its torque limit
    fall = [tau for t_ns, tau in torques.items() if t_release_ns <= t_ns < t_touchdown_ns]
    saturated = sum(bool(np.any(np.abs(t) >= SATURATED * tau)) for t in fall) / len(fall)
    assert len(fall) == round(fall_s * 1000)  # one command a millisecond
    assert metrics["wheel_torque_saturation_frac"] == pytest.approx(saturated, abs=1e-12)


def test_roll_run_reaches_its_limit(roll_run):
    metrics = roll_run[1]["metrics"]
    assert metrics["initial_attitude_rad"]["roll"] == pytest.approx(0.6, abs=1e-6)
    assert metrics["fraction_of_limit"]["roll"] >= 0.95
    limit = metrics["free_end_limit_rad"]["roll"]
    assert abs(metrics["touchdown_attitude_error_rad"]["roll"]) < 0.6 - 0.95 * limit + 1e-9


@pytest.mark.parametrize("axis, wheel", [("roll", ROLL_WHEEL), ("pitch", PITCH_WHEEL)])
def test_realistic_drop_graded_by_the_truth_against_the_back_emf_bound(tmp_path, axis, wheel):
    """a1_rw's realistic robot (its sensor, motor and timing models, but the compute time not charged, so the
    result does not depend on this machine's load), 0.6 rad: the fall ends at the landing, not on the noise of the
    joint-torque contact estimate (a 10 N threshold ended it within 4–100 ms); the bound is the one under the
    wheel motors' back-EMF envelope (3800 RPM, `simulation.wheel_motors`), below the flat-torque one; the target
    fraction, graded on the true attitude, with the IMU filter's estimate at touchdown a few mrad from it."""
    profile = tmp_path / "a1_rw_uncharged.yaml"
    profile.write_text("inherits: a1_rw\nname: a1_rw_uncharged\nsimulation: {timing: {compute: none}}\n")
    angles = ["--roll", "0.6", "--pitch", "0"] if axis == "roll" else ["--roll", "0", "--pitch", "0.6"]
    result = CliRunner().invoke(cli, ["drop-test", "--out", str(tmp_path / "run"), "--json", *angles,
                                      "--seed", "3", "--profile", str(profile)])
    assert result.exit_code == 0, (result.output, result.exception)
    summary = json.loads(result.stdout)
    metrics = summary["metrics"]
    assert summary["sim"]["sim"] == "realistic" and metrics["attitude_source"] == "truth"
    fall_s = metrics["fall_time_s"]
    assert abs(fall_s - math.sqrt(2 * 0.5 / GRAVITY_M_S2)) < 0.015  # 0.5 m: 0.319 s for the trunk, less pitched
    no_load = 3800 * 2 * math.pi / 60
    assert metrics["bound_no_load_speed_rad_s"] == pytest.approx(no_load, rel=1e-3)
    tau, h, spin = wheel
    inertia = metrics["locked_inertia_kgm2"][axis]
    assert metrics["free_end_limit_rad"][axis] == pytest.approx(
        free_end_limit_rad(tau, h, inertia, spin, fall_s, metrics["bound_no_load_speed_rad_s"]), rel=1e-12)
    assert metrics["free_end_limit_flat_torque_rad"][axis] == pytest.approx(
        free_end_limit_rad(tau, h, inertia, spin, fall_s), rel=1e-12)
    assert metrics["free_end_limit_rad"][axis] < 0.98 * metrics["free_end_limit_flat_torque_rad"][axis]
    assert metrics["fraction_of_limit"][axis] >= 0.9
    true_err, estimated_err = (metrics["touchdown_attitude_error_rad"][axis],
                               metrics["estimated_touchdown_attitude_error_rad"][axis])
    assert true_err != estimated_err and abs(true_err - estimated_err) < 0.01


def test_no_wheels_baseline_keeps_its_error(baseline_run):
    metrics = baseline_run[1]["metrics"]
    assert metrics["wheels_used"] is False
    assert abs(metrics["fraction_of_limit"]["pitch"]) < 0.1
    assert metrics["touchdown_attitude_error_rad"]["pitch"] == pytest.approx(0.6, abs=0.03)
    assert metrics["wheel_speed_max_rpm"] < 10.0


def test_bare_a1_with_no_wheels_runs(tmp_path_factory):
    _, summary = _run(tmp_path_factory, "a1", "--profile", "a1", "--no-wheels")
    metrics = summary["metrics"]
    assert metrics["fall_time_s"] is not None
    assert metrics["wheel_speed_max_rpm"] is None
    assert abs(metrics["touchdown_attitude_error_rad"]["pitch"] - 0.6) < 0.03


# --- input errors -------------------------------------------------------------------------------------
@pytest.mark.parametrize("args, words", [
    (["--profile", "a1"], ["a1", "--no-wheels"]),
    (["--height", "-1"], ["--height"]),
    (["--pitch", "2.0"], ["--pitch"]),
])
def test_bad_input_exits_2_with_one_line(tmp_path, args, words):
    proc = subprocess.run([sys.executable, "-m", "quadcal", "drop-test", "--out", str(tmp_path / "o"), *args],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    for word in words:
        assert word in lines[0]
    assert proc.stdout == ""


# --- the log ------------------------------------------------------------------------------------------
def test_log_summarize_reports_state_rate_and_metrics(pitch_run):
    out, summary = pitch_run
    result = CliRunner().invoke(cli, ["log", "summarize", str(out / "run.mcap"), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    topics = {t["name"]: t for t in data["topics"]}
    assert topics["/state"]["rate_hz"] == pytest.approx(1000.0, rel=0.01)
    assert topics["/state"]["count"] in (summary["ticks"], summary["ticks"] + 1)  # + the state it stopped at
    assert topics["/command"]["count"] in (summary["ticks"], summary["ticks"] + 1)  # + the safe stop
    assert "/events" in topics and "/tf" in topics
    assert data["truncated"] is False
    assert data["metrics"]["fraction_of_limit"] == pytest.approx(summary["metrics"]["fraction_of_limit"])
    assert data["metrics"]["fall_time_s"] == pytest.approx(summary["metrics"]["fall_time_s"])
    assert data["metadata"]["run"]["profile"] == "a1_rw"  # a plain string, not JSON text
    # a run folder stands for its log
    again = CliRunner().invoke(cli, ["log", "summarize", str(out), "--json"])
    assert again.exit_code == 0 and json.loads(again.stdout)["topics"] == data["topics"]
