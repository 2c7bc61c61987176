"""The progress line of an experiment command: redrawn on a terminal (a pty), plain lines otherwise, none
with --quiet; and the status line's contents."""

from __future__ import annotations

import io
import os
import pty
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from quadcal.record.progress import ProgressLine, RunStatus, RunTicker, SweepTally

RUN = ["run-mpc", "--duration", "1.5"]
STATUS_6 = re.compile(r"run-mpc: .+ · +[0-9.]+/6\.0 s · real-time ([0-9.]+x|-) · wheels [0-9]+ rpm")
STATUS = re.compile(r"run-mpc: .+ · +[0-9.]+/1\.5 s · real-time ([0-9.]+x|-) · wheels [0-9]+ rpm")


def _run_piped(tmp_path: Path, run: list[str], *extra: str) -> tuple[str, float]:
    """stderr of a run through a pipe, and the wall time it took."""
    start = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "quadcal", *run, "--out", str(tmp_path / "run"), *extra],
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    assert proc.returncode == 0, proc.stderr
    return proc.stderr, time.monotonic() - start


def test_plain_lines_without_a_terminal(tmp_path: Path) -> None:
    """Through a pipe: status lines, at most one per PLAIN_PERIOD_S (5 s) of the command's wall time; no
    redraws, no phase lines."""
    err, wall_s = _run_piped(tmp_path, ["run-mpc", "--duration", "6"])
    status = [line for line in err.splitlines() if line.startswith("run-mpc: ")]
    assert "\r" not in err and "opening" not in err and all(STATUS_6.fullmatch(line) for line in status), err
    assert len(status) <= wall_s // 5


class _Pipe(io.StringIO):
    def isatty(self) -> bool:
        return False


def test_plain_line_period_without_a_terminal(monkeypatch) -> None:
    clock = iter([0.0, 1.0, 4.9, 5.0, 7.0, 10.1, 10.2])
    monkeypatch.setattr("quadcal.record.progress.time.monotonic", lambda: next(clock))
    stream = _Pipe()
    line = ProgressLine(stream)  # created at 0 s
    line.phase("opening")  # not shown without a terminal
    status = RunStatus("run-mpc", "running", 1.0, 6.0, 1.0, "")
    for _ in range(6):  # at 1.0, 4.9, 5.0, 7.0, 10.1, 10.2 s
        line(status)
    line.close()
    assert stream.getvalue().splitlines() == [status.line()] * 2  # at 5.0 and 10.1 s


def _run_pty(tmp_path: Path, *extra: str) -> tuple[str, float]:
    """What a run writes to stderr when stderr is a terminal (a pty), and the seconds to its first byte."""
    leader, follower = pty.openpty()
    start = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "quadcal", *RUN, "--out", str(tmp_path / "run"), *extra],
                            stdout=subprocess.DEVNULL, stderr=follower)
    os.close(follower)
    chunks, first_s = [], float("inf")
    while True:
        try:
            data = os.read(leader, 4096)
        except OSError:  # EIO: the child closed the terminal
            break
        if not data:
            break
        if not chunks:
            first_s = time.monotonic() - start
        chunks.append(data)
    assert proc.wait() == 0
    os.close(leader)
    return b"".join(chunks).decode(), first_s


def test_quiet_prints_no_progress_even_on_a_terminal(tmp_path: Path) -> None:
    text, _ = _run_pty(tmp_path, "--quiet")
    assert "opening" not in text and "real-time" not in text, text


def test_redrawn_line_on_a_terminal(tmp_path: Path) -> None:
    """On a terminal: the phase line within 1 s of the command starting (its imports aside), then redraws."""
    import_s = _import_s()
    text, first_s = _run_pty(tmp_path)
    redraws = [part.strip() for part in text.split("\r")[1:]]
    assert redraws[0] == "run-mpc: opening the mujoco backend" and first_s < import_s + 1.0
    assert sum(bool(STATUS.fullmatch(part)) for part in redraws) >= 2, text


def _import_s() -> float:
    """How long importing the command's modules takes here: the start-up the 1 s target does not count."""
    start = time.monotonic()
    subprocess.run([sys.executable, "-c", "import quadcal.cli.main, quadcal.cli.run_mpc"], check=True)
    return time.monotonic() - start


def test_ticker_reports_elapsed_time_phase_and_wheel_speed(monkeypatch) -> None:
    now = iter([100.0, 100.1, 100.5, 101.0])
    monkeypatch.setattr("quadcal.record.progress.time.monotonic", lambda: next(now))
    seen: list[RunStatus] = []
    ticker = RunTicker("drop-test", 2.0, seen.append, period_s=0.25)
    ticker.tick(0.0, np.array([0.0, 0.0]), [])
    ticker.tick(0.1, np.array([10.0, -20.0]), [])  # 0.1 s of wall time: too soon
    ticker.tick(0.5, np.array([10.0, -20.0]), [(0.5, "free fall detected")])
    ticker.tick(1.5, np.array([2 * np.pi, 0.0]), [])
    assert [(s.phase, s.t_s, s.realtime_factor, s.figure) for s in seen] == [
        ("running", 0.0, None, "wheels 0 rpm"),
        ("free fall detected", 0.5, 1.0, "wheels 191 rpm"),  # 20 rad/s = 190.99 rpm
        ("free fall detected", 1.5, 1.5, "wheels 60 rpm")]
    assert seen[1].line() == "drop-test: free fall detected ·   0.5/2.0 s · real-time 1.00x · wheels 191 rpm"


def test_sweep_tally_counts_runs_and_estimates_the_time_left(monkeypatch) -> None:
    now = iter([10.0, 40.0, 70.0])
    monkeypatch.setattr("quadcal.record.progress.time.monotonic", lambda: next(now))
    tally = SweepTally(total=4, workers=2)  # started at 10 s
    tally.add("kp=10", "ok", ran=False, error=None)  # kept: no time spent
    assert tally.eta_s() is None
    tally.add("kp=20", "failed", ran=True, error="safety stop: tilt")
    # at 40 s: 30 s for the one run that ran, 2 runs left -> 60 s
    assert tally.eta_s() == 60.0
    assert tally.line() == "sweep: 2/4 done · 2 running · 1 failed · ETA 120 s · kp=20: failed (safety stop: tilt)"
