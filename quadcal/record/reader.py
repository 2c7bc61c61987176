"""Read MCAP logs, complete, cut short or damaged, verifying what is read.

A finished file is summarized from its summary section (statistics and indexes, no message decoding) once
the summary's CRC and every chunk's CRC check out (and the data section's, when the writer recorded one).
Otherwise the file is read record by record: a file without a footer (a killed or crashed run) up to the
break, keeping everything before it; a chunk that fails its CRC or does not decompress is skipped and
reported, and the records after it are still read. `LogContents.lossy` says whether anything was lost
(the CLI's exit 3); iter_messages never yields a message from a chunk that fails verification.
"""

from __future__ import annotations

import operator
import os
import stat
import struct
import zlib
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from functools import reduce
from io import BytesIO
from pathlib import Path
from typing import IO, Any, BinaryIO, cast

import numpy as np
import orjson
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import (Attachment, Channel, Chunk, ChunkIndex, McapRecord, Message, MessageIndex, Metadata,
                          Schema)
from mcap.stream_reader import StreamReader, get_chunk_data_stream
from mcap.summary import Summary
from zstandard import ZstdError

from quadcal.errors import LogError

MAGIC = b"\x89MCAP0\r\n"
# What a damaged record or chunk raises while being parsed or decompressed (lz4 raises RuntimeError, zstd
# ZstdError; a corrupted size field may ask for more memory than there is; the CRC check raises a ValueError).
_BROKEN = (EndOfFile, McapError, struct.error, RuntimeError, ValueError, MemoryError, OverflowError, ZstdError)
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary start, summary offset start, summary CRC
_DATA_END = struct.Struct("<BQI")  # opcode, length, data section CRC
MAX_CHUNK_BYTES = 1 << 30  # a chunk claiming more, uncompressed, is damaged (writers use kilobytes to megabytes)
DAMAGE_SHOWN = 3  # damaged parts named in `lost`; the rest are counted


@dataclass(frozen=True)
class ChannelInfo:
    """One topic: its schema, encoding and message count; times are None when it has no messages."""

    topic: str
    schema_name: str
    message_encoding: str
    message_count: int
    first_t_ns: int | None
    last_t_ns: int | None


@dataclass(kw_only=True)
class LogLoss:
    """How complete a log read is. `truncated`: no footer (the file ends early); `damage`: parts that failed
    verification (each a phrase); `lost` says in one line what could not be read when either is set;
    `metadata_verified` is False when the data section fails its CRC outside chunks and attachments."""

    truncated: bool = False
    damage: list[str] = field(default_factory=list)
    lost: str | None = None
    metadata_verified: bool = True

    @property
    def lossy(self) -> bool:
        """Whether anything in the file could not be read or failed verification."""
        return self.truncated or bool(self.damage)

    @property
    def loss_line(self) -> str:
        """One line for the exit-3 message: how the log is lossy and what was lost."""
        return f"log is {'truncated' if self.truncated else 'damaged'}: {self.lost}"


@dataclass
class LogContents(LogLoss):
    """Everything but the messages, and how complete the read was (LogLoss)."""

    path: Path
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    channels: dict[str, ChannelInfo] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None


def describe_damage(damage: list[str]) -> str:
    """The first few damaged parts, and how many more."""
    shown = "; ".join(damage[:DAMAGE_SHOWN])
    return shown + (f"; and {len(damage) - DAMAGE_SHOWN} more" if len(damage) > DAMAGE_SHOWN else "")


def read_log(path: Path) -> LogContents:
    """Metadata, attachments and per-topic counts of a log, verified; raises LogError if it is not an MCAP file."""
    path = Path(path)
    _check_magic(path)
    with open(path, "rb") as f:
        contents, damage = _read_indexed(path, f)
    return contents if contents is not None else _read_streamed(path, damage)


