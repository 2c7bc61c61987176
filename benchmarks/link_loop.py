"""Benchmark the hardware control loop over UDP + CAN on loopback against the emulator; prints JSON.

Starts `quadcal emulate` (robot standing) as a separate process, then runs a stand-still joint hold through the
HardwareBackend for --seconds of robot time and times every tick: the period between consecutive tick starts (when
`advance()` returns) and its jitter |period − control_dt|. `--loop runner` is the real loop (runner, safety layer
with soft start and watchdog, MCAP recorder and its writer process); `--loop bare` is read → watchdog → safety
filter → write → advance without the runner and the recorder, to tell the link's cost from the recording's.
Fault options pass to the emulator (e.g. --drop-rate 0.1). `stale_frac` is the share of ticks that got no new
state within hardware.reply_wait_ms (they ran on the previous state), `behind_frac` the share that went on
without the answer to their own command. The emulator shares this machine's cores with the loop;
`--emulator-nice` (default −10, as the tests run it, when allowed) puts it ahead of other work, as a robot of
its own would be.
The load average before and after goes into the JSON: timings here mean little on a busy machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from quadcal.robot import Command
from quadcal.backends.hardware.backend import HardwareBackend
from quadcal.experiments.base import Experiment
from quadcal.errors import SafetyStop
from quadcal.experiments.runner import run_experiment
from quadcal.profile import load_profile
from quadcal.safety import SOFT_START_S, SafetyLayer

READY = re.compile(r"emulator ready: .* on udp (\S+):(\d+)")


class StandStill(Experiment):
    """Hold the standing joint pose with the profile's joint gains."""

    name = "link-loop"

    def __init__(self, duration_s: float):
        self.max_duration_s = duration_s

    def step(self, ctx, state):
        return hold_command(ctx.profile, ctx.backend.n_wheels)


def hold_command(profile, n_wheels: int) -> Command:
    g = profile.gains
    return Command.joint_pd(np.tile(g.stand_q_rad, 4), g.joint_kp_nm_per_rad, g.joint_kd_nm_s_per_rad, n_wheels)


def bare_loop(backend: HardwareBackend, profile, seconds: float) -> str | None:
    """The loop without runner and recorder; returns the safety stop, if any."""
    safety = SafetyLayer(profile, soft_start_s=SOFT_START_S)
    state = backend.read_state()
    t_end_s = state.t_s + seconds
    try:
        while state.t_s < t_end_s:
            safety.check_link(backend.link_status())
            backend.write_command(safety.filter(hold_command(profile, backend.n_wheels), state))
            backend.advance()
            state = backend.read_state()
    except SafetyStop as stop:
        backend.write_command(safety.safe_command())
        return str(stop)
    finally:
        backend.close()
    return None


def start_emulator(profile: str, faults: list[str], nice: int) -> tuple[subprocess.Popen, int]:
    def renice() -> None:
        try:
            os.nice(nice)
        except PermissionError:
            pass

    proc = subprocess.Popen([sys.executable, "-m", "quadcal", "emulate", "--profile", profile, "--bind",
                             "127.0.0.1:0", "--start", "stand", *faults], stdout=subprocess.PIPE, text=True,
                            preexec_fn=renice)
    line = proc.stdout.readline()
    match = READY.search(line)
    if not match:
        proc.kill()
        raise SystemExit(f"emulator did not start: {line!r}")
    return proc, int(match.group(2))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="a1_rw")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--loop", choices=("runner", "bare"), default="runner")
    ap.add_argument("--drop-rate", type=float, default=0.0)
    ap.add_argument("--delay-ms", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--emulator-nice", type=int, default=-10)
    args = ap.parse_args()
    load_before = os.getloadavg()

    profile_file = load_profile(args.profile)
    faults = ["--drop-rate", str(args.drop_rate), "--delay-ms", str(args.delay_ms), "--seed", str(args.seed)]
    emulator, port = start_emulator(args.profile, faults, args.emulator_nice)
    try:
        hw = dataclasses.replace(profile_file.profile.hardware, robot_host="127.0.0.1", robot_port=port,
                                 local_port=0, can_interface="udp_multicast", can_channel="")
        profile_file = dataclasses.replace(profile_file, profile=dataclasses.replace(profile_file.profile, hardware=hw))
        backend = HardwareBackend(profile_file.profile)
        starts: list[float] = []
        advance = backend.advance

        def timed_advance() -> None:
            advance()
            starts.append(time.perf_counter())

        backend.advance = timed_advance
        if args.loop == "bare":
            safety_stop = bare_loop(backend, profile_file.profile, args.seconds)
        else:
            with tempfile.TemporaryDirectory() as out:
                safety_stop = run_experiment(StandStill(args.seconds), backend, profile_file, {"seed": args.seed},
                                             Path(out), command_line="benchmarks/link_loop.py").safety_stop
        link = backend.link_status()
    finally:
        emulator.terminate()
        emulator.wait(timeout=10)
    dt_s = profile_file.profile.control.control_dt_s
    period_ms = np.diff(starts) * 1e3
    jitter_ms = np.abs(period_ms - dt_s * 1e3)
    wall_s = starts[-1] - starts[0]
    print(json.dumps({
        "profile": args.profile, "loop": args.loop, "control_dt_ms": dt_s * 1e3, "seconds": args.seconds,
        "faults": {"drop_rate": args.drop_rate, "delay_ms": args.delay_ms},
        "load_average_1min": {"before": load_before[0], "after": os.getloadavg()[0]},
        "emulator_nice": args.emulator_nice,
        "ticks": len(starts), "rate_hz": (len(starts) - 1) / wall_s, "stale_frac": link["stale_ticks"] / len(starts),
        "behind_frac": link["behind_ticks"] / len(starts),
        "period_ms": {"median": float(np.median(period_ms)), "p99": float(np.percentile(period_ms, 99)),
                      "max": float(period_ms.max())},
        "jitter_ms": {"median": float(np.median(jitter_ms)), "p99": float(np.percentile(jitter_ms, 99)),
                      "max": float(jitter_ms.max())},
        "safety_stop": safety_stop,
        "link": link,
    }, indent=2))


if __name__ == "__main__":
    main()
