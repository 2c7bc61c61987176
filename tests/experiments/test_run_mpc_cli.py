"""`quadcal run-mpc` end to end on MuJoCo: a short trot with a push gives a summary with every metric and
a report; the MPC rate option thins the solves; a safety stop is a metric of its own, not a survival; the stand
gait stands still by default; bad options end in one line and exit 2."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import pytest

from quadcal.cli.main import main
from quadcal.record.reader import iter_messages, read_log

METRICS = ("fell", "safety_stop", "survived", "peak_roll_error_rad", "peak_pitch_error_rad", "rms_attitude_error_rad",
           "recovery_time_s", "mean_speed_error_mps", "distance_m", "estimated_mean_speed_error_mps",
           "estimated_distance_m", "mpc_build_ms", "mpc_solve_ms", "mpc_tick_ms", "qp_failures",
           "wheel_torque_saturation_frac", "wheel_speed_max_rpm")


def _roll_rad(quat_wxyz: list[float]) -> float:
    w, x, y, z = quat_wxyz
    return math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))  # ZYX Euler roll


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    out, err = capsys.readouterr()
    return exc.value.code, out, err


def _log_topics(path: Path, topics: list[str]) -> dict[str, list[dict]]:
    """The JSON messages of some topics, read with the mcap library (not quadcal's reader)."""
    from mcap.reader import make_reader

    out: dict[str, list[dict]] = {topic: [] for topic in topics}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=topics):
            out[channel.topic].append(json.loads(message.data))
    return out