def iter_messages(path: Path, topics: set[str] | None = None, skipped: Counter[str] | None = None
                  ) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """(topic, t_ns, message) for JSON channels in file order, up to the break in a truncated file and without
    the chunks that fail verification. A message that is not a JSON object raises LogError, or, given
    `skipped`, is counted there by topic and passed over."""
    path = Path(path)
    _check_magic(path)
    scan = _Scan(path)
    for record in scan.records():
        if isinstance(record, Message):
            channel = scan.channels.get(record.channel_id)
            if channel is None or channel.message_encoding != "json":
                continue
            if topics is None or channel.topic in topics:
                msg = decode_json_object(record.data)
                if msg is None:
                    if skipped is None:
                        raise LogError(f"{path}: {channel.topic} message at t_ns={record.log_time} is not a JSON "
                                       "object")
                    skipped[channel.topic] += 1
                    continue
                yield channel.topic, record.log_time, msg


def decode_json_object(data: bytes) -> dict[str, Any] | None:
    """A message payload as a JSON object, or None when it is not one."""
    try:
        msg = orjson.loads(data)
    except ValueError:
        return None
    return msg if isinstance(msg, dict) else None


def describe_skipped(skipped: Counter[str]) -> str | None:
    """'N messages on /a, M on /b were not JSON objects', or None when nothing was skipped."""
    if not skipped:
        return None
    parts = [f"{count} on {topic}" for topic, count in sorted(skipped.items())]
    return f"{sum(skipped.values())} messages were not JSON objects and were skipped ({', '.join(parts)})"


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
    """A regular file (a FIFO must not block the reader) that starts with the MCAP magic."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        try:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                raise LogError(f"{path}: not a regular file")
            head = os.read(fd, len(MAGIC))
        finally:
            os.close(fd)
    except FileNotFoundError:
        raise LogError(f"{path}: log file not found") from None
    except OSError as exc:
        raise LogError(f"{path}: cannot read log ({exc.strerror})") from None
    if head != MAGIC:
        raise LogError(f"{path}: not an MCAP file (bad magic {head[:8]!r})")


def _read_indexed(path: Path, f: BinaryIO) -> tuple[LogContents | None, list[str]]:
    """Contents from the summary section once it and every chunk verify; else None and what failed in the
    summary (a damaged chunk is left for the record-by-record read to find, skip and report). A data section
    that fails its CRC while every chunk and attachment passes its own is damaged in the records without a CRC
    of their own (header, metadata): reported as such."""
    reader, summary, summary_start, damage = _verified_summary(f)
    if summary is None:
        return None, damage
    try:
        if not _chunks_ok(f, summary):
            return None, []
        contents = _from_summary(path, f, reader, summary)
        if contents is not None and not contents.damage and not _data_section_ok(f, summary_start):
            contents.metadata_verified = False
            contents.damage.append("the data section fails its CRC though every chunk and attachment verifies "
                                   "(the header or metadata may be damaged)")
            contents.lost = f"read every message; {describe_damage(contents.damage)}"
        return contents, []
    except (*_BROKEN, OSError):
        return None, []


def verified_summary(f: BinaryIO) -> Summary | None:
    """The summary section of a finished log when it passes its CRC (or has none), else None."""
    return _verified_summary(f)[1]


def _verified_summary(f: BinaryIO) -> tuple[SeekingReader, Summary | None, int, list[str]]:
    """The reader, summary section and its start of a finished file whose summary passes its CRC (or has none);
    summary None when there is no usable one, with what failed."""
    size = f.seek(0, 2)
    f.seek(0)
    reader = SeekingReader(f, record_size_limit=size)
    if size < 2 * len(MAGIC) + _FOOTER.size:
        return reader, None, 0, []
    f.seek(size - len(MAGIC) - _FOOTER.size)
    tail = f.read()
    if tail[_FOOTER.size:] != MAGIC:
        return reader, None, 0, []
    opcode, _, summary_start, _, summary_crc = _FOOTER.unpack_from(tail)
    if opcode != Opcode.FOOTER or not 0 < summary_start <= size - len(MAGIC) - _FOOTER.size:
        return reader, None, 0, []
    if summary_crc and _file_crc(f, summary_start, size - len(MAGIC) - 4) != summary_crc:
        return reader, None, 0, ["the summary section fails its CRC (every record was read instead)"]
    try:
        return reader, reader.get_summary(), summary_start, []
    except (*_BROKEN, OSError):
        return reader, None, 0, []


def _file_crc(f: BinaryIO, start: int, end: int) -> int:
    """CRC-32 of the bytes [start, end) of the file."""
    crc = 0
    f.seek(start)
    while start < end:
        block = f.read(min(1 << 20, end - start))
        if not block:
            break
        crc = zlib.crc32(block, crc)
        start += len(block)
    return crc


def _data_section_ok(f: BinaryIO, summary_start: int) -> bool:
    """The DataEnd record's CRC of the data section (magic to DataEnd) matches, or the writer left it 0."""
    at = summary_start - _DATA_END.size
    if at < len(MAGIC):
        return False
    f.seek(at)
    opcode, length, crc = _DATA_END.unpack(f.read(_DATA_END.size))
    if opcode != Opcode.DATA_END or length != 4:
        return False
    return crc == 0 or _file_crc(f, 0, at) == crc


