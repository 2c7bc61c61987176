"""What a run-mpc log costs on disk and in the loop, against the old lz4 logs at equal content; prints JSON.

Runs `quadcal run-mpc --duration D` (MuJoCo, default simulator) into a temporary folder and reports: the log's size
per second of run, per-topic message counts and payload bytes, the chunk compression and ratio, the run's
real-time factor, and the loop's mean wall time per tick (wall_time_s / ticks from summary.json: the whole tick,
recording included).

Equal content: the run's recorder also keeps every payload as the caller encoded it (float64 JSON, before the
writer process stores it), and the same messages are written again the way each earlier format stored them —
`lz4_float64` (the old logs: lz4 chunks), `zstd_float64` (zstd chunks, float64 digits) — with the recorder's
chunk size; `size_vs_lz4` is each log's bytes over the lz4 log's.
"""

from __future__ import annotations

import argparse
import io
import json
import struct
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from quadcal.record.writer import COMPRESSION, EXACT_TOPIC_MARK
from quadcal.record.writer import _stored as stored

CHUNK_BYTES = 64 * 1024  # the Recorder's default chunk size, the old logs' too
_SIZE = struct.Struct("<I")

# Runs quadcal with the writer process's storing step wrapped so that it also appends the caller's payload,
# length-prefixed, to argv[1] (unbuffered: the writer process ends with os._exit).
_TEE = """
import runpy, sys
import quadcal.record.writer as w
raw, stored = open(sys.argv[1], "wb", buffering=0), w._stored
def tee(payload):
    raw.write(len(payload).to_bytes(4, "little") + payload)
    return stored(payload)
w._stored = tee
sys.argv = ["quadcal", *sys.argv[2:]]
runpy.run_module("quadcal", run_name="__main__")
"""


def log_figures(path: Path) -> dict[str, object]:
    """Size, compression and per-topic content of one MCAP log."""
    counts: Counter[str] = Counter()
    payload: Counter[str] = Counter()
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _, channel, message in reader.iter_messages():
            counts[channel.topic] += 1
            payload[channel.topic] += len(message.data)
        summary = reader.get_summary()
    chunks = summary.chunk_indexes if summary else []
    compressed = sum(c.compressed_size for c in chunks)
    uncompressed = sum(c.uncompressed_size for c in chunks)
    return {"bytes": path.stat().st_size, "compression": sorted({c.compression for c in chunks}),
            "chunk_ratio": uncompressed / compressed if compressed else None,
            "messages": dict(sorted(counts.items())), "payload_bytes": dict(sorted(payload.items()))}


def raw_payloads(path: Path) -> list[bytes]:
    """The length-prefixed payloads the tee wrote, in the order the writer process stored them."""
    data, out, offset = path.read_bytes(), [], 0
    while offset < len(data):
        (size,) = _SIZE.unpack_from(data, offset)
        out.append(data[offset + _SIZE.size : offset + _SIZE.size + size])
        offset += _SIZE.size + size
    return out


def rewritten_bytes(log: Path, payloads: list[bytes], compression: CompressionType) -> int:
    """The size of `log` with its messages' payloads replaced, in file order, by `payloads`, in `compression`
    (each payload checked to be the one its message was stored from); the trace topics' messages, stored as the
    caller encoded them, stay as they are."""
    out = io.BytesIO()
    writer = Writer(out, chunk_size=CHUNK_BYTES, compression=compression, enable_data_crcs=True)
    writer.start(library="benchmark")
    channels: dict[int, int] = {}
    with open(log, "rb") as f:
        reader = make_reader(f)
        for attachment in reader.iter_attachments():
            writer.add_attachment(attachment.log_time, attachment.create_time, attachment.name,
                                  attachment.media_type, attachment.data)
        for record in reader.iter_metadata():
            writer.add_metadata(record.name, record.metadata)
        n = 0
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.id not in channels:
                assert schema is not None, f"{log}: channel {channel.topic} has no schema"
                schema_id = writer.register_schema(schema.name, schema.encoding, schema.data)
                channels[channel.id] = writer.register_channel(channel.topic, channel.message_encoding, schema_id)
            if EXACT_TOPIC_MARK in channel.topic:  # stored as the caller encoded it, so never through the tee
                payload = message.data
            elif stored(payloads[n]) != message.data:
                sys.exit(f"payload {n} of the tee is not the message it was stored as in {log}")
            else:
                payload, n = payloads[n], n + 1
            writer.add_message(channels[channel.id], message.log_time, payload, message.publish_time,
                               message.sequence)
    if n != len(payloads):
        sys.exit(f"the tee kept {len(payloads)} payloads for {n} messages off the trace topics")
    writer.finish()
    return len(out.getvalue())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="run length, s")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out, raw = Path(tmp) / "run", Path(tmp) / "payloads.bin"
        run = subprocess.run([sys.executable, "-c", _TEE, str(raw), "run-mpc", "--duration", str(args.duration),
                              "--out", str(out), "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                             text=True)
        if run.returncode != 0:
            sys.exit(f"run-mpc failed (exit {run.returncode}): {run.stderr.strip()}")
        summary = json.loads((out / "summary.json").read_text())
        log = out / "run.mcap"
        figures = log_figures(log)
        log_bytes = log.stat().st_size
        payloads = raw_payloads(raw)
        lz4_bytes = rewritten_bytes(log, payloads, CompressionType.LZ4)
        equal_content = {"lz4_float64": lz4_bytes,
                         "zstd_float64": rewritten_bytes(log, payloads, CompressionType.ZSTD),
                         f"this_log ({COMPRESSION.name.lower()})": log_bytes}
    duration_s = float(summary["duration_s"])
    print(json.dumps({
        "duration_s": duration_s, "log_bytes_per_s": log_bytes / duration_s,
        "loop_wall_us_per_tick": 1e6 * summary["wall_time_s"] / summary["ticks"],
        "realtime_factor": summary["realtime_factor"],
        "equal_content_bytes": equal_content,
        "size_vs_lz4": {name: round(size / lz4_bytes, 3) for name, size in equal_content.items()},
        **figures}, indent=2))


if __name__ == "__main__":
    main()
