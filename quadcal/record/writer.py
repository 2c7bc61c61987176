"""MCAP recorder for a 1 kHz control loop: the caller encodes, a child process owns the file.

`write()` encodes the message to JSON at once (orjson; numpy arrays natively) and appends it to a batch in
the caller: a fixed header (kind, channel id, log time, sequence, payload size) and the payload. The batch
goes down a pipe to a forked writer process once it holds 16 KiB or is 5 ms old (or on `flush_batch()`),
so a 1 kHz loop makes about one system call every few ticks and runs no recorder Python code in its own
process between ticks (a recorder thread used to hold the GIL while the loop waited in MuJoCo's step).
Channel registration, metadata and the stop record travel on the same stream, so the file holds the
records in the order of the calls.

The writer process owns the file and the mcap Writer: it writes the records in order, pushes each
completed chunk to the file, ends a chunk after `max_chunk_age_s` on a quiet log, and finishes the file
(footer and summary) on the stop record or when the pipe reaches end-of-file because the control process
died, even by SIGKILL. It runs in a session of its own and ignores SIGINT, SIGTERM and SIGHUP, so neither
Ctrl-C nor a SIGKILL of the run's process group (nor a closed terminal) reaches it: it finishes the file
whatever happens to the control process. It runs as SCHED_BATCH: it gets its share of the CPU, but its
wake-ups never preempt the control loop.
A killed control process therefore leaves a complete MCAP with everything it had sent; only the unsent
batch (at most 16 KiB or 5 ms) is lost. Metadata and attachments given to the constructor are written by
the caller before the fork and are on disk when the constructor returns.

With a `live` address the writer process also serves the log's channels over the Foxglove WebSocket protocol
(quadcal.record.live): the stored messages go on a bounded queue to a sender thread there, dropped and counted
when it is full, so the live view adds nothing to the caller's process; the counts come back as `live_stats`.

Channels are JSON-schema + JSON, so Foxglove opens them. The writer process stores every array of floats at
float32 precision (the shortest decimal that reads back as the same float32; NaN and ±inf as null): that is
what the robot's own wire carries (LowState is float32), a relative 6e-8, and against float64 digits, which no
compressor shrinks, it takes the log to 0.44 of the old lz4 logs (0.60 with float64), for about 15 µs of the
writer process per message. Scalars (times, metrics) keep float64, and so do topics whose name holds
EXACT_TOPIC_MARK (an experiment's trace, from which `quadcal log report` recomputes the metrics to the digit).
Log times are the wall-clock time at which the run started (`time_origin_ns`, ns since the Unix epoch) plus the
run time the caller gives, so a viewer
shows the date of the run; the attachments carry the origin as their times. Chunks are zstd-compressed and the
data section carries its CRC.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import multiprocessing
import os
import pickle
import select
import signal
import struct
import time
from collections.abc import Iterator, Mapping, Sequence
from enum import IntEnum
from multiprocessing.connection import Connection
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

import numpy as np
import orjson
from mcap.writer import CompressionType, Writer

from quadcal import __version__
from quadcal.errors import InputError
from quadcal.record.live import LiveAddress, LiveReady, LiveSender, LiveStats

EVENTS_TOPIC = "/events"

LOG_SCHEMA_NAME = "foxglove.Log"
LOG_SCHEMA: dict[str, Any] = {
    "title": LOG_SCHEMA_NAME,
    "type": "object",
    "properties": {
        "timestamp": {"type": "object", "description": "time since the Unix epoch", "properties": {
            "sec": {"type": "integer", "description": "s"}, "nsec": {"type": "integer", "description": "ns"}}},
        "level": {"type": "integer", "enum": [0, 1, 2, 3, 4, 5],
                  "description": "1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
        "message": {"type": "string", "description": "the event"},
        "name": {"type": "string", "description": "who logged it"},
        "file": {"type": "string", "description": "source file (empty)"},
        "line": {"type": "integer", "description": "source line (0)"},
    },
}
COMPRESSION = CompressionType.ZSTD  # 0.6 of lz4's size on these JSON payloads (float64), in the writer process

PERMISSIVE_SCHEMA: dict[str, Any] = {"type": "object"}


class LogLevel(IntEnum):
    """Foxglove log levels (foxglove.Log `level`)."""

    DEBUG = 1
    INFO = 2
    WARNING = 3
    ERROR = 4
    FATAL = 5


def foxglove_time(t_ns: int) -> dict[str, int]:
    """A nanosecond time as Foxglove's JSON {sec, nsec}."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def float32_arrays(value: Any) -> Any:
    """`value` (decoded JSON) with every list of floats (nulls allowed, at least one float) as a float32 array,
    at any depth; other values unchanged."""
    if type(value) is list:
        if value and _FLOAT_OR_NULL.issuperset(map(type, value)) and any(type(x) is float for x in value):
            return np.array(value, dtype=np.float32)  # None -> NaN, written back as null
        return [float32_arrays(x) for x in value]
    if type(value) is dict:
        return {key: float32_arrays(x) for key, x in value.items()}
    return value


