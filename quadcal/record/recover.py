"""Rebuild a readable, indexed MCAP file from what a killed or crashed writer left (as `mcap recover` does).

The input is read record by record from its magic on: schemas, channels, messages (inside chunks or not),
metadata and attachments are kept in file order; the input's indexes, statistics and summary are dropped
and written afresh. A chunk whose CRC or compression is broken is skipped (and counted); the first record
cut short or garbled ends the reading, and everything before it is kept. The output is written to a temporary
file beside it and renamed into place, so a failed recovery leaves no half-written output.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Header, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import Writer
from zstandard import ZstdError

from quadcal.errors import InputError, LogError
from quadcal.record.reader import MAGIC
from quadcal.record.writer import COMPRESSION

# What a record cut short or garbled raises while it is parsed or decompressed (lz4 raises RuntimeError,
# zstd ZstdError).
_BROKEN = (McapError, EOFError, struct.error, RuntimeError, ValueError, ZstdError)
_CHUNK_BYTES = 1 << 20


@dataclass(frozen=True)
class Recovery:
    """What a recovery kept and lost. `complete`: the input ended in a footer (nothing was cut off)."""

    output: Path
    messages: int
    channels: int
    metadata: int
    attachments: int
    chunks_skipped: int
    complete: bool
    read_bytes: int
    input_bytes: int


def default_output(path: Path) -> Path:
    """run.mcap -> run.recovered.mcap beside it."""
    return path.with_name(f"{path.stem}.recovered.mcap")


def recover_log(path: Path, output: Path) -> Recovery:
    """Write the readable part of the MCAP file `path` to `output` as a finished, indexed MCAP file.

    LogError if `path` is not an MCAP file; InputError if `output` is `path` or exists."""
    path, output = Path(path), Path(output)
    try:
        with open(path, "rb") as f:
            if f.read(len(MAGIC)) != MAGIC:
                raise LogError(f"{path}: not an MCAP file (no MCAP magic at the start)")
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    if output.exists():
        what = "is the input" if output.resolve() == path.resolve() else "exists"
        raise InputError(f"{output}: output {what}; name a new file")
    tmp = output.with_name(f".{output.name}.part")
    try:
        with open(path, "rb") as src, open(tmp, "wb") as dst:
            recovery = _copy(src, dst, output)
        os.replace(tmp, output)
    except OSError as exc:
        raise InputError(f"{output}: cannot write ({exc.strerror})") from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    return recovery


class _Records:
    """The input's records in order (chunks opened), up to its summary or the first broken record."""

    def __init__(self, src: BinaryIO) -> None:
        self._src = src
        self.chunks_skipped = 0
        self.complete = False
        self.read_bytes = 0

    def __iter__(self) -> Iterator[McapRecord]:
        stream = iter(StreamReader(self._src, emit_chunks=True).records)
        while True:
            try:
                record = next(stream)
            except StopIteration:
                return
            except _BROKEN:  # cut short or garbled: everything before it is kept
                return
            self.read_bytes = self._src.tell()
            if isinstance(record, (DataEnd, Footer)):  # the summary that follows is rebuilt, not copied
                self.complete = True
                return
            if not isinstance(record, Chunk):
                yield record
                continue
            try:
                inner = breakup_chunk(record, validate_crc=True)
            except _BROKEN:
                self.chunks_skipped += 1
                continue
            yield from inner


def _copy(src: BinaryIO, dst: BinaryIO, output: Path) -> Recovery:
    """Copy the kept records of `src` into a new MCAP file on `dst` (ids renumbered by the writer)."""
    scan = _Records(src)
    records = iter(scan)
    first = next(records, None)
    library = first.library if isinstance(first, Header) and first.library else "quadcal log recover"
    writer = Writer(dst, chunk_size=_CHUNK_BYTES, compression=COMPRESSION, enable_data_crcs=True)
    writer.start(library=library)
    schema_ids: dict[int, int] = {0: 0}  # input schema id -> output id (0: a channel without schema)
    channel_ids: dict[int, int] = {}
    counts = {"messages": 0, "metadata": 0, "attachments": 0}
    rest = records if isinstance(first, Header) or first is None else itertools.chain([first], records)
    for rec in rest:
        if isinstance(rec, Schema) and rec.id not in schema_ids:
            schema_ids[rec.id] = writer.register_schema(rec.name, rec.encoding, rec.data)
        elif isinstance(rec, Channel) and rec.id not in channel_ids and rec.schema_id in schema_ids:
            channel_ids[rec.id] = writer.register_channel(rec.topic, rec.message_encoding,
                                                          schema_ids[rec.schema_id], dict(rec.metadata))
        elif isinstance(rec, Message) and rec.channel_id in channel_ids:
            writer.add_message(channel_ids[rec.channel_id], rec.log_time, rec.data, rec.publish_time, rec.sequence)
            counts["messages"] += 1
        elif isinstance(rec, Metadata):
            writer.add_metadata(rec.name, dict(rec.metadata))
            counts["metadata"] += 1
        elif isinstance(rec, Attachment):
            writer.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
            counts["attachments"] += 1
    writer.finish()
    return Recovery(output=output, channels=len(channel_ids), chunks_skipped=scan.chunks_skipped,
                    complete=scan.complete, read_bytes=scan.read_bytes, input_bytes=os.fstat(src.fileno()).st_size,
                    **counts)
