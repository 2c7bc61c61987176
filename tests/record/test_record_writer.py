"""Recorder: round trip, finishing on errors, the writer process (slow, failing, SIGINT) and a killed caller."""

from __future__ import annotations

import errno
import itertools
import json
import multiprocessing
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Message, Metadata
from mcap.stream_reader import StreamReader

import quadcal.record.writer as writer
from quadcal.errors import InputError
from quadcal.record.reader import LogContents, iter_messages, read_log
from quadcal.record.writer import PERMISSIVE_SCHEMA, Recorder

TOPICS = ("/state", "/command", "/mpc")
METADATA = {"params": {"duration_s": "1.0"}, "run": {"seed": "7", "backend": "mujoco"}}


def _message(i: int) -> dict:
    return {"i": np.int64(i), "q": np.full(3, float(i)), "nested": {"ok": bool(i % 2), "x": np.float32(0.5)}}


def _expected(i: int) -> dict:
    return {"i": i, "q": [float(i)] * 3, "nested": {"ok": bool(i % 2), "x": 0.5}}


def _open(path: Path, **kwargs) -> Recorder:
    """A recorder with the test topics; log times are the run times given unless time_origin_ns says otherwise."""
    rec = Recorder(path, metadata=METADATA, **{"time_origin_ns": 0, **kwargs})
    for topic in TOPICS:
        rec.add_channel(topic, f"quadcal{topic.replace('/', '.')}", PERMISSIVE_SCHEMA)
    return rec