_FLOAT_OR_NULL = frozenset((float, type(None)))
EXACT_TOPIC_MARK = "/trace/"


def _stored(payload: bytes) -> bytes:
    """A caller's JSON payload as the log stores it: arrays of floats at float32 precision."""
    return orjson.dumps(float32_arrays(orjson.loads(payload)), option=orjson.OPT_SERIALIZE_NUMPY)


def _to_builtin(value: Any) -> Any:
    """json `default` hook: numpy arrays and scalars to Python lists and numbers."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON-encodable")


def _encode(msg: Mapping[str, Any]) -> bytes:
    """One message as compact JSON bytes (orjson: numpy arrays natively, NaN and ±inf as null)."""
    return orjson.dumps(msg, default=_to_builtin, option=orjson.OPT_SERIALIZE_NUMPY)


# One batched record: kind, channel id, log time (ns), sequence, payload size; then the payload.
_HEADER = struct.Struct("<BHQII")
_MESSAGE, _CHANNEL, _METADATA, _STOP = range(4)
_Record = tuple[int, int, int, int, bytes]

_BATCH_BYTES = 16 * 1024  # send the batch once it holds this much ...
_BATCH_AGE_NS = 5_000_000  # ... or when the last send is this long ago
_PIPE_BYTES = 1 << 20  # the pipe absorbs a writer process that falls behind (~0.3 s of a 1 kHz run)
_READ_BYTES = 64 * 1024
_JOIN_TIMEOUT_S = 30.0
_LIVE_START_TIMEOUT_S = 10.0
_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}


class Recorder:
    """Writes an MCAP log without stalling the caller; use as a context manager so the file is always finished.

    Call it from one thread. `write()` never drops data: when the writer process falls behind and the pipe
    is full, sending blocks; the time spent sending adds up in `blocked_s`. Errors in the writer process
    (a full disk) are raised by a later `write()` (it checks whenever it sends a batch) or by `close()`.
    """

    def __init__(
        self,
        path: Path,
        *,
        metadata: Mapping[str, Mapping[str, str]],
        attachments: Sequence[tuple[str, bytes, str]] = (),
        chunk_size_bytes: int = 64 * 1024,
        max_chunk_age_s: float = 1.0,
        time_origin_ns: int | None = None,
        live: LiveAddress | None = None,
    ) -> None:
        """Create `path` with `metadata` (name -> {key: value}) and `attachments` (name, data, media type) on disk,
        then fork the writer process.

        `max_chunk_age_s` bounds how long a message the writer process has received can sit in an unfinished
        chunk on a quiet log. `time_origin_ns` (ns since the Unix epoch, default now) is added to every log time.
        With `live`, the writer process serves the log live there; an InputError when it cannot listen (the
        log is then finished, empty).
        """
        self.path = Path(path)
        self.time_origin_ns = time.time_ns() if time_origin_ns is None else int(time_origin_ns)
        sections = {name: _checked_metadata(name, data) for name, data in metadata.items()}
        file, writer = _start_log(self.path, sections, attachments, chunk_size_bytes, self.time_origin_ns)
        with file:  # the writer process has its own copy; this one is closed once it is forked
            read_fd, self._fd = os.pipe()
            with contextlib.suppress(OSError):
                fcntl.fcntl(self._fd, fcntl.F_SETPIPE_SZ, _PIPE_BYTES)
            context = multiprocessing.get_context("fork")
            self._errors, errors_out = context.Pipe(duplex=False)
            self._process = context.Process(
                target=_serve, args=(read_fd, self._fd, errors_out, writer, file, max_chunk_age_s, live),
                name="quadcal-recorder", daemon=True)
            mask = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)  # the child starts with them blocked
            try:
                self._process.start()
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, mask)
                os.close(read_fd)
                errors_out.close()

        self._batch = bytearray()
        self._sent_ns = time.monotonic_ns()
        self._channel_ids: dict[str, int] = {}
        self.message_counts: dict[str, int] = {}
        self.blocked_s = 0.0
        self._closed = False
        self.live_stats: LiveStats | None = None  # after close(), when served live
        if live is not None:
            self._await_live(live)

    def _await_live(self, live: LiveAddress) -> None:
        """Wait for the writer process's server to listen; if it cannot, finish the log and raise InputError."""
        try:
            ready = self._errors.recv() if self._errors.poll(_LIVE_START_TIMEOUT_S) else None
        except EOFError:
            ready = f"the writer process exited (code {self._process.exitcode})"
        if isinstance(ready, LiveReady):
            return
        self._closed = True
        os.close(self._fd)
        self._process.join(_JOIN_TIMEOUT_S)
        reason = f"{ready}" if ready is not None else f"no answer within {_LIVE_START_TIMEOUT_S:.0f} s"
        raise InputError(f"--live {live.host}:{live.port}: cannot serve the live view: {reason}")

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def add_channel(self, topic: str, schema_name: str, json_schema: Mapping[str, Any]) -> None:
        """Register `topic` with a JSON schema (use PERMISSIVE_SCHEMA for free-form messages)."""
        if topic in self._channel_ids:
            raise ValueError(f"channel {topic!r} already added")
        channel = len(self._channel_ids)
        schema = json.dumps(json_schema).encode()
        self._append(_CHANNEL, channel, 0, 0, pickle.dumps((topic, schema_name, schema)))
        self._channel_ids[topic] = channel
        self.message_counts[topic] = 0

    def write(self, topic: str, t_ns: int, msg: dict[str, Any]) -> None:
        """Encode one message at run time `t_ns` (log time: time_origin_ns + t_ns) and batch it; it reaches the
        writer process with the next batch sent.

        Values may hold numpy arrays and scalars; they are encoded here, so the caller may reuse its buffers.
        Raises TypeError for a message that cannot be encoded (nothing is recorded for it).
        """
        channel = self._channel_ids.get(topic)
        if channel is None:
            raise KeyError(f"unknown topic {topic!r}; call add_channel first")
        try:
            payload = _encode(msg)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"{self.path}: {topic} message at t_ns={t_ns} is not JSON-encodable: {exc}") from exc
        count = self.message_counts[topic]
        self._append(_MESSAGE, channel, self.time_origin_ns + int(t_ns), count % 2**32, payload)
        self.message_counts[topic] = count + 1

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a metadata record (e.g. metrics after the loop), after every message written so far."""
        checked = _checked_metadata(name, data)
        self._append(_METADATA, 0, 0, 0, pickle.dumps((name, checked)))

    def log_event(self, t_ns: int, message: str, level: int = LogLevel.INFO, name: str = "quadcal") -> None:
        """Write a foxglove.Log message on /events at run time `t_ns` (level 1 DEBUG … 5 FATAL)."""
        if EVENTS_TOPIC not in self._channel_ids:
            self.add_channel(EVENTS_TOPIC, LOG_SCHEMA_NAME, LOG_SCHEMA)
        event = {
            "timestamp": foxglove_time(self.time_origin_ns + int(t_ns)),
            "level": int(level),
            "message": message,
            "name": name,
            "file": "",
            "line": 0,
        }
        self.write(EVENTS_TOPIC, t_ns, event)

    def flush_batch(self) -> None:
        """Send the batch to the writer process now, e.g. before a pause in writing; raises its pending error."""
        if self._closed:
            raise RuntimeError(f"{self.path}: recorder is closed")
        self._send()
        self._raise_pending()

    def close(self) -> None:
        """Send the batch and the stop record and wait for the writer process to finish the file; idempotent.

        Raises an error of the writer process that no `write()` has raised yet.
        """
        if self._closed:
            return
        self._closed = True
        try:
            self._batch += _HEADER.pack(_STOP, 0, 0, 0, 0)
            self._send()
        finally:
            os.close(self._fd)
            self._process.join(_JOIN_TIMEOUT_S)
            if self._process.exitcode is None:
                self._process.kill()
                self._process.join()
                raise RuntimeError(f"{self.path}: the writer process did not finish the log within "
                                   f"{_JOIN_TIMEOUT_S:.0f} s and was killed; the log has no summary")
        self._raise_pending()

    def _append(self, kind: int, channel: int, t_ns: int, sequence: int, payload: bytes) -> None:
        """Batch one record (in one step, so an interrupt cannot leave half a record); send if it is due."""
        if self._closed:
            raise RuntimeError(f"{self.path}: recorder is closed")
        self._batch += _HEADER.pack(kind, channel, t_ns, sequence, len(payload)) + payload
        if len(self._batch) >= _BATCH_BYTES or time.monotonic_ns() - self._sent_ns >= _BATCH_AGE_NS:
            self._send()
            self._raise_pending()

    def _send(self) -> None:
        """Write the whole batch to the pipe; a partial write leaves the rest batched (the stream stays whole)."""
        start_s = time.perf_counter()
        try:
            while self._batch:
                del self._batch[: os.write(self._fd, self._batch)]
        except BrokenPipeError:
            self._process.join(_JOIN_TIMEOUT_S)
            self._raise_pending()
            raise RuntimeError(f"{self.path}: the writer process exited (code {self._process.exitcode}); "
                               "the log ends early") from None
        self._sent_ns = time.monotonic_ns()
        self.blocked_s += time.perf_counter() - start_s

    def _raise_pending(self) -> None:
        """Raise the error the writer process reported, if any (it reports its first one only); keep the live
        view's counts it sends when it finishes the file."""
        while self._errors.poll():
            try:
                report = self._errors.recv()
            except EOFError:  # the writer process has exited without one
                return
            if isinstance(report, LiveStats):
                self.live_stats = report
                continue
            report.add_note(f"{self.path}: in the recorder's writer process")
            raise report