def test_short_trot_with_a_push_gives_a_complete_summary(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    wall0_s = time.perf_counter()
    code, stdout, err = _run(["run-mpc", "--duration", "2.2", "--push-n", "250", "--push-at-s", "1.6",
                              "--out", str(out), "--json"], capsys)
    command_wall_s = time.perf_counter() - wall0_s
    assert code == 0, err
    summary = json.loads(stdout)
    metrics = summary["metrics"]
    assert all(k in metrics for k in METRICS)
    assert metrics["fell"] is False and metrics["qp_failures"] == 0
    assert metrics["safety_stop"] is False and metrics["survived"] is True
    assert metrics["recovery_time_s"] is not None and 0.0 <= metrics["recovery_time_s"] < 0.6
    log = _log_topics(out / "run.mcap", ["/truth", "/mpc"])
    # the real-time factor: the simulated time (one 1 ms tick each) over a loop that took less than the whole
    # command and at least its logged MPC builds and solves
    sim_s = summary["ticks"] * 1e-3
    assert summary["duration_s"] == pytest.approx(sim_s, abs=1e-9) and 2.2 <= sim_s <= 2.202
    mpc_s = 1e-3 * sum(m["build_ms"] + m["solve_ms"] for m in log["/mpc"])
    assert sim_s / command_wall_s <= summary["realtime_factor"] <= sim_s / mpc_s
    # peak roll once walking (after the 1 s stand), from the logged ground truth; the lateral push is taken by
    # the roll wheel within the 0.05 rad the recovery target counts as recovered
    truth = log["/truth"]
    t0_s = truth[0]["t_s"]
    rolls = [_roll_rad(m["base_quat_wxyz"]) for m in truth if m["t_s"] - t0_s >= 1.0]
    # (the log holds the quaternion at float32: each component off by under 2**-24, the roll by under 5e-7)
    assert metrics["peak_roll_error_rad"] == pytest.approx(max(abs(r) for r in rolls), abs=1e-6)
    assert metrics["peak_roll_error_rad"] < 0.05
    assert 0.1 < metrics["distance_m"] < 0.5  # 1 s stand, 1 s ramp to 0.3 m/s, then 0.2 s at speed
    assert metrics["wheel_speed_max_rpm"] > 50.0  # the roll wheel worked against the push
    for timing in ("mpc_build_ms", "mpc_solve_ms", "mpc_tick_ms"):
        assert set(metrics[timing]) >= {"median", "p99", "max"}
        assert 0 < metrics[timing]["median"] <= metrics[timing]["p99"] <= metrics[timing]["max"]
    assert (out / "report.md").is_file() and (out / "run_mpc.png").is_file() and (out / "mpc_tick_hist.png").is_file()
    # a1_rw's mpc.rate_hz is 500: a solve every other 1 ms tick, from the first
    assert read_log(out / "run.mcap").channels["/mpc"].message_count == (summary["ticks"] + 1) // 2
    assert any("push +250 N" in msg["message"] for _, _, msg in iter_messages(out / "run.mcap", {"/events"}))


def test_base_mpc_on_the_bare_a1_at_a_lower_mpc_rate(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    code, stdout, err = _run(["run-mpc", "--profile", "a1", "--no-wheels", "--duration", "1.2", "--mpc-rate", "250",
                              "--out", str(out), "--json"], capsys)
    assert code == 0, err
    summary = json.loads(stdout)
    metrics = summary["metrics"]
    assert metrics["fell"] is False and metrics["wheel_speed_max_rpm"] is None
    solves = read_log(out / "run.mcap").channels["/mpc"].message_count
    assert abs(solves - summary["ticks"] / 4) <= 1  # one solve every 4 ms


def test_a_safety_stop_is_not_a_survival(tmp_path: Path, capsys) -> None:
    """Joint speeds limited to 0.5 rad/s: the safety layer stops the trot once the legs swing (exit 1); the run
    did not fall, and it did not survive either."""
    profile = tmp_path / "slow_joints.yaml"
    profile.write_text("inherits: a1_rw\nname: a1_rw_slow_joints\nlimits: {velocity_rad_s: 0.5}\n")
    out = tmp_path / "run"
    code, _, err = _run(["run-mpc", "--profile", str(profile), "--sim", "ideal", "--duration", "2.5",
                         "--out", str(out)], capsys)
    assert code == 1 and "safety stop" in err, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["safety_stop"] and summary["duration_s"] < 2.5
    metrics = summary["metrics"]
    assert metrics["safety_stop"] is True and metrics["fell"] is False and metrics["survived"] is False


def test_stand_gait_stands_still_by_default(tmp_path: Path, capsys) -> None:
    """`--gait stand` without --speed commands zero: 4 s on the ideal plant, no fall, the trunk where it was."""
    out = tmp_path / "run"
    code, stdout, err = _run(["run-mpc", "--gait", "stand", "--sim", "ideal", "--duration", "4", "--out", str(out),
                              "--json"], capsys)
    assert code == 0, err
    summary = json.loads(stdout)
    metrics = summary["metrics"]
    assert summary["params"]["speed_m_s"] is None and metrics["survived"] is True
    # settling into the stance moves it about 2 cm; 0.3 m/s (the walking default) would be 0.6 m by now
    assert abs(metrics["distance_m"]) < 0.05 and metrics["mean_speed_error_mps"] < 0.02


@pytest.mark.parametrize("argv, words", [
    (["--gait", "stand", "--speed", "0.3"], "--gait stand stands still: give it no speed (got --speed 0.3)"),
    (["--gait", "stand", "--yaw-rate", "0.2"], "--gait stand stands still: give it no speed (got --yaw-rate 0.2)"),
    (["--profile", "a1"], "has no wheel module"),
    (["--push-axis", "q"], "'q' is not one of"),
    (["--duration", "0.1"], "--duration: expected a number in (1, 600] s, got 0.1"),
    (["--mpc-rate", "0"], "--mpc-rate: expected a number in (0, 10000] Hz, got 0"),
    (["--gait", "gallop"], "--gait: 'gallop' is not in profile"),
])
def test_bad_options_end_in_one_line_and_exit_2(argv: list[str], words: str, tmp_path: Path, capsys) -> None:
    code, _, err = _run(["run-mpc", *argv, "--out", str(tmp_path / "run")], capsys)
    assert code == 2 and words in err and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1, err