def _chunks_ok(f: BinaryIO, summary: Summary) -> bool:
    """Every chunk the summary indexes is a chunk record that decompresses to the size and CRC it states."""
    for index in summary.chunk_indexes:
        raw = read_span(f, index.chunk_start_offset, index.chunk_length)
        if raw[0] != Opcode.CHUNK:
            return False
        chunk_data(Chunk.read(ReadDataStream(BytesIO(raw[_RECORD_HEAD.size:]))))
    return True


def read_span(f: BinaryIO, offset: int, length: int) -> bytes:
    """Bytes [offset, offset + length) of the file; raises EndOfFile for a span the file does not hold (checked
    before reading: a damaged index may name any length)."""
    size = f.seek(0, 2)
    if not (0 <= offset and 0 < length <= size - offset):
        raise EndOfFile()
    f.seek(offset)
    return f.read(length)


def chunk_data(chunk: Chunk) -> bytes:
    """A chunk's records, decompressed and checked against the chunk's size and CRC; raises one of _BROKEN."""
    if chunk.uncompressed_size > MAX_CHUNK_BYTES:
        raise McapError(f"claims {chunk.uncompressed_size} bytes uncompressed")
    stream, size = get_chunk_data_stream(chunk, validate_crc=True)
    if size != chunk.uncompressed_size:
        raise McapError(f"decompresses to {size} bytes, not the {chunk.uncompressed_size} it states")
    return stream.read(size)


def chunk_records(data: bytes) -> list[McapRecord]:
    """The schema, channel and message records of a chunk's decompressed data (others are skipped)."""
    records: list[McapRecord] = []
    stream = ReadDataStream(BytesIO(data))
    while stream.count < len(data):
        opcode, length = stream.read1(), stream.read8()
        if length > len(data) - stream.count:
            raise McapError(f"a record of {length} bytes overruns the chunk")
        body = ReadDataStream(BytesIO(stream.read(length)))
        if opcode == Opcode.MESSAGE:
            records.append(Message.read(body, length))
        elif opcode == Opcode.CHANNEL:
            records.append(Channel.read(body))
        elif opcode == Opcode.SCHEMA:
            records.append(Schema.read(body))
    return records


def _from_summary(path: Path, f: BinaryIO, reader: SeekingReader, summary: Summary) -> LogContents | None:
    if summary.statistics is None or not summary.chunk_indexes:
        return None
    if any(not index.message_index_offsets for index in summary.chunk_indexes):
        return None
    stats = summary.statistics
    contents = LogContents(path=path)
    for record in reader.iter_metadata():
        contents.metadata.setdefault(record.name, {}).update(record.metadata)
    for index in summary.attachment_indexes:
        name, data = _verified_attachment(f, index.offset, index.length)
        if data is None:
            contents.damage.append(f"attachment {name[:60]!r} at byte {index.offset} fails its CRC (left out)")
        else:
            contents.attachments[name] = data
    if contents.damage:
        contents.lost = f"read every message; {describe_damage(contents.damage)}"
    for channel_id, channel in summary.channels.items():
        count = stats.channel_message_counts.get(channel_id, 0)
        first, last = _channel_time_range(f, summary, channel_id) if count else (None, None)
        _add_channel(contents, _channel_info(summary.schemas, channel, count, first, last))
    if stats.message_count:
        contents.start_ns, contents.end_ns = stats.message_start_time, stats.message_end_time
    return contents


