"""The main signals of a run read back from its log, thinned for plotting, on a time axis aligned at the
disturbance: roll and pitch from /state imu_quat_wxyz, wheel torque from /command tau_wheel_nm, and the
MPC solve time from /mpc solve_ms when the log has it.

Time zero is the first /events message naming a push (or an impulse) or a free fall, else the first message.
A complete log that verifies (reader.read_log) is sampled through its chunk and message indexes, decoding
only the kept messages; a truncated or damaged one is read message by message, without its bad chunks.
"""

from __future__ import annotations

import struct
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any, Callable

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Chunk, Message
from zstandard import ZstdError

from quadcal.rotations import quat_wxyz_to_rpy
from quadcal.errors import LogError
from quadcal.record.reader import (chunk_data, chunk_records, decode_json_object, iter_messages, read_log,
                                   read_span, verified_summary)

STATE, COMMAND, MPC, EVENTS = "/state", "/command", "/mpc", "/events"
ALIGN_WORDS = ("impulse", "push", "free fall")  # "impulse": logs from before pushes had one name
MAX_POINTS = 2000  # per topic: more than a plot's pixels across, few enough to decode fast
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length
_MESSAGE_HEAD_BYTES = 9 + 22  # record head + channel id, sequence, log time, publish time
_BROKEN_SUMMARY = (EndOfFile, McapError, struct.error, ValueError, RuntimeError, OSError, ZstdError)


@dataclass
class Signals:
    """One run's signals; each series is (t_s from the alignment, values with shape (N,) or (N, k))."""

    label: str
    align_event: str | None
    series: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    skipped: Counter[str] = field(default_factory=Counter)  # sampled messages that were not JSON objects


def load_signals(path: Path, label: str | None = None, max_points: int = MAX_POINTS) -> Signals:
    """Read the main signals of one log (missing topics or fields are simply absent; messages that are not JSON
    objects are counted in `skipped`)."""
    path = Path(path)
    rows: dict[str, list[tuple[int, dict[str, Any]]]] = {topic: [] for topic in (STATE, COMMAND, MPC, EVENTS)}
    skipped: Counter[str] = Counter()
    for topic, t_ns, msg in sample_messages(path, set(rows), max_points, skipped):
        rows[topic].append((t_ns, msg))
    starts = [r[0][0] for r in rows.values() if r]
    align = next(((t, m["message"]) for t, m in sorted(rows[EVENTS], key=lambda r: r[0])
                  if any(w in str(m.get("message", "")).lower() for w in ALIGN_WORDS)), None)
    t0_ns = align[0] if align else min(starts, default=0)
    signals = Signals(label=label or _default_label(path), align_event=align[1] if align else None,
                      skipped=skipped)
    quat = _field(rows[STATE], "imu_quat_wxyz", t0_ns)
    if quat is not None and quat[1].ndim == 2 and quat[1].shape[1] == 4:
        rpy = quat_wxyz_to_rpy(quat[1].T)
        signals.series["roll_rad"] = (quat[0], rpy[0])
        signals.series["pitch_rad"] = (quat[0], rpy[1])
    for topic, name, key in ((COMMAND, "tau_wheel_nm", "tau_wheel_nm"), (MPC, "mpc_solve_ms", "solve_ms")):
        series = _field(rows[topic], key, t0_ns)
        if series is not None and series[1].size:
            signals.series[name] = series
    return signals


def _default_label(path: Path) -> str:
    return path.parent.name if path.name == "run.mcap" else path.stem