def _start_log(path: Path, sections: Mapping[str, dict[str, str]], attachments: Sequence[tuple[str, bytes, str]],
               chunk_size_bytes: int, time_origin_ns: int) -> tuple[BinaryIO, Writer]:
    """Create the file and write the header, metadata and attachments to disk."""
    try:
        file = open(path, "wb")
    except OSError as exc:
        raise InputError(f"{path}: cannot create log ({exc.strerror})") from exc
    writer = Writer(file, chunk_size=chunk_size_bytes, compression=COMPRESSION, enable_data_crcs=True)
    writer.start(library=f"quadcal {__version__}")
    for name, section in sections.items():
        writer.add_metadata(name, section)
    for name, data, media_type in attachments:
        writer.add_attachment(time_origin_ns, time_origin_ns, name, media_type, data)
    file.flush()
    return file, writer


def _serve(read_fd: int, write_fd: int, errors: Connection, writer: Writer, file: BinaryIO,
           max_chunk_age_s: float, live: LiveAddress | None) -> None:
    """The writer process: start the live server (reporting LiveReady or why not), write the records from
    `read_fd` in order, then finish the file and report the live counts.

    After an error it reports the error and stops writing, but reads on to the stop record or end-of-file,
    so the caller never blocks on a full pipe.
    """
    os.setsid()  # out of the run's process group and session: a signal to the group leaves the writer be
    for signum in _STOP_SIGNALS:  # the control process decides when the log ends (stop record or its death)
        signal.signal(signum, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)  # blocked by the caller around the fork
    os.close(write_fd)  # so the pipe reaches end-of-file when the caller's process dies
    os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))  # waking up, it never preempts the control loop
    sender = None
    if live is not None:
        try:
            sender = LiveSender(live)
        except Exception as exc:  # reported by the caller in one line; the log goes on without a live view
            errors.send(RuntimeError(f"{type(exc).__name__}: {exc}") if not isinstance(exc, OSError) else exc)
        else:
            errors.send(LiveReady(sender.url))
    batches = _batches(read_fd, max_chunk_age_s)
    try:
        _write(batches, writer, file, max_chunk_age_s, sender)
        if sender is not None:
            errors.send(sender.close())
    except Exception as exc:
        try:
            errors.send(exc)
        except Exception:  # an exception that does not pickle
            errors.send(RuntimeError(f"{type(exc).__name__}: {exc}"))
        for _ in batches:
            pass
        with contextlib.suppress(OSError):
            file.close()


