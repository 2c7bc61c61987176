"""`quadcal log report` recomputes the metrics of drop-test, run-mpc, beam-walk, calibrate-com and excite-inertia
from their logs' trace topics: for a short run every metric but the set-up facts each experiment names is equal to
summary.json's to the last digit (the trace topics keep float64), and a log whose trace was cut to its first tenth
(excite-inertia: nine tenths, which its fit can still take) gives "differs"."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from quadcal.cli.main import main
from quadcal.experiments.registry import recompute_metrics
from quadcal.record.report import flatten
from quadcal.record.summarize import PROFILE, summarize

# command line (short, ideal plant), its trace topic, the metrics named set-up facts, and a metric a cut trace changes
RUNS = {
    "drop-test": (["drop-test", "--height", "0.3", "--roll", "0.2", "--sim", "ideal"], "/drop_test/trace/tick",
                  {"contact_force_source"}, "fall_time_s"),
    "run-mpc": (["run-mpc", "--duration", "1.6", "--push-n", "120", "--push-at-s", "1.2", "--push-duration-s", "0.05",
                 "--sim", "ideal"], "/run_mpc/trace/tick", set(), "distance_m"),
    "beam-walk": (["beam-walk", "--duration", "1.5", "--sim", "ideal"], "/beam_walk/trace/tick",
                  {"contact_force_source"}, "time_s"),
    "calibrate-com": (["calibrate-com", "--sim", "ideal", "--sim-payload", "2", "0.04", "-0.03", "0.03",
                       "--tolerance-mm", "6", "--bounds-mm", "-24", "24", "--t-thres", "0.3", "--tilt-deg", "8"],
                      "/calibrate_com/trace/probe",
                      {"wall_time_s", "balance_held_s", "balance_tolerance_mm", "balance_wheel_speed_max_rpm"},
                      "probes"),
    "excite-inertia": (["excite-inertia", "--sim", "ideal", "--axis", "x", "--cycles", "4"],
                       "/excite_inertia/trace/sample", {"wall_time_s"}, "inertia_estimate_kgm2.x"),
}


KEEP = {"excite-inertia": 0.9}  # the share of the trace a cut keeps (the fit needs most of its window)
PER_RUN = {"calibrate-com": lambda metrics: metrics["probes"],
           # the last 2 of 4 periods at 4 Hz (the first two are left out of the fit), a sample every 5 ms: 100, or
           # 99 when the tick at the fit's start falls a rounding short of it
           "excite-inertia": lambda metrics: 100}


def _quadcal(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as info:
        main(list(argv))
    out, err = capsys.readouterr()
    return int(info.value.code or 0), out, err


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One short run folder per experiment (run once for the module's tests)."""
    folders = {}
    for command, (argv, *_) in RUNS.items():
        out = tmp_path_factory.mktemp(command) / "run"
        with pytest.raises(SystemExit) as info:
            main([*argv, "--out", str(out), "--quiet"])
        assert info.value.code in (0, None), command
        folders[command] = out
    return folders


def _resolved_profile(log_path: Path) -> dict:
    return json.loads(summarize(log_path).metadata[PROFILE]["resolved"])


@pytest.mark.parametrize("command", sorted(RUNS))
def test_metrics_recomputed_from_the_log_are_the_summarys(command: str, runs: dict[str, Path], tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str],
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    out = runs[command]
    _, topic, setup, _ = RUNS[command]
    summary = json.loads((out / "summary.json").read_text())
    monkeypatch.chdir(tmp_path)  # the log's profile names shipped models relative to the data root, not the cwd
    code, stdout, err = _quadcal(capsys, "log", "report", str(out), "--out", str(tmp_path / "again"))
    assert code == 0, err
    logged = dict(flatten("", summary["metrics"]))
    n_setup = sum(key.split(".")[0] in setup for key in logged)
    assert f"{len(logged) - n_setup} the same, 0 different, {n_setup} not recomputed" in stdout
    # the same check key by key, and every metric of the summary is one the trace gives (or a named set-up fact)
    check = recompute_metrics(command, out / "run.mcap", summary["params"], _resolved_profile(out / "run.mcap"))
    assert check.recomputed is not None and set(check.not_recomputed) == setup
    recomputed = dict(flatten("", check.recomputed))
    assert set(recomputed) == {key for key in logged if key.split(".")[0] not in setup}
    assert {k for k in recomputed if recomputed[k] != logged[k]} == set()
    # a walking or drop trace holds one message per control tick; a calibration's one per probe or sample
    count = _message_count(out / "run.mcap", topic)
    expected = PER_RUN.get(command, lambda _: summary["ticks"])(summary["metrics"])
    assert count in ((expected, expected - 1) if command == "excite-inertia" else (expected,))


def _message_count(path: Path, topic: str) -> int:
    with open(path, "rb") as f:
        return sum(1 for _ in make_reader(f).iter_messages(topics=[topic]))


def _cut_trace(src: Path, dst: Path, topic: str, keep: float) -> None:
    """A copy of the log (metadata, attachments, every other message) with only the first `keep` of `topic`'s
    messages."""
    n_keep = int(keep * _message_count(src, topic))
    with open(src, "rb") as f_in, open(dst, "wb") as f_out:
        reader = make_reader(f_in)
        writer = Writer(f_out)
        writer.start(profile="", library="test")
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        seen = 0
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.id not in channels:
                if schema is not None and schema.id not in schemas:
                    schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
                channels[channel.id] = writer.register_channel(channel.topic, channel.message_encoding,
                                                               schemas.get(schema.id, 0) if schema else 0,
                                                               dict(channel.metadata))
            if channel.topic == topic:
                seen += 1
                if seen > n_keep:
                    continue
            writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time,
                               message.sequence)
        for metadata in reader.iter_metadata():
            writer.add_metadata(metadata.name, dict(metadata.metadata))
        for attachment in reader.iter_attachments():
            writer.add_attachment(attachment.create_time, attachment.log_time, attachment.name,
                                  attachment.media_type, attachment.data)
        writer.finish()


@pytest.mark.parametrize("command", sorted(RUNS))
def test_a_cut_trace_gives_different_metrics(command: str, runs: dict[str, Path], tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    out = runs[command]
    _, topic, _, changed = RUNS[command]
    cut = tmp_path / "run.mcap"
    _cut_trace(out / "run.mcap", cut, topic, KEEP.get(command, 0.1))
    summary = json.loads((out / "summary.json").read_text())
    check = recompute_metrics(command, cut, summary["params"], _resolved_profile(cut))
    verdicts = {key: verdict for key, _, _, verdict in check.compare(summary["metrics"])}
    assert verdicts[changed] == "differs"
    code, stdout, err = _quadcal(capsys, "log", "report", str(cut), "--out", str(tmp_path / "again"))
    assert code == 0, err
    differing = re.search(r"(\d+) different \(([^)]*)\)", stdout)
    assert differing is not None and int(differing[1]) > 0 and changed in differing[2].split(", ")
