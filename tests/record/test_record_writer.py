"""Recorder: round trip, finishing on errors, the non-blocking queue, and a killed writer process."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import numpy as np
import pytest

import quadcal.record.writer as writer
from quadcal.errors import InputError
from quadcal.record.reader import iter_messages, read_log
from quadcal.record.writer import PERMISSIVE_SCHEMA, Recorder

TOPICS = ("/state", "/command", "/mpc")
METADATA = {"params": {"duration_s": "1.0"}, "run": {"seed": "7", "backend": "mujoco"}}


def _message(i: int) -> dict:
    return {"i": np.int64(i), "q": np.full(3, float(i)), "nested": {"ok": bool(i % 2), "x": np.float32(0.5)}}


def _expected(i: int) -> dict:
    return {"i": i, "q": [float(i)] * 3, "nested": {"ok": bool(i % 2), "x": 0.5}}


def _open(path: Path, **kwargs) -> Recorder:
    rec = Recorder(path, metadata=METADATA, **kwargs)
    for topic in TOPICS:
        rec.add_channel(topic, f"quadcal{topic.replace('/', '.')}", PERMISSIVE_SCHEMA)
    return rec


def test_round_trip_messages_metadata_attachments(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    n = 200
    with _open(path, attachments=[("profile.yaml", b"name: a1\n", "text/yaml")]) as rec:
        for i in range(n):
            for topic in TOPICS:
                rec.write(topic, 1_000_000 * i, _message(i))
        rec.add_metadata("metrics", {"rmse_m": json.dumps(0.01)})
    assert rec.message_counts == dict.fromkeys(TOPICS, n)
    assert rec.blocked_s >= 0.0

    log = read_log(path)
    assert not log.truncated and log.lost is None
    assert log.metadata == {**METADATA, "metrics": {"rmse_m": "0.01"}}
    assert log.attachments == {"profile.yaml": b"name: a1\n"}
    assert set(log.channels) == set(TOPICS)
    for topic in TOPICS:
        info = log.channels[topic]
        assert (info.message_count, info.first_t_ns, info.last_t_ns) == (n, 0, 1_000_000 * (n - 1))
        assert (info.schema_name, info.message_encoding) == (f"quadcal{topic.replace('/', '.')}", "json")
    assert (log.start_ns, log.end_ns) == (0, 1_000_000 * (n - 1))
    got = list(iter_messages(path, {"/mpc"}))
    assert got == [("/mpc", 1_000_000 * i, _expected(i)) for i in range(n)]


def test_foxglove_events_and_transforms(tmp_path: Path) -> None:
    path = tmp_path / "fox.mcap"
    with Recorder(path, metadata={}) as rec:
        rec.log_event(1_500_000_000, "impulse applied", level=writer.LogLevel.WARNING)
        rec.write_transform(2_000_000_001, "world", "base", np.array([0.0, 0.1, 0.3]), (0.0, 0.0, 0.0, 1.0))
    log = read_log(path)
    assert log.channels["/events"].schema_name == "foxglove.Log"
    assert log.channels["/tf"].schema_name == "foxglove.FrameTransform"
    (_, _, event), (_, _, tf) = iter_messages(path)
    assert event["timestamp"] == {"sec": 1, "nsec": 500_000_000}
    assert (event["level"], event["message"], event["name"]) == (3, "impulse applied", "quadcal")
    assert tf["timestamp"] == {"sec": 2, "nsec": 1}
    assert tf["translation"] == {"x": 0.0, "y": 0.1, "z": 0.3}
    assert tf["rotation"] == {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}


@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
def test_context_manager_finishes_file_on_exception(tmp_path: Path, error: type[BaseException]) -> None:
    path = tmp_path / "crash.mcap"
    with pytest.raises(error), _open(path) as rec:
        for i in range(50):
            rec.write("/state", i, _message(i))
        raise error()
    log = read_log(path)
    assert not log.truncated
    assert log.channels["/state"].message_count == 50
    rec.close()  # idempotent


def test_write_returns_before_the_message_is_written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    release = threading.Event()
    encode = writer._encode

    def held_encode(msg: dict) -> bytes:
        release.wait(timeout=10)
        return encode(msg)

    monkeypatch.setattr(writer, "_encode", held_encode)
    path = tmp_path / "queued.mcap"
    rec = _open(path)
    q = np.zeros(3)
    rec.write("/state", 0, {"q": q})
    q[:] = 9.0  # the caller may reuse its buffers once write() returns
    assert rec.message_counts["/state"] == 0  # returned while the worker is still holding the message
    release.set()
    rec.close()
    assert list(iter_messages(path)) == [("/state", 0, {"q": [0.0, 0.0, 0.0]})]


def test_full_queue_blocks_instead_of_dropping(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    release = threading.Event()
    encode = writer._encode
    monkeypatch.setattr(writer, "_encode", lambda msg: release.wait(timeout=10) and encode(msg))
    path = tmp_path / "full.mcap"
    timer = threading.Timer(0.05, release.set)
    with _open(path, queue_len=2) as rec:
        timer.start()
        for i in range(20):
            rec.write("/command", i, {"i": i})
    timer.join()
    assert rec.blocked_s > 0.0
    assert read_log(path).channels["/command"].message_count == 20


def test_background_errors_reach_the_caller_and_the_file_is_finished(tmp_path: Path) -> None:
    path = tmp_path / "bad.mcap"
    with pytest.raises(TypeError, match="not JSON-encodable"), _open(path) as rec:
        rec.write("/state", 0, {"ok": 1})
        rec.write("/state", 1, {"bad": object()})
        rec.write("/state", 2, {"ok": 2})
    log = read_log(path)
    assert not log.truncated and log.channels["/state"].message_count == 2


def test_misuse_is_rejected(tmp_path: Path) -> None:
    with pytest.raises(TypeError, match="params"):
        Recorder(tmp_path / "m.mcap", metadata={"params": {"n": 3}})  # type: ignore[dict-item]
    with pytest.raises(InputError, match="cannot create log"):
        Recorder(tmp_path / "missing_dir" / "m.mcap", metadata={})
    rec = _open(tmp_path / "m.mcap")
    with pytest.raises(KeyError, match="/nope"):
        rec.write("/nope", 0, {})
    with pytest.raises(ValueError, match="already added"):
        rec.add_channel("/state", "x", PERMISSIVE_SCHEMA)
    rec.close()
    with pytest.raises(RuntimeError, match="closed"):
        rec.write("/state", 0, {})


KILLED_WRITER = textwrap.dedent(
    """
    import os, signal, sys, time
    from pathlib import Path
    from quadcal.record.writer import PERMISSIVE_SCHEMA, Recorder

    rec = Recorder(Path(sys.argv[1]), metadata={"run": {"seed": "3"}}, chunk_size_bytes=4096)
    rec.add_channel("/state", "quadcal.state", PERMISSIVE_SCHEMA)
    next_s = time.perf_counter()
    for i in range(600):
        rec.write("/state", i * 1_000_000, {"i": i, "q": [0.1 * i] * 12})
        next_s += 0.001
        time.sleep(max(0.0, next_s - time.perf_counter()))
    time.sleep(0.2)
    os.kill(os.getpid(), signal.SIGKILL)
    """
)


def test_killed_process_leaves_readable_log(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    result = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(path)], timeout=60, check=False)
    assert result.returncode != 0
    log = read_log(path)
    assert log.truncated and "no footer" in (log.lost or "")
    assert log.metadata == {"run": {"seed": "3"}}
    count = log.channels["/state"].message_count
    assert 0 < count <= 600
    assert [msg["i"] for _, _, msg in iter_messages(path)] == list(range(count))
