"""Reader and summary: truncated files, foreign logs, non-MCAP input, arrays for plotting."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import SeekingReader
from mcap.writer import Writer

from quadcal.errors import LogError
from quadcal.record.reader import iter_messages, read_log, topic_arrays
from quadcal.record.summarize import format_summary, summarize, summary_to_json
from quadcal.record.writer import PERMISSIVE_SCHEMA, Recorder

N = 300
TOPICS = ("/state", "/command", "/mpc")


@pytest.fixture(scope="module")
def log_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A complete log: N messages on each of three topics, small chunks, metadata and an attachment."""
    path = tmp_path_factory.mktemp("log") / "run.mcap"
    metadata = {"params": {"kp": "20"}, "run": {"seed": "1", "backend": "mujoco"}}
    attachments = [("a.yaml", b"a: 1", "text/yaml")]
    with Recorder(path, metadata=metadata, attachments=attachments, chunk_size_bytes=2048, time_origin_ns=0) as rec:
        for topic in TOPICS:
            rec.add_channel(topic, "quadcal" + topic.replace("/", "."), PERMISSIVE_SCHEMA)
        for i in range(N):
            for topic in TOPICS:
                rec.write(topic, 1_000_000 * i, {"i": i, "q": np.full(4, i / 10), "base": {"z_m": 0.3}})
        rec.add_metadata("metrics", {"rmse_m": "0.012", "ok": "true", "note": "not json"})
    return path


@pytest.fixture(scope="module")
def log_bytes(log_file: Path) -> bytes:
    return log_file.read_bytes()


def _cut(tmp_path: Path, data: bytes, size: int) -> Path:
    path = tmp_path / f"cut_{size}.mcap"
    path.write_bytes(data[:size])
    return path


def _assert_prefix(path: Path) -> int:
    """Every topic's messages read back are the first ones written, in order; returns how many in all."""
    seen = {topic: [] for topic in TOPICS}
    for topic, t_ns, msg in iter_messages(path):
        assert t_ns == 1_000_000 * msg["i"]
        seen[topic].append(msg["i"])
    for values in seen.values():
        assert values == list(range(len(values)))
    return sum(map(len, seen.values()))


def _last_chunk_span(data: bytes, tmp_path: Path) -> tuple[int, int]:
    path = tmp_path / "full.mcap"
    path.write_bytes(data)
    with open(path, "rb") as f:
        summary = SeekingReader(f).get_summary()
    assert summary is not None
    last = max(summary.chunk_indexes, key=lambda index: index.chunk_start_offset)
    return last.chunk_start_offset, last.chunk_length


def test_complete_log_reads_from_summary(log_bytes: bytes, tmp_path: Path) -> None:
    log = read_log(_cut(tmp_path, log_bytes, len(log_bytes)))
    assert not log.truncated and log.lost is None
    assert {topic: info.message_count for topic, info in log.channels.items()} == dict.fromkeys(TOPICS, N)


@pytest.mark.parametrize("fraction", [0.2, 0.6, 0.8])
def test_cut_file_reads_partially(log_bytes: bytes, tmp_path: Path, fraction: float) -> None:
    path = _cut(tmp_path, log_bytes, int(len(log_bytes) * fraction))
    log = read_log(path)
    assert log.truncated and "no footer" in (log.lost or "")
    assert log.metadata["params"] == {"kp": "20"}
    assert log.attachments == {"a.yaml": b"a: 1"}
    count = sum(info.message_count for info in log.channels.values())
    assert 0 < count < 3 * N
    assert _assert_prefix(path) == count