def _field(rows: list[tuple[int, dict[str, Any]]], key: str, t0_ns: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Times (s from t0) and stacked values of the messages that have a numeric `key`."""
    kept = sorted(((t, m[key]) for t, m in rows if key in m), key=lambda row: row[0])
    if not kept:
        return None
    try:
        values = np.asarray([v for _, v in kept], dtype=float)
    except (TypeError, ValueError):
        return None
    return (np.asarray([t for t, _ in kept], dtype=np.int64) - t0_ns) * 1e-9, values


def sample_messages(path: Path, topics: set[str], max_points: int, skipped: Counter[str] | None = None
                    ) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """(topic, t_ns, message) for about `max_points` evenly spaced messages of each topic, JSON channels only,
    from the chunks that pass verification (read_log reports the others). A message that is not a JSON object
    is counted in `skipped` (by topic) and passed over; without `skipped` it raises LogError."""
    with open(path, "rb") as f:
        indexed = _indexed_summary(f)
        if indexed is not None:
            yield from _sample_indexed(path, f, indexed, topics, max_points, skipped)
            return
    counts = {t: info.message_count for t, info in read_log(path).channels.items()}
    seen: dict[str, int] = {}
    for topic, t_ns, msg in iter_messages(path, topics, skipped):
        k = seen.get(topic, 0)
        seen[topic] = k + 1
        if k % _stride(counts.get(topic, 0), max_points) == 0:
            yield topic, t_ns, msg


def _stride(count: int, max_points: int) -> int:
    return max(1, -(-count // max_points))


def _indexed_summary(f: Any) -> Any:
    """The summary of a finished log, passing its CRC, with chunk and message indexes, else None (the
    message-by-message path copes with the rest)."""
    summary = verified_summary(f)
    if summary is None or summary.statistics is None or not summary.chunk_indexes:
        return None
    if any(not index.message_index_offsets for index in summary.chunk_indexes):
        return None
    return summary


def _sample_indexed(path: Path, f: Any, summary: Any, topics: set[str], max_points: int,
                    skipped: Counter[str] | None) -> Iterator[tuple[str, int, dict[str, Any]]]:
    wanted = {cid: ch.topic for cid, ch in summary.channels.items()
              if ch.topic in topics and ch.message_encoding == "json"}
    stride = {cid: _stride(summary.statistics.channel_message_counts.get(cid, 0), max_points) for cid in wanted}
    seen = dict.fromkeys(wanted, 0)
    for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        present = [cid for cid in wanted if cid in index.message_index_offsets]
        if not present:
            continue
        try:
            raw = read_span(f, index.chunk_start_offset, index.chunk_length + index.message_index_length)
            data = chunk_data(Chunk.read(ReadDataStream(BytesIO(raw[_RECORD_HEAD.size:index.chunk_length]))))
        except _BROKEN_SUMMARY:  # a damaged chunk: its messages are not shown (read_log reports it)
            continue
        for cid, messages in _chunk_messages(raw, index, present, data).items():
            first = seen[cid]
            seen[cid] += len(messages)
            for t_ns, payload in messages[(-first) % stride[cid]::stride[cid]]:
                msg = decode_json_object(payload())
                if msg is not None:
                    yield wanted[cid], int(t_ns), msg
                elif skipped is None:
                    raise LogError(f"{path}: {wanted[cid]} message at t_ns={int(t_ns)} is not a JSON object")
                else:
                    skipped[wanted[cid]] += 1


def _chunk_messages(raw: bytes, index: Any, present: list[int], data: bytes
                    ) -> dict[int, list[tuple[int, Callable[[], bytes]]]]:
    """Per channel, its messages in the chunk as (log time, payload getter), through the message indexes, or
    from the chunk's own records when an index does not match the chunk (the indexes carry no CRC)."""
    def payload(offset: int) -> Callable[[], bytes]:
        (length,) = struct.unpack_from("<Q", data, offset + 1)
        return lambda: data[offset + _MESSAGE_HEAD_BYTES:offset + _RECORD_HEAD.size + length]

    try:
        return {cid: [(int(t_ns), payload(int(offset))) for t_ns, offset in
                      _message_index(raw, index.message_index_offsets[cid] - index.chunk_start_offset, cid, data)]
                for cid in present}
    except (McapError, struct.error, ValueError):
        by_channel: dict[int, list[tuple[int, Callable[[], bytes]]]] = {cid: [] for cid in present}
        for record in chunk_records(data):
            if isinstance(record, Message) and record.channel_id in by_channel:
                by_channel[record.channel_id].append((record.log_time, _constant(record.data)))
        return by_channel


def _message_index(raw: bytes, at: int, channel_id: int, data: bytes) -> np.ndarray:
    """The (log_time_ns, offset) pairs of the MessageIndex record starting at byte `at` of `raw`, each checked
    to point at a message record of `channel_id` with that log time in the chunk's `data`."""
    opcode, length = _RECORD_HEAD.unpack_from(raw, at)
    cid, records_bytes = struct.unpack_from("<HI", raw, at + _RECORD_HEAD.size)
    if opcode != Opcode.MESSAGE_INDEX or cid != channel_id or records_bytes % 16 or records_bytes + 6 > length:
        raise McapError(f"no message index of channel {channel_id} at byte {at}")
    entries = np.frombuffer(raw, dtype="<u8", count=records_bytes // 8,
                            offset=at + _RECORD_HEAD.size + 6).reshape(-1, 2)
    offsets = entries[:, 1]
    if np.any(offsets > len(data) - _MESSAGE_HEAD_BYTES):
        raise McapError(f"a message index of channel {channel_id} points outside its chunk")
    u8 = np.frombuffer(data, dtype=np.uint8)
    at_offsets = offsets.astype(np.int64)[:, None]
    heads = u8[at_offsets + np.arange(_MESSAGE_HEAD_BYTES - 8)]  # opcode, length, channel id, sequence, log time
    ok = (heads[:, 0] == Opcode.MESSAGE) & (heads[:, 9:11].copy().view("<u2")[:, 0] == channel_id)
    ok &= heads[:, 15:23].copy().view("<u8")[:, 0] == entries[:, 0]
    lengths = heads[:, 1:9].copy().view("<u8")[:, 0]
    ok &= (lengths >= _MESSAGE_HEAD_BYTES - _RECORD_HEAD.size) & (lengths <= len(data) - offsets - _RECORD_HEAD.size)
    if not np.all(ok):
        raise McapError(f"a message index of channel {channel_id} does not match its chunk")
    return entries


def plot_signals(runs: list[Signals], path: Path) -> Path | None:
    """Overlay every run's signals, one panel per signal, on the shared aligned time axis; None if none."""
    names = [n for n in ("roll_rad", "pitch_rad", "tau_wheel_nm", "mpc_solve_ms") if any(n in r.series for r in runs)]
    if not names:
        return None
    from quadcal.record.plots import new_figure, save

    labels = {"roll_rad": "roll (rad)", "pitch_rad": "pitch (rad)", "tau_wheel_nm": "wheel torque (N·m)",
              "mpc_solve_ms": "MPC solve (ms)"}
    fig, axes = new_figure(len(names), row_height_in=2.2)
    for ax, name in zip(axes, names):
        for k, run in enumerate(runs):
            if name not in run.series:
                continue
            t_s, values = run.series[name]
            columns = values.reshape(len(values), -1)
            for j in range(columns.shape[1]):
                suffix = f" [{j}]" if columns.shape[1] > 1 else ""
                ax.plot(t_s, columns[:, j], color=f"C{k}", ls=("-", "--", ":", "-.")[j % 4], lw=1.0,
                        label=f"{run.label}{suffix}")
        ax.set_ylabel(labels[name])
        ax.axvline(0.0, color="k", lw=0.6, ls=":")
    axes[0].legend(fontsize=7, loc="best")
    aligned = {r.align_event is not None for r in runs}
    axes[-1].set_xlabel({frozenset({True}): "time from disturbance (s)", frozenset({False}): "time from start (s)"}
                        .get(frozenset(aligned), "time from disturbance, or start (s)"))
    return save(fig, path)


def _constant(data: bytes) -> Callable[[], bytes]:
    """A loader of bytes already in memory (the scan path's counterpart of a lazy chunk read)."""
    return lambda: data
