"""What a run-mpc log costs on disk and in the loop; prints JSON.

Runs `quadcal run-mpc --duration D` (MuJoCo) into a temporary folder and reports: the log's size per second of
run, per-topic message counts and payload bytes (the content), the chunk compression and ratio, the run's
real-time factor, and the loop's mean wall time per tick (wall_time_s / ticks from summary.json: the whole
tick, recording included). Run it before and after a change of the log format to compare at equal content.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

from mcap.reader import make_reader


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="run length, s")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        run = subprocess.run([sys.executable, "-m", "quadcal", "run-mpc", "--duration", str(args.duration),
                              "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if run.returncode != 0:
            sys.exit(f"run-mpc failed (exit {run.returncode}): {run.stderr.strip()}")
        summary = json.loads((out / "summary.json").read_text())
        figures = log_figures(out / "run.mcap")
    duration_s = float(summary["duration_s"])
    print(json.dumps({
        "duration_s": duration_s, "log_bytes_per_s": figures["bytes"] / duration_s,
        "loop_wall_us_per_tick": 1e6 * summary["wall_time_s"] / summary["ticks"],
        "realtime_factor": summary["realtime_factor"], **figures}, indent=2))


if __name__ == "__main__":
    main()
