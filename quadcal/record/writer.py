"""MCAP recorder for a 1 kHz control loop: `write()` only enqueues; a background thread encodes and writes.

Channels are JSON-schema + JSON, so Foxglove opens them. Metadata and attachments given to the
constructor are written first, so even a killed run keeps them; chunks are small and pushed to the
file as soon as they are complete, so a kill loses at most the open chunk and the queue.
"""

from __future__ import annotations

import importlib.util
import json
import queue
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from enum import IntEnum
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import orjson
from mcap.writer import CompressionType, Writer

from quadcal import __version__
from quadcal.errors import InputError

EVENTS_TOPIC = "/events"
TF_TOPIC = "/tf"

_TIME_SCHEMA = {
    "type": "object",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
}
_VECTOR3_SCHEMA = {
    "type": "object",
    "properties": {axis: {"type": "number"} for axis in "xyz"},
}
_QUATERNION_SCHEMA = {
    "type": "object",
    "properties": {axis: {"type": "number"} for axis in "xyzw"},
}

LOG_SCHEMA_NAME = "foxglove.Log"
LOG_SCHEMA: dict[str, Any] = {
    "title": LOG_SCHEMA_NAME,
    "type": "object",
    "properties": {
        "timestamp": _TIME_SCHEMA,
        "level": {"type": "integer", "enum": [0, 1, 2, 3, 4, 5]},
        "message": {"type": "string"},
        "name": {"type": "string"},
        "file": {"type": "string"},
        "line": {"type": "integer"},
    },
}

FRAME_TRANSFORM_SCHEMA_NAME = "foxglove.FrameTransform"
FRAME_TRANSFORM_SCHEMA: dict[str, Any] = {
    "title": FRAME_TRANSFORM_SCHEMA_NAME,
    "type": "object",
    "properties": {
        "timestamp": _TIME_SCHEMA,
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": _VECTOR3_SCHEMA,
        "rotation": _QUATERNION_SCHEMA,
    },
}

PERMISSIVE_SCHEMA: dict[str, Any] = {"type": "object"}


class LogLevel(IntEnum):
    """Foxglove log levels (foxglove.Log `level`)."""

    DEBUG = 1
    INFO = 2
    WARNING = 3
    ERROR = 4
    FATAL = 5


def pick_compression() -> CompressionType:
    """The fastest chunk compression mcap can use here: lz4, else zstd, else none."""
    if importlib.util.find_spec("lz4") is not None:
        return CompressionType.LZ4
    if importlib.util.find_spec("zstandard") is not None:
        return CompressionType.ZSTD
    return CompressionType.NONE


