"""What `--live` costs the control loop: run-mpc without and with --live (a WebSocket client subscribed to every
channel), alternately, PAIRS times; prints JSON.

Per run: the real-time factor and the loop's mean wall time per tick (summary.json: wall_time_s / ticks, the
whole tick), the controller's median compute time, and with --live the live counts (summary `live`) and the
messages the client received per topic. The client is tests/record/ws_client.py (standard library only).
Needs foxglove-sdk (quadcal[live]); run it inside the loopback namespace.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CLIENT = REPO / "tests" / "record" / "ws_client.py"
TOPICS = ("/state", "/command", "/truth", "/mpc", "/tf", "/scene/robot", "/attitude", "/events")


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def run(duration_s: float, sim: str, out: Path, live: bool) -> dict[str, object]:
    """One run-mpc (with a client when live) and its figures; a run that ends in a safety stop is measured up
    to the stop (its `safety_stop` says so)."""
    port = free_port()
    command = [sys.executable, "-m", "quadcal", "run-mpc", "--duration", str(duration_s), "--sim", sim, "--quiet",
               "--out", str(out)] + (["--live", f"127.0.0.1:{port}"] if live else [])
    client = subprocess.Popen([sys.executable, str(CLIENT), "127.0.0.1", str(port), str(10 * duration_s + 60),
                               *TOPICS], stdout=subprocess.PIPE, text=True) if live else None
    result = subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if result.returncode not in (0, 1) or not (out / "summary.json").exists():
        sys.exit(f"run-mpc failed (exit {result.returncode}): {result.stderr.strip()}")
    summary = json.loads((out / "summary.json").read_text())
    figures: dict[str, object] = {
        "live": live, "safety_stop": summary["safety_stop"], "duration_s": round(summary["duration_s"], 3),
        "realtime_factor": round(summary["realtime_factor"], 3),
        "loop_wall_us_per_tick": round(1e6 * summary["wall_time_s"] / summary["ticks"], 1),
        "compute_ms_median": round(summary["timing"]["compute_ms_median"], 3)}
    if client is not None:
        seen = json.loads(client.communicate(timeout=60)[0])
        figures["live_counts"] = summary["live"]
        figures["client_received"] = {topic: len(m) for topic, m in seen["messages"].items()}
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="run length, s")
    parser.add_argument("--pairs", type=int, default=2, help="runs without and with --live, alternately")
    parser.add_argument("--sim", choices=("realistic", "ideal"), default="realistic", help="run-mpc's --sim")
    args = parser.parse_args()
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.pairs):
            for live in (False, True):
                runs.append(run(args.duration, args.sim, Path(tmp) / f"run{i}{int(live)}", live))
    by_mode = {mode: [r for r in runs if r["live"] == (mode == "live")] for mode in ("off", "live")}
    print(json.dumps({
        "load_avg_1min": round(os.getloadavg()[0], 2), "duration_s": args.duration, "sim": args.sim, "runs": runs,
        "median": {mode: {key: float(np.median([r[key] for r in rs]))
                          for key in ("realtime_factor", "loop_wall_us_per_tick", "compute_ms_median")}
                   for mode, rs in by_mode.items()}}, indent=2))


if __name__ == "__main__":
    main()
