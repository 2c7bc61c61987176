"""`quadcal log summarize | compare | report` on small logs: runner-shaped, truncated, and from another writer."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer

from quadcal.record.reader import iter_messages
from quadcal.record.signals import load_signals, sample_messages

Cli = Callable[..., tuple[int, str, str]]
METRICS_A = {"fall_time_s": 0.3, "fraction_of_limit": {"pitch": 1.1, "roll": None}, "qp_failures": 0}
METRICS_B = {"fall_time_s": 0.3, "fraction_of_limit": {"pitch": 0.55, "roll": None}, "qp_failures": 0}


@pytest.fixture
def two_logs(tmp_path: Path, run_log: Callable[..., Path]) -> tuple[Path, Path]:
    """Run folders a (pitch 0.6, free fall at 0.1 s) and b (pitch 0.3, free fall at 0.2 s, with /mpc)."""
    a = run_log(tmp_path / "a" / "run.mcap", params={"height_m": 0.5, "pitch_rad": 0.6, "wheels": True},
                metrics=METRICS_A, pitch0_rad=0.6, event_t_s=0.1)
    b = run_log(tmp_path / "b" / "run.mcap", params={"height_m": 0.5, "pitch_rad": 0.3, "wheels": True},
                metrics=METRICS_B, pitch0_rad=0.3, event_t_s=0.2, mpc=True)
    return a.parent, b.parent


def _truncate(path: Path, fraction: float = 0.5) -> Path:
    cut = path.with_name("cut.mcap")
    cut.write_bytes(path.read_bytes()[: int(path.stat().st_size * fraction)])
    return cut


def test_compare_json_shows_what_differs_with_changes(two_logs: tuple[Path, Path], quadcal: Cli) -> None:
    a, b = two_logs
    code, out, _ = quadcal("log", "compare", str(a), str(b / "run.mcap"), "--json")
    assert code == 0
    data = json.loads(out)
    assert [r["label"] for r in data["runs"]] == ["a", "b"]
    rows = {f"{r['section']}.{r['key']}": r for r in data["rows"]}
    assert set(rows) == {"params.pitch_rad", "metrics.fraction_of_limit.pitch"}
    pitch = rows["params.pitch_rad"]
    assert pitch["values"] == [0.6, 0.3] and pitch["delta"][1] == pytest.approx(-0.3)
    assert pitch["percent"] == [None, pytest.approx(-50.0)]
    code, out, _ = quadcal("log", "compare", str(a), str(b), "--json", "--all")
    assert {"params.height_m", "metrics.qp_failures", "run.command"} <= {
        f"{r['section']}.{r['key']}" for r in json.loads(out)["rows"]}


def test_compare_markdown_and_plot(two_logs: tuple[Path, Path], tmp_path: Path, quadcal: Cli) -> None:
    a, b = two_logs
    plot = tmp_path / "overlay.png"
    code, out, _ = quadcal("log", "compare", str(a), str(b), "--md", "--plot", str(plot))
    assert code == 0
    lines = out.splitlines()
    assert "| key | a | b |" in lines
    assert "| params.pitch_rad | 0.6 | 0.3 (-0.3, -50.0%) |" in lines
    assert plot.stat().st_size > 10_000


def test_signals_are_aligned_at_the_disturbance(two_logs: tuple[Path, Path]) -> None:
    a, b = two_logs
    sa, sb = load_signals(a / "run.mcap"), load_signals(b / "run.mcap")
    assert sa.align_event.startswith("free fall") and sb.align_event.startswith("free fall")
    for signals, event_t_s in ((sa, 0.1), (sb, 0.2)):
        t_s, pitch = signals.series["pitch_rad"]
        assert t_s[0] == pytest.approx(-event_t_s)
        assert pitch[np.searchsorted(t_s, 0.0)] == pytest.approx(0.6 if signals is sa else 0.3, rel=1e-6)
    assert "mpc_solve_ms" in sb.series and "mpc_solve_ms" not in sa.series
    assert sa.series["tau_wheel_nm"][1].shape[1] == 2


def test_sampling_reads_the_same_messages_with_or_without_the_index(two_logs: tuple[Path, Path]) -> None:
    path = two_logs[0] / "run.mcap"
    full = [m for m in iter_messages(path, {"/state", "/events"})]
    every_8th = [m for m in full if m[0] == "/state"][::8]  # 300 messages, at most 40: a stride of 8
    fast = list(sample_messages(path, {"/state", "/events"}, max_points=40))
    assert sorted((m for m in fast if m[0] == "/state"), key=lambda m: m[1]) == every_8th
    assert [m for m in fast if m[0] == "/events"] == [m for m in full if m[0] == "/events"]
    streamed = list(sample_messages(_truncate(path, 0.7), {"/state"}, max_points=40))
    assert 0 < len(streamed) <= 40 and all(m in full for m in streamed)


def test_compare_needs_two_logs_and_flags_a_truncated_one(two_logs: tuple[Path, Path], quadcal: Cli) -> None:
    a, b = two_logs
    code, _, err = quadcal("log", "compare", str(a))
    assert code == 2 and "at least two logs" in err
    cut = _truncate(b / "run.mcap")
    code, out, err = quadcal("log", "compare", str(a), str(cut), "--json", "--plot", str(cut.with_suffix(".png")))
    assert code == 3 and "truncated or damaged log(s): cut" in err
    assert json.loads(out)["runs"][1]["truncated"] is True


def test_summarize_json_on_a_truncated_log(two_logs: tuple[Path, Path], quadcal: Cli) -> None:
    code, out, err = quadcal("log", "summarize", "--json", str(_truncate(two_logs[0] / "run.mcap")))
    assert code == 3 and "log is truncated" in err
    data = json.loads(out)
    assert data["truncated"] is True and data["params"]["pitch_rad"] == 0.6
    assert data["metrics"] == {}  # written at the end: lost with the tail
    assert data["topics"][0]["name"] == "/state" and data["topics"][0]["count"] > 0


def test_summarize_shows_every_metric_and_the_outcome(two_logs: tuple[Path, Path], quadcal: Cli) -> None:
    code, out, _ = quadcal("log", "summarize", str(two_logs[0]))
    assert code == 0
    assert "fraction_of_limit.pitch  1.1" in out and "outcome:" in out and "ticks" in out
    code, out, _ = quadcal("log", "summarize", "--json", str(two_logs[0]))
    assert json.loads(out)["metrics"] == METRICS_A


def test_summarize_a_log_from_another_writer(tmp_path: Path, quadcal: Cli) -> None:
    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start(profile="ros2", library="someone else")
        schema = writer.register_schema("sensor_msgs/msg/Imu", "ros2msg", b"float64 x")
        channel = writer.register_channel("/imu", "cdr", schema)
        for i in range(50):
            writer.add_message(channel, i * 10_000_000, b"\x00\x01\x00\x00" + bytes(8), i * 10_000_000)
        writer.add_metadata("calibration", {"camera": "front"})
        writer.finish()
    code, out, _ = quadcal("log", "summarize", str(path))
    assert code == 0
    assert "sensor_msgs/msg/Imu" in out and "cdr (not decoded)" in out and "calibration" in out
    code, out, _ = quadcal("log", "summarize", "--json", str(path))
    topic = json.loads(out)["topics"][0]
    assert (topic["name"], topic["count"], topic["decoded"]) == ("/imu", 50, False)
    assert topic["rate_hz"] == pytest.approx(100.0)


def test_report_from_a_log_re_evaluates_the_targets(two_logs: tuple[Path, Path], quadcal: Cli) -> None:
    a = two_logs[0]
    code, out, _ = quadcal("log", "report", str(a))
    assert code == 0 and "Targets re-evaluated" in out
    text = (a / "report.md").read_text()
    assert "| pitch fraction of the free-end limit ≥ 0.9 | pass | 1.100 |" in text
    assert "| params" not in text and "| pitch_rad | 0.6 |" in text and "![signals](signals.png)" in text
    assert (a / "signals.png").is_file()


def test_report_is_honest_about_targets_it_cannot_evaluate(tmp_path: Path, run_log: Callable[..., Path],
                                                           quadcal: Cli) -> None:
    log = run_log(tmp_path / "x" / "run.mcap", params={"speed": 1}, metrics={"rmse_m": 0.1}, pitch0_rad=0.1,
                  command="hop")
    code, out, _ = quadcal("log", "report", str(log), "--out", str(tmp_path / "rep"))
    assert code == 0 and "Targets not re-evaluated: 'hop' is not an experiment command" in out
    cut = _truncate(log)
    code, out, err = quadcal("log", "report", str(cut), "--out", str(tmp_path / "cut"))
    assert code == 3 and "the log has no metrics" in out
    assert "**Log read in part:** log is truncated" in (tmp_path / "cut" / "report.md").read_text()