def test_round_trip_messages_metadata_attachments(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    n = 200
    origin_ns = 1_766_100_000_123_456_789  # 2025-12-18, as a run started then would log it
    with _open(path, attachments=[("profile.yaml", b"name: a1\n", "text/yaml")], time_origin_ns=origin_ns) as rec:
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
        assert (info.message_count, info.first_t_ns, info.last_t_ns) == (n, origin_ns, origin_ns + 1_000_000 * (n - 1))
        assert (info.schema_name, info.message_encoding) == (f"quadcal{topic.replace('/', '.')}", "json")
    assert (log.start_ns, log.end_ns) == (origin_ns, origin_ns + 1_000_000 * (n - 1))
    got = list(iter_messages(path, {"/mpc"}))
    assert got == [("/mpc", origin_ns + 1_000_000 * i, _expected(i)) for i in range(n)]
    with open(path, "rb") as f:
        (attachment,) = make_reader(f).iter_attachments()
    assert (attachment.log_time, attachment.create_time) == (origin_ns, origin_ns)


def test_log_times_default_to_the_wall_clock_at_the_start(tmp_path: Path) -> None:
    path = tmp_path / "now.mcap"
    before_ns = time.time_ns()
    with _open(path, time_origin_ns=None) as rec:
        rec.write("/state", 2_000_000, _message(0))
    after_ns = time.time_ns()
    ((_, t_ns, _),) = list(iter_messages(path, {"/state"}))
    assert before_ns + 2_000_000 <= t_ns <= after_ns + 2_000_000


def test_chunks_are_zstd_with_a_data_section_crc(tmp_path: Path) -> None:
    path = tmp_path / "z.mcap"
    with _open(path, chunk_size_bytes=1024) as rec:
        for i in range(100):
            rec.write("/state", 1_000_000 * i, _message(i))
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and {c.compression for c in summary.chunk_indexes} == {"zstd"}
    with open(path, "rb") as f:
        records = list(StreamReader(f).records)
    data_end = next(r for r in records if type(r).__name__ == "DataEnd")
    assert data_end.data_section_crc != 0


def test_foxglove_events(tmp_path: Path) -> None:
    path = tmp_path / "fox.mcap"
    with Recorder(path, metadata={}, time_origin_ns=10_000_000_000) as rec:
        rec.log_event(1_500_000_000, "impulse applied", level=writer.LogLevel.WARNING)
    log = read_log(path)
    assert log.channels["/events"].schema_name == "foxglove.Log"
    ((_, t_ns, event),) = iter_messages(path)
    assert t_ns == 11_500_000_000 and event["timestamp"] == {"sec": 11, "nsec": 500_000_000}
    assert (event["level"], event["message"], event["name"]) == (3, "impulse applied", "quadcal")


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


def _hold_writer_process(monkeypatch: pytest.MonkeyPatch, hold) -> None:
    """Run `hold()` in the writer process before each message it writes (set before the Recorder forks)."""
    add_message = writer.Writer.add_message

    def held(self, *args, **kwargs):
        hold()
        add_message(self, *args, **kwargs)

    monkeypatch.setattr(writer.Writer, "add_message", held)


def test_write_returns_before_the_writer_process_writes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    release = multiprocessing.get_context("fork").Event()
    _hold_writer_process(monkeypatch, lambda: release.wait(timeout=10))
    path = tmp_path / "held.mcap"
    rec = _open(path)
    assert read_log(path).metadata == METADATA  # on disk when the constructor returns
    q = np.zeros(3)
    rec.write("/state", 0, {"q": q})
    rec.flush_batch()
    q[:] = 9.0  # the caller may reuse its buffers once write() returns
    assert rec.message_counts["/state"] == 1
    assert "/state" not in read_log(path).channels  # the writer process is still holding the message
    release.set()
    rec.close()
    assert list(iter_messages(path)) == [("/state", 0, {"q": [0.0, 0.0, 0.0]})]


def test_slow_writer_process_blocks_write_instead_of_dropping(tmp_path: Path,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    _hold_writer_process(monkeypatch, lambda: time.sleep(0.001))
    path = tmp_path / "full.mcap"
    n = 400  # 2.4 MB: more than the pipe holds
    with _open(path) as rec:
        for i in range(n):
            rec.write("/command", i, {"i": i, "pad": "x" * 6000})
    assert rec.blocked_s > 0.05
    assert [msg["i"] for _, _, msg in iter_messages(path)] == list(range(n))


def test_unencodable_message_raises_in_write(tmp_path: Path) -> None:
    path = tmp_path / "bad.mcap"
    with _open(path) as rec:
        rec.write("/state", 0, {"ok": 1})
        with pytest.raises(TypeError, match=re.escape(f"{path}: /state message at t_ns=1 is not JSON-encodable")):
            rec.write("/state", 1, {"bad": object()})
        rec.write("/state", 2, {"ok": 2})
    assert rec.message_counts["/state"] == 2
    log = read_log(path)
    assert not log.truncated and log.channels["/state"].message_count == 2
    assert [t_ns for _, t_ns, _ in iter_messages(path)] == [0, 2]


def _disk_full(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def test_writer_process_errors_reach_the_caller(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(writer.Writer, "add_message", _disk_full)
    path = tmp_path / "full_disk.mcap"
    rec = _open(path)
    deadline = time.monotonic() + 10
    with pytest.raises(OSError, match="No space left"):
        for i in itertools.count():
            assert time.monotonic() < deadline, "the writer process's error never reached write()"
            rec.write("/state", i, {"i": i})  # sends the batch (over 5 ms old) and looks for an error
            time.sleep(0.01)
    rec.close()  # raised once already
    assert read_log(path).metadata == METADATA  # the file ends where the error happened

    with pytest.raises(OSError, match="No space left"), _open(tmp_path / "full_disk_2.mcap") as rec:
        rec.write("/state", 0, {"i": 0})  # the error arrives after the last write(): close() raises it


def test_metadata_and_messages_keep_the_order_of_the_calls(tmp_path: Path) -> None:
    path = tmp_path / "order.mcap"
    with _open(path) as rec:
        for i in range(5):
            rec.write("/state", i, {"i": i})
        rec.add_metadata("middle", {"after": "5"})
        for i in range(5, 10):
            rec.write("/state", i, {"i": i})
        rec.add_metadata("end", {"after": "10"})
    with open(path, "rb") as f:
        order = [record.name if isinstance(record, Metadata) else record.log_time
                 for record in StreamReader(f).records if isinstance(record, Metadata | Message)]
    assert order == [*METADATA, 0, 1, 2, 3, 4, "middle", 5, 6, 7, 8, 9, "end"]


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
    for i in range(int(sys.argv[2])):
        rec.write("/state", i * 1_000_000, {"i": i, "q": [0.1 * i] * 12})
        next_s += 0.001
        time.sleep(max(0.0, next_s - time.perf_counter()))
    rec.flush_batch()
    os.kill(os.getpid(), signal.SIGKILL)
    """
)


def _finished(path: Path, timeout_s: float = 30.0) -> LogContents:
    """The log once its writer process, which outlives a killed caller, has finished it."""
    deadline = time.monotonic() + timeout_s
    while (log := read_log(path)).truncated:
        assert time.monotonic() < deadline, f"the log was never finished: {log.lost}"
        time.sleep(0.05)
    return log


def test_killed_process_leaves_a_complete_log(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    n = 300
    result = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(path), str(n)], timeout=60, check=False)
    assert result.returncode == -signal.SIGKILL
    log = _finished(path)
    assert log.metadata == {"run": {"seed": "3"}}
    assert log.channels["/state"].message_count == n
    assert [msg["i"] for _, _, msg in iter_messages(path)] == list(range(n))
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()  # through the footer
    assert summary is not None and summary.statistics.message_count == n


SIGINT_WRITER = textwrap.dedent(
    """
    import os, signal, sys
    from pathlib import Path
    from quadcal.record.writer import PERMISSIVE_SCHEMA, Recorder

    with Recorder(Path(sys.argv[1]), metadata={}) as rec:  # the writer process keeps Python's Ctrl-C handler
        # as the runner does; os.write, since the signal may land while print("ready") is still flushing
        signal.signal(signal.SIGINT, lambda *_: os.write(1, b"SIGINT\\n"))
        rec.add_channel("/state", "quadcal.state", PERMISSIVE_SCHEMA)
        for i in range(100):
            rec.write("/state", i, {"i": i})
        rec.flush_batch()
        print("ready", flush=True)
        sys.stdin.readline()  # the test sends SIGINT to the process group meanwhile
        for i in range(100, 200):
            rec.write("/state", i, {"i": i})
    """
)


def test_sigint_to_the_process_group_does_not_stop_the_writer_process(tmp_path: Path) -> None:
    path = tmp_path / "sigint.mcap"
    proc = subprocess.Popen([sys.executable, "-c", SIGINT_WRITER, str(path)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert proc.stdout.readline() == "ready\n"
        os.killpg(proc.pid, signal.SIGINT)
        assert proc.stdout.readline() == "SIGINT\n"
        time.sleep(0.1)  # a writer process that did not ignore it is gone by now
        out, _ = proc.communicate("go\n", timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
    assert proc.returncode == 0, out
    log = read_log(path)
    assert not log.truncated and log.channels["/state"].message_count == 200


def test_float_arrays_are_stored_at_float32_precision(tmp_path: Path) -> None:
    """Lists of floats (at any depth, NaN as null) read back as the nearest float32; scalars, ints, bools and
    mixed lists unchanged."""
    path = tmp_path / "f32.mcap"
    x = 0.1234567890123456789
    # x is in [1/16, 1/8), where float32 steps by 2**-27: x * 2**27 = 16570089.73, so its float32 is
    # 16570090 * 2**-27. The log holds the shortest decimal that rounds to that: 0.12345679 (* 2**27 =
    # 16570089.9), while 0.1234568 (* 2**27 = 16570100.5) is another float32.
    nearest_f32 = 0.12345679
    assert np.float32(nearest_f32) == np.float32(16570090 * 2.0**-27) != np.float32(0.1234568)
    msg = {"t_s": x, "q": np.array([x, np.nan, -x]), "rows": [[x, 1.0], [2.0, x]], "contact": np.array([1, 0]),
           "flags": [True, False], "mixed": [1, x], "nested": {"v": [x]}, "empty": []}
    with _open(path) as rec:
        rec.write("/state", 0, msg)
    ((_, _, got),) = iter_messages(path)
    assert got == {"t_s": x, "q": [nearest_f32, None, -nearest_f32], "rows": [[nearest_f32, 1.0], [2.0, nearest_f32]],
                   "contact": [1, 0], "flags": [True, False], "mixed": [1, x], "nested": {"v": [nearest_f32]},
                   "empty": []}
