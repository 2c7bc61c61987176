"""Logs are verified as they are read: random truncations and bit flips into `quadcal log summarize` and
`compare` and the signal reader behind `report` and `compare --plot` never end in a traceback, always exit 0,
2 (not a log) or 3 (lossy), within 5 s; a flip inside a chunk's compressed records is always caught (exit 3)
and what survived is reported."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import SeekingReader
from mcap.writer import Writer

from quadcal.record.schemas import STATE_SCHEMA, TRUTH_SCHEMA
from quadcal.record.reader import iter_messages, read_log
from quadcal.record.report import report_from_log
from quadcal.record.signals import load_signals
from quadcal.record.writer import Recorder

Cli = Callable[..., tuple[int, str, str]]
TICKS = 300
TOPIC_MESSAGES = 2 * TICKS + 1  # /state and /command each tick, one /events message
READ_S = 5.0
_FUZZ = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def log_bytes(tmp_path_factory: pytest.TempPathFactory, run_log: Callable[..., Path]) -> bytes:
    """A small runner-shaped log (about a dozen chunks), made once."""
    path = run_log(tmp_path_factory.mktemp("faults") / "run.mcap", params={"height_m": 0.5},
                   metrics={"fall_time_s": 0.3}, pitch0_rad=0.6, ticks=TICKS)
    return path.read_bytes()


@pytest.fixture(scope="module")
def chunk_payloads(log_bytes: bytes, tmp_path_factory: pytest.TempPathFactory) -> list[tuple[int, int]]:
    """[start, end) byte ranges of every chunk's compressed records, from the file's own chunk index."""
    path = tmp_path_factory.mktemp("index") / "run.mcap"
    path.write_bytes(log_bytes)
    with open(path, "rb") as f:
        summary = SeekingReader(f).get_summary()
    assert summary is not None and len(summary.chunk_indexes) >= 5
    # chunk record: opcode, length, start and end time, uncompressed size and CRC, compression, records length
    return [(c.chunk_start_offset + 9 + 8 + 8 + 8 + 4 + 4 + len(c.compression) + 8,
             c.chunk_start_offset + c.chunk_length) for c in summary.chunk_indexes]


def _timed(quadcal: Cli, *argv: str) -> tuple[int, str, str]:
    start = time.perf_counter()
    code, out, err = quadcal(*argv)  # an exception other than SystemExit fails the test here
    assert time.perf_counter() - start < READ_S
    assert code in (0, 2, 3), err
    if code:
        assert err.count("\n") == 1 and err.startswith("quadcal: error: "), err
    return code, out, err


def _read_everything(quadcal: Cli, path: Path, good: Path) -> list[int]:
    """Exit codes of summarize and compare (against a good log) on one file; and the signals that report and
    compare --plot draw are read from it without an exception (drawing them is left to the tests below: it
    costs a second a plot)."""
    codes = [_timed(quadcal, "log", "summarize", str(path))[0],
             _timed(quadcal, "log", "compare", str(good), str(path))[0]]
    if codes[0] != 2:
        start = time.perf_counter()
        load_signals(path)
        assert time.perf_counter() - start < READ_S
    return codes


@pytest.fixture(scope="module")
def good_log(log_bytes: bytes, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The healthy log, its report written once (the first plot of a process imports matplotlib: seconds that
    are no input's)."""
    path = tmp_path_factory.mktemp("good") / "run.mcap"
    path.write_bytes(log_bytes)
    report_from_log(path, path.parent)
    return path


