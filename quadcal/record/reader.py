"""Read MCAP logs, complete or cut short.

A finished file is summarized from its summary section (statistics and indexes, no message decoding).
A file without a footer (a killed or crashed run) is read record by record up to the break, and
everything before the break is kept.
"""

from __future__ import annotations

import operator
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from functools import reduce
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import orjson
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, ChunkIndex, McapRecord, Message, MessageIndex, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.summary import Summary

from quadcal.errors import LogError

MAGIC = b"\x89MCAP0\r\n"
# What a damaged record or chunk raises while being parsed or decompressed (lz4 raises RuntimeError).
_BROKEN = (EndOfFile, McapError, struct.error, RuntimeError, ValueError)


@dataclass(frozen=True)
class ChannelInfo:
    """One topic: its schema, encoding and message count; times are None when it has no messages."""

    topic: str
    schema_name: str
    message_encoding: str
    message_count: int
    first_t_ns: int | None
    last_t_ns: int | None


@dataclass
class LogContents:
    """Everything but the messages. `lost` says what could not be read when `truncated`."""

    path: Path
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    channels: dict[str, ChannelInfo] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None
    truncated: bool = False
    lost: str | None = None


def read_log(path: Path) -> LogContents:
    """Metadata, attachments and per-topic counts of a log; raises LogError if it is not an MCAP file."""
    path = Path(path)
    _check_magic(path)
    with open(path, "rb") as f:
        contents = _read_indexed(path, f)
    return contents if contents is not None else _read_streamed(path)


def iter_messages(path: Path, topics: set[str] | None = None) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """(topic, t_ns, message) for JSON channels in file order, up to the break in a truncated file."""
    path = Path(path)
    _check_magic(path)
    scan = _Scan(path)
    for record in scan.records():
        if isinstance(record, Message):
            channel = scan.channels.get(record.channel_id)
            if channel is None or channel.message_encoding != "json":
                continue
            if topics is None or channel.topic in topics:
                try:
                    msg = orjson.loads(record.data)
                except ValueError as exc:
                    raise LogError(f"{path}: {channel.topic} message at t_ns={record.log_time} is not JSON") from exc
                yield channel.topic, record.log_time, msg


def topic_arrays(path: Path, topic: str, fields: list[str]) -> dict[str, np.ndarray]:
    """Stack numeric fields ("a.b" for nested keys) of one topic; also "t_ns" (int64) and "t_s" (float).

    Scalars give shape (N,), fixed-length lists (N, ...). Raises LogError for a missing or ragged field.
    """
    times_ns: list[int] = []
    values: dict[str, list[Any]] = {name: [] for name in fields}
    key_paths = {name: name.split(".") for name in fields}
    for _, t_ns, msg in iter_messages(path, {topic}):
        times_ns.append(t_ns)
        for name, keys in key_paths.items():
            try:
                values[name].append(reduce(operator.getitem, keys, msg))
            except (KeyError, TypeError) as exc:
                raise LogError(f"{path}: {topic} message at t_ns={t_ns} has no field {name!r}") from exc
    t_ns_array = np.asarray(times_ns, dtype=np.int64)
    arrays = {"t_ns": t_ns_array, "t_s": t_ns_array * 1e-9}
    for name, column in values.items():
        try:
            arrays[name] = np.asarray(column, dtype=float)
        except (TypeError, ValueError) as exc:
            raise LogError(f"{path}: {topic} field {name!r} is not a fixed-shape number ({exc})") from exc
    return arrays


def _check_magic(path: Path) -> None:
    try:
        with open(path, "rb") as f:
            head = f.read(len(MAGIC))
    except FileNotFoundError:
        raise LogError(f"{path}: log file not found") from None
    except OSError as exc:
        raise LogError(f"{path}: cannot read log ({exc.strerror})") from None
    if head != MAGIC:
        raise LogError(f"{path}: not an MCAP file (bad magic {head[:8]!r})")


def _read_indexed(path: Path, f: BinaryIO) -> LogContents | None:
    """Contents from the summary section, or None when the file has no usable one."""
    f.seek(-len(MAGIC), 2)
    if f.read() != MAGIC:
        return None
    try:
        return _from_summary(path, f)
    except (*_BROKEN, OSError):
        return None


def _from_summary(path: Path, f: BinaryIO) -> LogContents | None:
    f.seek(0)
    reader = SeekingReader(f)
    summary = reader.get_summary()
    if summary is None or summary.statistics is None or not summary.chunk_indexes:
        return None
    if any(not index.message_index_offsets for index in summary.chunk_indexes):
        return None
    stats = summary.statistics
    contents = LogContents(path=path)
    for record in reader.iter_metadata():
        contents.metadata.setdefault(record.name, {}).update(record.metadata)
    for attachment in reader.iter_attachments():
        contents.attachments[attachment.name] = attachment.data
    for channel_id, channel in summary.channels.items():
        count = stats.channel_message_counts.get(channel_id, 0)
        first, last = _channel_time_range(f, summary, channel_id) if count else (None, None)
        _add_channel(contents, _channel_info(summary.schemas, channel, count, first, last))
    if stats.message_count:
        contents.start_ns, contents.end_ns = stats.message_start_time, stats.message_end_time
    return contents


