"""Fixtures for the hardware backend tests: throw-away profiles with test-only addresses (local port 0, wheel
node ids of their own, so a concurrent emulator on the shared CAN multicast group cannot answer for ours), the
emulator as a separate process on 127.0.0.1 and an ephemeral port (always killed), and the CLI in-process."""

from __future__ import annotations

import json
import os
import re
import select
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from quadcal.cli.main import main
from quadcal.record.reader import iter_messages

READY = re.compile(r"emulator ready: .* on udp (\S+):(\d+)")
STOPPED = "emulator stopped: "
START_TIMEOUT_S = 30.0
EMULATOR_NICE = -10


@dataclass
class RunningEmulator:
    proc: subprocess.Popen
    port: int

    @property
    def robot(self) -> str:
        return f"127.0.0.1:{self.port}"

    def stop(self) -> dict[str, Any]:
        """SIGTERM, then the counts it printed on the way out."""
        self.proc.send_signal(signal.SIGTERM)
        out, err = self.proc.communicate(timeout=20)
        assert self.proc.returncode == 0, err
        line = next(line for line in out.splitlines() if line.startswith(STOPPED))
        return json.loads(line[len(STOPPED):])


@pytest.fixture
def hw_profile(write_yaml: Callable[[str, str], Path]) -> Callable[..., Path]:
    """hw_profile(watchdog_ms=..., base=..., wheel_driver=..., reply_wait_ms=...) -> a profile YAML for tests
    (wheel node ids drawn from the pid and a counter; real-time priority off: on one machine a SCHED_FIFO client
    would hold back the emulator, which stands in for a robot of its own)."""
    made = iter(range(1000))

    def make(watchdog_ms: float = 500.0, base: str = "a1_rw", wheel_driver: str = "odrive",
             reply_wait_ms: float = 0.5) -> Path:
        node = 2 + (os.getpid() * 7 + 2 * next(made)) % 60
        return write_yaml(f"{base}_test_{node}.yaml", f"""
            inherits: {base}
            name: {base}_test
            hardware:
              local_port: 0
              watchdog_ms: {watchdog_ms}
              reply_wait_ms: {reply_wait_ms}
              realtime_priority: 0
              wheel_driver: {wheel_driver}
              wheel_node_ids: [{node}, {node + 1}]
            """)

    return make


def _before_the_robot() -> None:
    """Run the emulator ahead of other work where allowed: a real robot is never late, and an emulator a busy
    test machine holds back makes the client act on stale states (its physics waits for commands, the client's
    clock does not)."""
    try:
        os.nice(EMULATOR_NICE)
    except PermissionError:
        pass


@pytest.fixture
def emulator() -> Iterator[Callable[..., RunningEmulator]]:
    """emulator(profile, *options) starts `quadcal emulate` and waits for its ready line. The robot behind it is
    the ideal plant unless the options say `--sim realistic`: these tests are about the hardware path (link, safety,
    protocols), and compare it with the MuJoCo backend's ideal plant (tests/hardware/test_emulator_robot_model.py
    checks the realistic model on the wire)."""
    procs: list[subprocess.Popen] = []

    def start(profile: Path, *options: str) -> RunningEmulator:
        sim = () if "--sim" in options else ("--sim", "ideal")
        proc = subprocess.Popen([sys.executable, "-m", "quadcal", "emulate", "--profile", str(profile),
                                 "--bind", "127.0.0.1:0", *sim, *options], preexec_fn=_before_the_robot,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(proc)
        ready, _, _ = select.select([proc.stdout], [], [], START_TIMEOUT_S)
        line = proc.stdout.readline() if ready else ""
        match = READY.search(line)
        assert match, f"emulator not ready: {line!r}"
        return RunningEmulator(proc, int(match.group(2)))

    yield start
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str]) -> Callable[[list[str]], tuple[int, str, str]]:
    """cli(argv) -> (exit code, stdout, stderr) of `quadcal ARGV`, run in this process."""

    def run(argv: list[str]) -> tuple[int, str, str]:
        capsys.readouterr()
        with pytest.raises(SystemExit) as exc:
            main(argv)
        out, err = capsys.readouterr()
        return int(exc.value.code or 0), out, err

    return run


class Helpers:
    """What several tests need: the options that drive an emulator, and messages out of a run's log."""

    @staticmethod
    def hardware_args(profile: Path, em: RunningEmulator, out: Path) -> list[str]:
        return ["--profile", str(profile), "--backend", "hardware", "--robot", em.robot, "--can", "udp_multicast",
                "--yes", "--quiet", "--out", str(out)]

    @staticmethod
    def messages(run_dir: Path, topic: str) -> list[dict[str, Any]]:
        return [msg for _, _, msg in iter_messages(run_dir / "run.mcap", {topic})]


@pytest.fixture
def hw() -> type[Helpers]:
    return Helpers