@_FUZZ
@given(data=st.data())
def test_bit_flips_never_end_in_a_traceback(log_bytes: bytes, chunk_payloads: list[tuple[int, int]],
                                            good_log: Path, tmp_path: Path, quadcal: Cli, data: st.DataObject
                                            ) -> None:
    in_chunk = data.draw(st.booleans(), label="inside a chunk's records")
    if in_chunk:
        start, end = data.draw(st.sampled_from(chunk_payloads), label="chunk")
        at = data.draw(st.integers(start, end - 1), label="byte")
    else:
        at = data.draw(st.integers(0, len(log_bytes) - 1), label="byte")
    flipped = bytearray(log_bytes)
    flipped[at] ^= 1 << data.draw(st.integers(0, 7), label="bit")
    path = tmp_path / "flipped.mcap"
    path.write_bytes(flipped)
    codes = _read_everything(quadcal, path, good_log)
    if in_chunk:
        assert codes == [3, 3]
        log = read_log(path)
        survived = sum(info.message_count for info in log.channels.values())
        # zstd leaves a few bits of a frame unread (padding): a flip there changes no record, and only the
        # data section's CRC tells; anywhere else the chunk fails and its messages are lost
        harmless = "every chunk and attachment verifies" in log.damage[0]
        assert 0 < survived <= TOPIC_MESSAGES and len(log.damage) == 1 and (survived < TOPIC_MESSAGES or harmless)
        assert survived == sum(1 for _ in iter_messages(path))  # the bad chunk's messages are never yielded


@_FUZZ
@given(fraction=st.floats(0.0, 1.0, exclude_max=True))
def test_truncations_exit_3_or_2(log_bytes: bytes, good_log: Path, tmp_path: Path, quadcal: Cli,
                                 fraction: float) -> None:
    size = int(len(log_bytes) * fraction)
    path = tmp_path / "cut.mcap"
    path.write_bytes(log_bytes[:size])
    assert _read_everything(quadcal, path, good_log) == ([2, 2] if size < 8 else [3, 3])