def _write(batches: Iterator[list[_Record]], writer: Writer, file: BinaryIO, max_chunk_age_s: float,
           sender: LiveSender | None) -> None:
    """Write the records (and offer the messages to `sender`), pushing completed chunks to the file as they
    come, then finish and close the file."""
    channel_ids: list[int] = []  # the mcap channel id of each of the caller's channel ids
    exact: list[bool] = []  # whether a channel keeps float64 arrays
    live_channels: list[Any] = []  # and its live channel
    last_flush_s = time.monotonic()
    for batch in batches:
        for kind, channel, t_ns, sequence, payload in batch:
            if kind == _MESSAGE:
                stored = payload if exact[channel] else _stored(payload)
                writer.add_message(channel_ids[channel], t_ns, stored, t_ns, sequence)
                if sender is not None:
                    sender.offer(live_channels[channel], t_ns, stored)
            elif kind == _CHANNEL:
                topic, schema_name, schema = pickle.loads(payload)
                schema_id = writer.register_schema(schema_name, "jsonschema", schema)
                channel_ids.append(writer.register_channel(topic, "json", schema_id))
                exact.append(EXACT_TOPIC_MARK in topic)
                if sender is not None:
                    live_channels.append(sender.add_channel(topic, schema_name, schema))
            else:
                writer.flush()  # metadata: end the open chunk first, so the file keeps the order of the calls
                writer.add_metadata(*pickle.loads(payload))
        if time.monotonic() - last_flush_s > max_chunk_age_s:
            writer.flush()
            last_flush_s = time.monotonic()
        else:
            file.flush()
    writer.finish()
    file.close()