def _channel_time_range(f: BinaryIO, summary: Summary, channel_id: int) -> tuple[int, int]:
    """First and last log time of one channel, reading as few message indexes as the chunk times allow."""
    chunks = [index for index in summary.chunk_indexes if channel_id in index.message_index_offsets]
    offsets = [index.message_index_offsets[channel_id] for index in _needed(chunks, earliest=True)]
    first = min(t_ns for offset in offsets for t_ns in _index_times(f, offset))
    offsets = [index.message_index_offsets[channel_id] for index in _needed(chunks, earliest=False)]
    last = max(t_ns for offset in offsets for t_ns in _index_times(f, offset))
    return first, last


def _needed(chunks: list[ChunkIndex], *, earliest: bool) -> Iterator[ChunkIndex]:
    """Chunks that may hold the channel's earliest (or latest) message, best first."""
    if earliest:
        ordered = sorted(chunks, key=lambda c: c.message_start_time)
        bound = ordered[0].message_end_time
        return (c for c in ordered if c.message_start_time <= bound)
    ordered = sorted(chunks, key=lambda c: c.message_end_time, reverse=True)
    bound = ordered[0].message_start_time
    return (c for c in ordered if c.message_end_time >= bound)


def _index_times(f: BinaryIO, offset: int) -> list[int]:
    f.seek(offset)
    record = next(StreamReader(f, skip_magic=True).records)
    if not isinstance(record, MessageIndex) or not record.records:
        raise McapError(f"no message index at byte {offset}")
    return [t_ns for t_ns, _ in record.records]


class _ExactFile:
    """A file whose reads return exactly what was asked or raise EndOfFile, so a cut record never parses."""

    def __init__(self, f: BinaryIO) -> None:
        self._f = f

    def read(self, size: int = -1) -> bytes:
        data = self._f.read(size)
        if size > 0 and len(data) < size:
            raise EndOfFile()
        return data


class _Scan:
    """Records of a log in file order, stopping quietly at a break; `error` and `good_bytes` tell where."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.complete = False
        self.error: str | None = None
        self.good_bytes = 0

    def records(self) -> Iterator[McapRecord]:
        with open(self.path, "rb") as f:
            reader = StreamReader(_ExactFile(f))
            try:
                for record in reader.records:
                    if isinstance(record, Schema):
                        self.schemas[record.id] = record
                    elif isinstance(record, Channel):
                        self.channels[record.id] = record
                    self.good_bytes = f.tell()
                    yield record
            except _BROKEN as exc:
                self.error = type(exc).__name__ if not str(exc) else f"{type(exc).__name__}: {exc}"
            else:
                self.complete = True  # the reader stops only after the footer and the closing magic


def _read_streamed(path: Path) -> LogContents:
    """Contents by reading every record; counts and times come from the messages themselves."""
    contents = LogContents(path=path)
    scan = _Scan(path)
    counts: dict[int, int] = {}
    first: dict[int, int] = {}
    last: dict[int, int] = {}
    for record in scan.records():
        if isinstance(record, Message):
            cid, t_ns = record.channel_id, record.log_time
            counts[cid] = counts.get(cid, 0) + 1
            first[cid] = min(first.get(cid, t_ns), t_ns)
            last[cid] = max(last.get(cid, t_ns), t_ns)
        elif isinstance(record, Metadata):
            contents.metadata.setdefault(record.name, {}).update(record.metadata)
        elif isinstance(record, Attachment):
            contents.attachments[record.name] = record.data
    for cid, channel in scan.channels.items():
        info = _channel_info(scan.schemas, channel, counts.get(cid, 0), first.get(cid), last.get(cid))
        _add_channel(contents, info)
    if first:
        contents.start_ns, contents.end_ns = min(first.values()), max(last.values())
    if not scan.complete:
        contents.truncated = True
        reason = f" ({scan.error})" if scan.error else ""
        contents.lost = (
            f"no footer/summary; read {sum(counts.values())} messages up to byte {scan.good_bytes}"
            f" of {path.stat().st_size}{reason}; the rest is lost"
        )
    return contents


def _channel_info(
    schemas: dict[int, Schema], channel: Channel, count: int, first: int | None, last: int | None
) -> ChannelInfo:
    schema = schemas.get(channel.schema_id)
    return ChannelInfo(
        topic=channel.topic,
        schema_name=schema.name if schema is not None else "",
        message_encoding=channel.message_encoding,
        message_count=count,
        first_t_ns=first,
        last_t_ns=last,
    )


def _add_channel(contents: LogContents, info: ChannelInfo) -> None:
    """Add a channel, merging several channels on one topic into one entry."""
    known = contents.channels.get(info.topic)
    if known is None:
        contents.channels[info.topic] = info
        return
    times_first = [t for t in (known.first_t_ns, info.first_t_ns) if t is not None]
    times_last = [t for t in (known.last_t_ns, info.last_t_ns) if t is not None]
    contents.channels[info.topic] = replace(
        known,
        message_count=known.message_count + info.message_count,
        first_t_ns=min(times_first, default=None),
        last_t_ns=max(times_last, default=None),
    )
