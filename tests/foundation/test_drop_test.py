"""The drop test end to end: the physical-limit formula, CLI runs with and without wheels, the run folder,
the metrics (the limit against an optimal manoeuvre found by a linear program, the fraction and the saturation
against the log read with the mcap library), input errors, and `quadcal log summarize` on the log it wrote."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from quadcal.cli.main import cli
from quadcal.experiments.drop_test import GRAVITY_M_S2, physical_limit_rad

METRIC_KEYS = ("fall_time_s", "initial_attitude_rad", "touchdown_attitude_error_rad", "physical_limit_rad",
               "fraction_of_limit", "wheel_speed_max_rpm", "wheel_torque_saturation_frac")


# --- the physical limit -------------------------------------------------------------------------------
def test_physical_limit_bang_bang_branch():
    # h = 1.05 >= tau T / 2 = 0.75: accelerate half the time, brake the other half
    assert physical_limit_rad(5.0, 1.05, 0.47, 0.3) == pytest.approx(5.0 * 0.09 / (4 * 0.47), rel=1e-12)
    assert physical_limit_rad(5.0, 1.05, 0.47, 0.3) == pytest.approx(0.2393617021276596, rel=1e-12)


def test_physical_limit_momentum_limited_branch():
    # h = 0.5 < tau T / 2 = 0.75: torque for h/tau = 0.1 s, coast at h/I for 0.1 s, brake 0.1 s
    # angle = (h/I)(0.1/2) + (h/I)(0.1) + (h/I)(0.1/2) = (h/I)(0.2) = (0.5 * 0.3 - 0.25 / 5) / 0.47
    assert physical_limit_rad(5.0, 0.5, 0.47, 0.3) == pytest.approx(0.1 / 0.47, rel=1e-12)


def test_physical_limit_continuous_at_branch_point_and_degenerate():
    tau, t, inertia = 4.0, 0.4, 0.3
    h = tau * t / 2
    assert physical_limit_rad(tau, h * (1 - 1e-9), inertia, t) == pytest.approx(
        physical_limit_rad(tau, h, inertia, t), rel=1e-6)
    assert physical_limit_rad(0.0, 1.0, 0.5, 0.3) == 0.0
    assert physical_limit_rad(5.0, 0.0, 0.5, 0.3) == 0.0
    assert physical_limit_rad(5.0, 1.0, 0.5, 0.0) == 0.0


def test_physical_limit_against_simulated_rest_to_rest_profile():
    """Integrate torque / coast / brake at the momentum limit and compare the angle turned."""
    tau, h, inertia, t_end = 5.0, 0.4, 0.45, 0.32
    t1 = h / tau
    dt = 1e-6
    angle, rate, t = 0.0, 0.0, 0.0
    while t < t_end:
        acc = tau / inertia if t < t1 else (-tau / inertia if t > t_end - t1 else 0.0)
        rate += acc * dt
        angle += rate * dt
        t += dt
    assert abs(rate) < 1e-4
    assert physical_limit_rad(tau, h, inertia, t_end) == pytest.approx(angle, rel=1e-4)


# --- CLI runs -----------------------------------------------------------------------------------------
def _run(tmp_path_factory, name, *args):
    out = tmp_path_factory.mktemp(name) / "run"
    result = CliRunner().invoke(cli, ["drop-test", "--out", str(out), "--json", *args])
    assert result.exit_code == 0, (result.output, result.exception)
    return out, json.loads(result.stdout)


@pytest.fixture(scope="module")
def pitch_run(tmp_path_factory):
    return _run(tmp_path_factory, "pitch")


@pytest.fixture(scope="module")
def roll_run(tmp_path_factory):
    return _run(tmp_path_factory, "roll", "--roll", "0.6", "--pitch", "0")


@pytest.fixture(scope="module")
def baseline_run(tmp_path_factory):
    return _run(tmp_path_factory, "baseline", "--no-wheels")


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
    assert set(metrics["physical_limit_rad"]) >= {"roll", "pitch"}
    assert set(metrics["fraction_of_limit"]) >= {"roll", "pitch"}
    e0, e_td = metrics["initial_attitude_rad"], metrics["touchdown_attitude_error_rad"]
    assert e0["pitch"] == pytest.approx(0.6, abs=1e-6) and e0["roll"] == pytest.approx(0.0, abs=1e-6)
    assert e_td["norm"] == pytest.approx(math.hypot(e_td["roll"], e_td["pitch"]), rel=1e-9)
    # fall time: the lowest foot of the pitched robot is a little below the drop height
    t_fall = metrics["fall_time_s"]
    assert 0.7 * math.sqrt(2 * 0.5 / GRAVITY_M_S2) < t_fall <= 1.02 * math.sqrt(2 * 0.5 / GRAVITY_M_S2)
    assert metrics["fraction_of_limit"]["pitch"] >= 0.9
    assert 0.0 < metrics["wheel_speed_max_rpm"] <= 1900.0 * 1.02
    assert metrics["qp_failures"] == 0


# --- the metrics against references the experiment does not share ------------------------------------
PITCH_WHEEL = (5.0, 5.28e-3 * 1900 * 2 * math.pi / 60)  # a1_rw's pitch wheel: τ_max (N·m), h = J ω_max (N·m·s)
ROLL_WHEEL = (5.0, 1.89e-3 * 1900 * 2 * math.pi / 60)
SATURATED = 0.99  # a torque at 99 % of its limit counts as saturated (the metric's definition)


def rest_to_rest_angle_lp(torque_nm: float, momentum_nms: float, inertia_kgm2: float, duration_s: float,
                          steps: int = 400) -> float:
    """The largest rotation a gyrostat at rest can make and end at rest in `duration_s`, by a linear program
    over piecewise-constant torques: maximise θ(T) = ∫ L/I dt with |τ| ≤ τ_max, |L| ≤ h, L(0) = L(T) = 0
    (L = ∫ τ dt the body's momentum). The optimiser finds the shape; nothing assumes bang-bang."""
    from scipy.optimize import linprog

    dt = duration_s / steps
    lower = np.tril(np.ones((steps, steps))) * dt  # L_(k+1) = dt Σ_(j≤k) τ_j
    # θ(T) = (dt / I) Σ_k (L_k + L_(k+1)) / 2, exact for L piecewise linear
    weights = (dt / inertia_kgm2) * (lower.sum(axis=0) - 0.5 * lower[-1])
    result = linprog(-weights, A_ub=np.vstack([lower, -lower]), b_ub=np.full(2 * steps, momentum_nms),
                     A_eq=lower[-1:], b_eq=[0.0], bounds=[(-torque_nm, torque_nm)] * steps, method="highs")
    assert result.status == 0, result.message
    return float(-result.fun)


def test_rest_to_rest_lp_against_hand_values():
    """The reference itself: τ T² / (4 I) when the momentum limit is not reached, (h T − h²/τ) / I when it is
    (here the switch at h/τ = 0.075 s falls on the 0.75 ms grid, so the program is exact)."""
    assert rest_to_rest_angle_lp(5.0, 10.0, 0.4, 0.3) == pytest.approx(5.0 * 0.09 / 1.6, rel=1e-9)
    assert rest_to_rest_angle_lp(5.0, 0.375, 0.4, 0.3) == pytest.approx((0.375 * 0.3 - 0.375 ** 2 / 5.0) / 0.4,
                                                                         rel=1e-9)


def _log_of_the_fall(out):
    """(release s, touchdown s, {t: IMU quaternion}, {t: wheel torques}) read from run.mcap with the mcap
    library and json, not quadcal's reader."""
    from mcap.reader import make_reader

    events, quats, torques = {}, {}, {}
    with open(out / "run.mcap", "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=["/state", "/command", "/events"]):
            data = json.loads(message.data)
            t_ns = message.log_time
            if channel.topic == "/events":
                events.setdefault(data["message"].split(":")[0], t_ns)
            elif channel.topic == "/state":
                quats[t_ns] = np.array(data["imu_quat_wxyz"])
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
    # the bound: the best rest-to-rest turn in the fall time with the wheel's limits and the locked inertia
    # (a switch between grid points costs the program up to ~1e-5 of it; the target is a fraction ≥ 0.9)
    limit = rest_to_rest_angle_lp(*wheel, metrics["locked_inertia_kgm2"][axis], fall_s)
    assert metrics["physical_limit_rad"][axis] == pytest.approx(limit, rel=1e-4)
    # the fraction of it used, from the attitude the IMU logged at release and at touchdown
    e0, e_td = angle(quats[t_release_ns]), angle(quats[t_touchdown_ns])
    assert abs(e0) == pytest.approx(0.6, abs=1e-6)
    assert metrics["touchdown_attitude_error_rad"][axis] == pytest.approx(e_td, abs=1e-9)
    assert metrics["fraction_of_limit"][axis] == pytest.approx((abs(e0) - abs(e_td)) / min(abs(e0), limit),
                                                               rel=1e-4)
    # saturation: the fall's logged commands with a wheel at its torque limit
    fall = [tau for t_ns, tau in torques.items() if t_release_ns <= t_ns < t_touchdown_ns]
    saturated = sum(bool(np.any(np.abs(tau) >= SATURATED * wheel[0])) for tau in fall) / len(fall)
    assert len(fall) == round(fall_s * 1000)  # one command a millisecond
    assert metrics["wheel_torque_saturation_frac"] == pytest.approx(saturated, abs=1e-12)


def test_roll_run_reaches_its_limit(roll_run):
    metrics = roll_run[1]["metrics"]
    assert metrics["initial_attitude_rad"]["roll"] == pytest.approx(0.6, abs=1e-6)
    assert metrics["fraction_of_limit"]["roll"] >= 0.9
    limit = metrics["physical_limit_rad"]["roll"]
    assert abs(metrics["touchdown_attitude_error_rad"]["roll"]) < 0.6 - 0.9 * limit + 1e-9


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