def _verified_attachment(f: BinaryIO, offset: int, length: int) -> tuple[str, bytes | None]:
    """An attachment record's name and data, or its name and None when its CRC (over the record after the
    opcode and length, up to the CRC) does not match; raises one of _BROKEN when the record is not one."""
    raw = read_span(f, offset, length)
    if length < _RECORD_HEAD.size + 4 or raw[0] != Opcode.ATTACHMENT:
        raise McapError(f"no attachment record at byte {offset}")
    record = Attachment.read(ReadDataStream(BytesIO(raw[_RECORD_HEAD.size:])))
    (crc,) = struct.unpack_from("<I", raw, length - 4)
    ok = crc == 0 or zlib.crc32(raw[_RECORD_HEAD.size:-4]) == crc
    return record.name, record.data if ok else None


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
    """A file whose reads return exactly what was asked or raise EndOfFile, so a cut record never parses; a
    read past the end is refused before any memory is set aside for it (a damaged length field)."""

    def __init__(self, f: BinaryIO, size: int) -> None:
        self._f = f
        self._size = size

    def read(self, size: int = -1) -> bytes:
        if size > self._size - self._f.tell():
            raise EndOfFile()
        data = self._f.read(size)
        if size > 0 and len(data) < size:
            raise EndOfFile()
        return data


class _Scan:
    """Records of a log in file order, chunks opened and verified here: a chunk that fails is skipped and
    named in `damage`; the scan stops quietly at a break in the file, and `error` and `good_bytes` tell where."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.complete = False
        self.error: str | None = None
        self.good_bytes = 0
        self.damage: list[str] = []

    def records(self) -> Iterator[McapRecord]:
        with open(self.path, "rb") as f:
            summary = _verified_summary(f)[1]
            if summary is not None:  # channels known up front: the chunk that defined them may be the damaged one
                self.schemas.update(summary.schemas)
                self.channels.update(summary.channels)
            size = f.seek(0, 2)
            f.seek(0)
            exact = cast(IO[bytes], _ExactFile(f, size))  # StreamReader calls read() only
            reader = StreamReader(exact, emit_chunks=True, record_size_limit=size)
            try:
                for record in reader.records:
                    inner = self._open_chunk(record, f.tell()) if isinstance(record, Chunk) else [record]
                    for item in inner:
                        if isinstance(item, Schema):
                            self.schemas[item.id] = item
                        elif isinstance(item, Channel):
                            self.channels[item.id] = item
                    self.good_bytes = f.tell()
                    yield from inner
            except _BROKEN as exc:
                self.error = type(exc).__name__ if not str(exc) else f"{type(exc).__name__}: {exc}"
            else:
                self.complete = True  # the reader stops only after the footer and the closing magic

    def _open_chunk(self, chunk: Chunk, end: int) -> list[McapRecord]:
        try:
            return chunk_records(chunk_data(chunk))
        except _BROKEN as exc:
            reason = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            self.damage.append(f"the chunk ending at byte {end} fails verification ({reason[:80]}); "
                               f"its messages (log time {chunk.message_start_time * 1e-9:.3f} to "
                               f"{chunk.message_end_time * 1e-9:.3f} s) are lost")
            return []


def _read_streamed(path: Path, damage: list[str]) -> LogContents:
    """Contents by reading every record; counts and times come from the messages themselves. `damage`: what
    the indexed read already found wrong."""
    contents = LogContents(path=path, damage=list(damage))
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
    contents.damage += scan.damage
    lost = []
    if not scan.complete:
        contents.truncated = True
        reason = f" ({scan.error})" if scan.error else ""
        lost.append(f"no footer/summary; read {sum(counts.values())} messages up to byte {scan.good_bytes}"
                    f" of {path.stat().st_size}{reason}; the rest is lost")
    if contents.damage:
        lost.append(f"read {sum(counts.values())} messages; {describe_damage(contents.damage)}")
    contents.lost = "; ".join(lost) or None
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