def test_cut_inside_last_chunk_keeps_the_earlier_chunks(log_bytes: bytes, tmp_path: Path) -> None:
    start, length = _last_chunk_span(log_bytes, tmp_path)
    log = read_log(_cut(tmp_path, log_bytes, start + length // 2))
    assert log.truncated
    count = sum(info.message_count for info in log.channels.values())
    assert 0 < count < 3 * N
    assert f"up to byte {start}" in (log.lost or "")  # everything before the cut chunk survives


@settings(max_examples=30, deadline=None)
@given(fraction=st.floats(min_value=0.0, max_value=1.0))
def test_any_cut_point_reads_without_exception(
    log_file: Path, tmp_path_factory: pytest.TempPathFactory, fraction: float
) -> None:
    data = log_file.read_bytes()
    size = int(len(data) * fraction)
    path = _cut(tmp_path_factory.getbasetemp(), data, size)
    if size < 8:
        with pytest.raises(LogError, match="not an MCAP file"):
            read_log(path)
        return
    log = read_log(path)
    assert log.truncated == (size < len(data))
    assert _assert_prefix(path) == sum(info.message_count for info in log.channels.values())


def test_not_an_mcap_file(tmp_path: Path) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("hello, this is not a log\n")
    for path in (text, _cut(tmp_path, b"", 0)):
        with pytest.raises(LogError, match=f"{path.name}: not an MCAP file"):
            read_log(path)
    with pytest.raises(LogError, match="missing.mcap: log file not found"):
        read_log(tmp_path / "missing.mcap")


def _foreign_log(path: Path, **writer_options: bool) -> None:
    """A log from a plain mcap writer: a protobuf channel with fake bytes, a JSON one, no metadata."""
    with open(path, "wb") as f:
        raw = Writer(f, **writer_options)
        raw.start()
        image_schema = raw.register_schema("foxglove.CompressedImage", "protobuf", b"\x0a\x01")
        proto = raw.register_channel("/camera", "protobuf", image_schema)
        plain = raw.register_channel("/plain", "json", raw.register_schema("", "", b""))
        for i in range(10):
            raw.add_message(proto, i, b"\x08\x96\x01", i)
            raw.add_message(plain, i, json.dumps({"v": i}).encode(), i)
        raw.finish()


@pytest.mark.parametrize("options", [{}, {"use_statistics": False}, {"use_chunking": False}])
def test_foreign_log_lists_channels_and_skips_non_json(tmp_path: Path, options: dict[str, bool]) -> None:
    path = tmp_path / "foreign.mcap"
    _foreign_log(path, **options)
    log = read_log(path)
    assert not log.truncated
    assert log.channels["/camera"].schema_name == "foxglove.CompressedImage"
    assert log.channels["/camera"].message_encoding == "protobuf"
    assert log.channels["/camera"].message_count == 10
    assert (log.channels["/plain"].first_t_ns, log.channels["/plain"].last_t_ns) == (0, 9)
    assert [msg["v"] for _, _, msg in iter_messages(path)] == list(range(10))
    assert "/camera" in format_summary(summarize(path))


def test_topic_arrays(log_bytes: bytes, tmp_path: Path) -> None:
    path = _cut(tmp_path, log_bytes, len(log_bytes))
    arrays = topic_arrays(path, "/state", ["i", "q", "base.z_m"])
    assert arrays["q"].shape == (N, 4) and arrays["i"].shape == (N,)
    np.testing.assert_allclose(arrays["t_s"], np.arange(N) * 1e-3)
    np.testing.assert_allclose(arrays["q"][:, 0], np.arange(N) / 10)
    assert np.all(arrays["base.z_m"] == 0.3)
    with pytest.raises(LogError, match="base.x"):
        topic_arrays(path, "/state", ["base.x"])


def test_summary_text_and_json(log_bytes: bytes, tmp_path: Path) -> None:
    summary = summarize(_cut(tmp_path, log_bytes, len(log_bytes)))
    assert summary.duration_s == pytest.approx((N - 1) * 1e-3)
    assert [(t.name, t.count) for t in summary.topics] == [(topic, N) for topic in TOPICS]
    assert summary.topics[0].rate_hz == pytest.approx(1000.0)
    assert summary.metrics == {"rmse_m": 0.012, "ok": True, "note": "not json"}
    text = format_summary(summary)
    for needle in ("/state", "quadcal.state", "1000.0", "kp", "rmse_m", "backend"):
        assert needle in text
    data = json.loads(json.dumps(summary_to_json(summary)))
    assert data["topics"][0]["count"] == N and data["truncated"] is False


def test_truncated_summary_says_what_was_lost(log_bytes: bytes, tmp_path: Path) -> None:
    summary = summarize(_cut(tmp_path, log_bytes, len(log_bytes) // 2))
    assert summary.truncated and summary.lost
    assert "TRUNCATED" in format_summary(summary)


def _state_log(path: Path, foot_key: str, schema: dict) -> Path:
    """A run-like log: /state at 1 kHz with the foot sensors under `foot_key`, pitch ramping 0 → 0.1 rad."""
    with Recorder(path, metadata={"run": {"command": "run-mpc"}}, time_origin_ns=0) as rec:
        rec.add_channel("/state", "quadcal.SensorState", schema)
        for i in range(50):
            half = 0.05 * i / 49
            rec.write("/state", 1_000_000 * i, {"t_s": i * 1e-3, "q_joint_rad": np.zeros(12),
                                                "imu_quat_wxyz": [np.cos(half), 0.0, np.sin(half), 0.0],
                                                foot_key: np.full(4, 40.0 + i)})
        rec.add_metadata("metrics", {"distance_m": "1.5"})
    return path


def test_a_log_with_the_old_foot_force_key_still_reads(tmp_path: Path) -> None:
    """Logs from before the rename carry /state foot_force_n (and its schema); summary, arrays, signals and
    compare read them as they read a new log (foot_force_raw)."""
    from quadcal.record.compare import compare_logs
    from quadcal.record.schemas import STATE_SCHEMA
    from quadcal.record.signals import load_signals

    old_schema = json.loads(json.dumps(STATE_SCHEMA))
    props = old_schema["properties"]
    props["foot_force_n"] = props.pop("foot_force_raw") | {"description": "foot contact force sensors, N"}
    old = _state_log(tmp_path / "old.mcap", "foot_force_n", old_schema)
    new = _state_log(tmp_path / "new.mcap", "foot_force_raw", STATE_SCHEMA)
    for path, key in ((old, "foot_force_n"), (new, "foot_force_raw")):
        summary = summarize(path)
        assert [(t.name, t.count, t.decoded) for t in summary.topics] == [("/state", 50, True)]
        arrays = topic_arrays(path, "/state", [key])
        np.testing.assert_allclose(arrays[key][:, 0], 40.0 + np.arange(50))
        pitch_t, pitch = load_signals(path).series["pitch_rad"]
        assert pitch_t.size == 50 and pitch[-1] == pytest.approx(0.1)
    comparison = compare_logs([old, new], all_rows=True)
    assert any(row.key == "distance_m" and row.values == [1.5, 1.5] for row in comparison.rows)