def foxglove_time(t_ns: int) -> dict[str, int]:
    """A nanosecond time as Foxglove's JSON {sec, nsec}."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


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


def _snapshot(value: Any) -> Any:
    """Copy the mutable numpy arrays in a message so the caller may reuse its buffers after write()."""
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, dict):
        return {key: _snapshot(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_snapshot(item) for item in value]
    return value


_Message = tuple[str, int, dict[str, Any]]
_Op = Callable[[], None]
_STOP = None


class Recorder:
    """Writes an MCAP log without stalling the caller; use as a context manager so the file is always finished.

    `write()` never drops data: when the queue is full it blocks, and the time spent blocked adds up in
    `blocked_s`. Errors from the background thread (an unencodable message, a full disk) are raised by
    the next `write()` or by `close()`.
    """

    def __init__(
        self,
        path: Path,
        *,
        metadata: Mapping[str, Mapping[str, str]],
        attachments: Sequence[tuple[str, bytes, str]] = (),
        chunk_size_bytes: int = 64 * 1024,
        queue_len: int = 10_000,
        max_chunk_age_s: float = 1.0,
    ) -> None:
        """Open `path` and write `metadata` (name -> {key: value}) and `attachments` (name, data, media type).

        `max_chunk_age_s` bounds how long a message can sit in an unfinished chunk on a quiet log.
        """
        self.path = Path(path)
        sections = {name: _checked_metadata(name, data) for name, data in metadata.items()}
        try:
            self._file = open(self.path, "wb")
        except OSError as exc:
            raise InputError(f"{self.path}: cannot create log ({exc.strerror})") from exc
        self._writer = Writer(self._file, chunk_size=chunk_size_bytes, compression=pick_compression())
        self._writer.start(library=f"quadcal {__version__}")
        for name, data in sections.items():
            self._writer.add_metadata(name, data)
        now_ns = time.time_ns()
        for name, data, media_type in attachments:
            self._writer.add_attachment(now_ns, now_ns, name, media_type, data)
        self._file.flush()

        self._max_chunk_age_s = max_chunk_age_s
        self._queue: queue.Queue[_Message | _Op | None] = queue.Queue(maxsize=queue_len)
        self._topics: set[str] = set()
        self._channel_ids: dict[str, int] = {}
        self.message_counts: dict[str, int] = {}
        self.blocked_s = 0.0
        self._error: BaseException | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._serve, name="quadcal-recorder", daemon=True)
        self._thread.start()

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
        if topic in self._topics:
            raise ValueError(f"channel {topic!r} already added")
        self._topics.add(topic)
        self.message_counts[topic] = 0
        schema_bytes = json.dumps(json_schema).encode()

        def register() -> None:
            schema_id = self._writer.register_schema(schema_name, "jsonschema", schema_bytes)
            self._channel_ids[topic] = self._writer.register_channel(topic, "json", schema_id)

        self._put(register)

    def write(self, topic: str, t_ns: int, msg: dict[str, Any]) -> None:
        """Enqueue one message and return before it is written.

        Values may hold numpy arrays and scalars; arrays are copied here, so the caller may reuse its buffers.
        """
        if topic not in self._topics:
            raise KeyError(f"unknown topic {topic!r}; call add_channel first")
        self._put((topic, t_ns, _snapshot(msg)))

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a metadata record (e.g. metrics after the loop), after every message written so far."""
        checked = _checked_metadata(name, data)
        self._put(lambda: self._writer.add_metadata(name, checked))

    def log_event(self, t_ns: int, message: str, level: int = LogLevel.INFO, name: str = "quadcal") -> None:
        """Write a foxglove.Log message on /events (level 1 DEBUG … 5 FATAL)."""
        if EVENTS_TOPIC not in self._topics:
            self.add_channel(EVENTS_TOPIC, LOG_SCHEMA_NAME, LOG_SCHEMA)
        event = {
            "timestamp": foxglove_time(t_ns),
            "level": int(level),
            "message": message,
            "name": name,
            "file": "",
            "line": 0,
        }
        self.write(EVENTS_TOPIC, t_ns, event)

    def write_transform(
        self,
        t_ns: int,
        parent: str,
        child: str,
        translation_m: Sequence[float],
        rotation_xyzw: Sequence[float],
    ) -> None:
        """Write a foxglove.FrameTransform on /tf: `child` in `parent`, quaternion as (x, y, z, w)."""
        if TF_TOPIC not in self._topics:
            self.add_channel(TF_TOPIC, FRAME_TRANSFORM_SCHEMA_NAME, FRAME_TRANSFORM_SCHEMA)
        x, y, z = (float(v) for v in translation_m)
        qx, qy, qz, qw = (float(v) for v in rotation_xyzw)
        transform = {
            "timestamp": foxglove_time(t_ns),
            "parent_frame_id": parent,
            "child_frame_id": child,
            "translation": {"x": x, "y": y, "z": z},
            "rotation": {"x": qx, "y": qy, "z": qz, "w": qw},
        }
        self.write(TF_TOPIC, t_ns, transform)

    def close(self) -> None:
        """Drain the queue, finish and close the file; idempotent. Raises a pending background error."""
        if not self._closed:
            self._closed = True
            self._queue.put(_STOP)
            self._thread.join()
            try:
                self._writer.finish()
            finally:
                self._file.close()
        self._raise_pending()

    def _put(self, item: _Message | _Op) -> None:
        """Enqueue without dropping; time spent waiting on a full queue adds to blocked_s."""
        if self._closed:
            raise RuntimeError(f"{self.path}: recorder is closed")
        self._raise_pending()
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            start_s = time.perf_counter()
            self._queue.put(item)
            self.blocked_s += time.perf_counter() - start_s

    def _raise_pending(self) -> None:
        error, self._error = self._error, None
        if error is not None:
            raise error

    def _serve(self) -> None:
        """Background loop until the stop sentinel; errors are kept for the caller, never lost."""
        last_flush_s = time.monotonic()
        while True:
            try:
                item = self._queue.get(timeout=self._max_chunk_age_s)
            except queue.Empty:
                pass
            else:
                if item is _STOP:
                    return
                self._guarded(lambda: self._handle(item))
            if self._queue.empty():
                if time.monotonic() - last_flush_s > self._max_chunk_age_s:
                    self._guarded(self._writer.flush)
                    last_flush_s = time.monotonic()
                else:
                    self._guarded(self._file.flush)

    def _handle(self, item: _Message | _Op) -> None:
        if not isinstance(item, tuple):
            item()
            return
        topic, t_ns, msg = item
        try:
            data = _encode(msg)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"{self.path}: {topic} message at t_ns={t_ns} is not JSON-encodable: {exc}") from exc
        count = self.message_counts[topic]
        self._writer.add_message(self._channel_ids[topic], t_ns, data, t_ns, count % 2**32)
        self.message_counts[topic] = count + 1

    def _guarded(self, op: _Op) -> None:
        """Run `op` on the background thread, keeping its first exception for the caller."""
        try:
            op()
        except Exception as exc:  # re-raised in the caller's thread by _raise_pending
            if self._error is None:
                self._error = exc


def _checked_metadata(name: str, data: Mapping[str, str]) -> dict[str, str]:
    """A metadata section as a plain dict, rejecting non-string keys or values."""
    bad = [key for key, value in data.items() if not isinstance(key, str) or not isinstance(value, str)]
    if bad:
        raise TypeError(f"metadata {name!r}: keys and values must be str (bad: {bad[:3]})")
    return dict(data)