def test_a_damaged_chunk_is_reported_with_what_survived(log_bytes: bytes, chunk_payloads: list[tuple[int, int]],
                                                        tmp_path: Path, quadcal: Cli) -> None:
    start, end = chunk_payloads[2]
    flipped = bytearray(log_bytes)
    flipped[(start + end) // 2] ^= 0x20
    path = tmp_path / "run.mcap"
    path.write_bytes(flipped)
    code, out, err = quadcal("log", "summarize", "--json", str(path))
    assert code == 3 and "log is damaged: read " in err and "fails verification" in err
    summary = json.loads(out)
    counts = {topic["name"]: topic["count"] for topic in summary["topics"]}
    healthy = {topic: info.message_count for topic, info in read_log(_write(tmp_path, log_bytes)).channels.items()}
    assert all(counts[t] <= healthy[t] for t in healthy) and sum(counts.values()) < sum(healthy.values())
    assert summary["truncated"] is False and len(summary["damage"]) == 1
    assert summary["metrics"] == {"fall_time_s": 0.3}  # metadata outside the chunk survives
    code, _, err = _timed(quadcal, "log", "report", str(path), "--out", str(tmp_path / "report"))
    assert code == 3 and "fails verification" in err and (tmp_path / "report" / "report.md").is_file()
    code, _, err = _timed(quadcal, "log", "compare", str(_write(tmp_path, log_bytes)), str(path), "--plot",
                          str(tmp_path / "c.png"))
    assert code == 3 and (tmp_path / "c.png").is_file()


def _write(tmp_path: Path, data: bytes) -> Path:
    path = tmp_path / "healthy.mcap"
    path.write_bytes(data)
    return path


def test_foreign_log_with_bad_payloads_is_lossy_not_a_traceback(tmp_path: Path, good_log: Path, quadcal: Cli) -> None:
    """JSON channels whose payloads are not JSON objects, and a corrupted message index."""
    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as f:
        raw = Writer(f)
        raw.start()
        schema = raw.register_schema("x", "jsonschema", b"{}")
        state = raw.register_channel("/state", "json", schema)
        command = raw.register_channel("/command", "json", schema)
        for i in range(20):
            raw.add_message(state, i, b"\x01not json", i)
            raw.add_message(command, i, b"[1, 2]", i)
        raw.finish()
    code, _, err = _timed(quadcal, "log", "report", str(path), "--out", str(tmp_path / "rep"))
    assert code == 3 and "40 messages were not JSON objects and were skipped (20 on /command, 20 on /state)" in err
    code, _, err = _timed(quadcal, "log", "compare", str(good_log), str(path), "--plot", str(tmp_path / "c.png"))
    assert code == 3 and "foreign" in err
    assert _timed(quadcal, "log", "video", str(path), "--out", str(tmp_path / "v.mp4"))[0] == 2  # not a quadcal run


def test_a_message_index_that_does_not_match_its_chunk_is_not_trusted(log_bytes: bytes, tmp_path: Path,
                                                                      quadcal: Cli) -> None:
    """An index record has no CRC of its own (the data section's CRC covers it, so the log reads as damaged):
    an index entry pointing elsewhere in its chunk makes the sampler read that chunk's records instead, so the
    signals are those of the healthy file."""
    healthy = _write(tmp_path, log_bytes)
    with open(healthy, "rb") as f:
        summary = SeekingReader(f).get_summary()
    assert summary is not None
    middle = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[3]
    state = next(cid for cid, ch in summary.channels.items() if ch.topic == "/state")
    # the first entry's offset field: after the index record's opcode, length, channel id, array length, log time
    at = middle.message_index_offsets[state] + 9 + 2 + 4 + 8
    damaged = bytearray(log_bytes)
    damaged[at] ^= 0x04
    path = tmp_path / "run.mcap"
    path.write_bytes(damaged)
    code, _, err = _timed(quadcal, "log", "report", str(path), "--out", str(tmp_path / "rep"))
    assert code == 3 and "the data section fails its CRC" in err, err
    good, bad = load_signals(healthy, max_points=TICKS), load_signals(path, max_points=TICKS)
    assert good.series.keys() == bad.series.keys() and good.series
    for name, (t_s, values) in good.series.items():
        assert (bad.series[name][0] == t_s).all() and (bad.series[name][1] == values).all()


def test_video_of_a_truncated_log_exits_3_with_the_frames_it_could_make(tmp_path: Path, a1_profile_file) -> None:
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    path = tmp_path / "run.mcap"
    metadata = {"profile": {"resolved": json.dumps(a1_profile_file.resolved_dict())}}
    q_stand = list(a1_profile_file.profile.gains.stand_q_rad) * 4
    with Recorder(path, metadata=metadata, chunk_size_bytes=4096) as rec:
        rec.add_channel("/state", "quadcal.SensorState", STATE_SCHEMA)
        rec.add_channel("/truth", "quadcal.GroundTruth", TRUTH_SCHEMA)
        for i in range(1000):  # 1 s at 1 kHz, the trunk rising 1 mm a tick
            rec.write("/state", i * 1_000_000, {"q_joint_rad": q_stand, "wheel_speed_rad_s": []})
            rec.write("/truth", i * 1_000_000, {"base_pos_world_m": [0.0, 0.0, 0.3 + i * 1e-3],
                                                "base_quat_wxyz": [1.0, 0.0, 0.0, 0.0]})
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    video = tmp_path / "cut.mp4"
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    proc = subprocess.run([sys.executable, "-m", "quadcal", "log", "video", str(cut), "--out", str(video),
                           "--fps", "10"], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 3, proc.stderr
    assert proc.stderr.count("\n") == 1 and "log is truncated" in proc.stderr
    frames = sum(1 for _ in imageio_ffmpeg.read_frames(str(video))) - 1  # the first item is the metadata
    assert 1 <= frames <= 6 and f"{frames} frames" in proc.stdout  # at most half of the second's 10


def test_an_attachment_that_fails_its_crc_is_left_out(tmp_path: Path, quadcal: Cli) -> None:
    path = tmp_path / "run.mcap"
    with Recorder(path, metadata={}, attachments=[("run.yaml", b"command: drop-test\n", "application/yaml")]) as rec:
        rec.add_channel("/state", "quadcal.SensorState", STATE_SCHEMA)
        rec.write("/state", 0, {"t_s": 0.0})
    assert read_log(path).attachments == {"run.yaml": b"command: drop-test\n"} and not read_log(path).lossy
    damaged = bytearray(path.read_bytes())
    damaged[damaged.index(b"drop-test")] ^= 0x01
    path.write_bytes(damaged)
    code, out, err = _timed(quadcal, "log", "summarize", "--json", str(path))
    assert code == 3 and "attachment 'run.yaml'" in err and "fails its CRC" in err
    assert json.loads(out)["attachments"] == [] and json.loads(out)["topics"][0]["count"] == 1