def _batches(fd: int, timeout_s: float) -> Iterator[list[_Record]]:
    """The records arriving on `fd`, one list per read ([] after `timeout_s` without data), until the stop
    record or end-of-file (a record cut short by the caller's death is dropped)."""
    poller = select.poll()
    poller.register(fd, select.POLLIN)
    pending = bytearray()
    while True:
        if not poller.poll(1e3 * timeout_s):
            yield []
            continue
        data = os.read(fd, _READ_BYTES)
        if not data:
            return
        pending += data
        records: list[_Record] = []
        offset = 0
        while len(pending) - offset >= _HEADER.size:
            kind, channel, t_ns, sequence, size = _HEADER.unpack_from(pending, offset)
            if kind == _STOP:
                yield records
                return
            end = offset + _HEADER.size + size
            if end > len(pending):
                break
            records.append((kind, channel, t_ns, sequence, bytes(pending[offset + _HEADER.size : end])))
            offset = end
        del pending[:offset]
        yield records


def _checked_metadata(name: str, data: Mapping[str, str]) -> dict[str, str]:
    """A metadata section as a plain dict, rejecting non-string keys or values."""
    bad = [key for key, value in data.items() if not isinstance(key, str) or not isinstance(value, str)]
    if bad:
        raise TypeError(f"metadata {name!r}: keys and values must be str (bad: {bad[:3]})")
    return dict(data)
