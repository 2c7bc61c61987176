"""`quadcal run-mpc` end to end on MuJoCo: a short trot with an impulse gives a summary with every metric and
a report; the MPC rate option thins the solves; bad options end in one line and exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from quadcal.cli.main import main
from quadcal.record.reader import iter_messages, read_log

METRICS = ("fell", "peak_roll_error_rad", "peak_pitch_error_rad", "rms_attitude_error_rad", "recovery_time_s",
           "mean_speed_error_mps", "distance_m", "estimated_mean_speed_error_mps", "estimated_distance_m",
           "mpc_build_ms", "mpc_solve_ms", "mpc_tick_ms", "qp_failures",
           "wheel_torque_saturation_frac", "wheel_speed_max_rpm")


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    out, err = capsys.readouterr()
    return exc.value.code, out, err


def test_short_trot_with_a_push_gives_a_complete_summary(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    code, stdout, err = _run(["run-mpc", "--duration", "2.2", "--push-n", "250", "--push-at-s", "1.6",
                              "--out", str(out), "--json"], capsys)
    assert code == 0, err
    summary = json.loads(stdout)
    metrics = summary["metrics"]
    assert all(k in metrics for k in METRICS) and summary["realtime_factor"] > 0
    assert metrics["fell"] is False and metrics["qp_failures"] == 0
    assert metrics["recovery_time_s"] is not None and 0.0 <= metrics["recovery_time_s"] < 0.6
    assert 0.005 < metrics["peak_roll_error_rad"] < 0.05  # the push shows in the roll, and is taken
    assert 0.1 < metrics["distance_m"] < 0.5  # 1 s stand, 1 s ramp to 0.3 m/s, then 0.2 s at speed
    assert metrics["wheel_speed_max_rpm"] > 50.0  # the roll wheel worked against the push
    for timing in ("mpc_build_ms", "mpc_solve_ms", "mpc_tick_ms"):
        assert set(metrics[timing]) >= {"median", "p99", "max"}
        assert 0 < metrics[timing]["median"] <= metrics[timing]["p99"] <= metrics[timing]["max"]
    assert (out / "report.md").is_file() and (out / "run_mpc.png").is_file() and (out / "mpc_tick_hist.png").is_file()
    assert read_log(out / "run.mcap").channels["/mpc"].message_count == summary["ticks"]  # MPC every tick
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


@pytest.mark.parametrize("argv, words", [
    (["--profile", "a1"], "has no wheel module"),
    (["--push-axis", "q"], "'q' is not one of"),
    (["--duration", "0.1"], "--duration: expected more than the 1 s stand"),
    (["--mpc-rate", "0"], "--mpc-rate: expected a positive rate"),
    (["--gait", "gallop"], "--gait: 'gallop' is not in profile"),
])
def test_bad_options_end_in_one_line_and_exit_2(argv: list[str], words: str, tmp_path: Path, capsys) -> None:
    code, _, err = _run(["run-mpc", *argv, "--out", str(tmp_path / "run")], capsys)
    assert code == 2 and words in err and "Traceback" not in err, err
