"""--live: the log's channels over the Foxglove WebSocket protocol, read by a client written in the test
(tests/record/ws_client.py) and held to the log the same run wrote; the bounded queue's drops; usage errors."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from quadcal.errors import InputError
from quadcal.record.live import LiveAddress, foxglove_sdk, parse_live_address
from quadcal.record.reader import iter_messages

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from ws_client import watch  # noqa: E402  (the test's own client, beside this file)



def _sdk_missing() -> bool:
    try:
        foxglove_sdk()
    except InputError:
        return True
    return False


SDK_MISSING = _sdk_missing()
needs_sdk = pytest.mark.skipif(SDK_MISSING, reason="foxglove-sdk is not installed (the optional extra quadcal[live])")


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.mark.parametrize("text, expected", [("8765", LiveAddress("127.0.0.1", 8765)),
                                            ("0.0.0.0:9000", LiveAddress("0.0.0.0", 9000)),
                                            ("localhost:1", LiveAddress("localhost", 1))])
def test_live_address_defaults_to_loopback(text, expected):
    assert parse_live_address(text) == expected


@pytest.mark.parametrize("text", ["", "0", "65536", "host:", ":80", "a b:80", "80x", "::1:80"])
def test_bad_live_address_is_an_input_error(text):
    with pytest.raises(InputError, match=r"^--live: expected \[HOST:\]PORT"):
        parse_live_address(text)


@needs_sdk
def test_a_full_queue_drops_and_counts():
    """With the sender thread held inside its first send, a queue of 2 takes 2 more and drops the other 7."""
    from quadcal.record.live import LiveSender

    entered, release = threading.Event(), threading.Event()
    logged: list[int] = []

    class HeldChannel:
        def log(self, payload: bytes, log_time: int) -> None:
            entered.set()
            release.wait(10)
            logged.append(log_time)

    sender = LiveSender(LiveAddress("127.0.0.1", _free_port()), queue_messages=2)
    channel = HeldChannel()
    sender.offer(channel, 0, b"{}")
    assert entered.wait(10)
    for t in range(1, 10):
        sender.offer(channel, t, b"{}")
    release.set()
    stats = sender.close()
    assert (stats.sent, stats.dropped) == (3, 7) and logged == [0, 1, 2]


def _live_run(tmp_path: Path, *args: str) -> tuple[dict, Path, dict]:
    """Run quadcal with --live on a free loopback port while the test's client watches /state and /tf;
    the client's view, the run folder and its summary."""
    port = _free_port()
    out = tmp_path / "run"
    run = subprocess.Popen([sys.executable, "-m", "quadcal", *args, "--live", f"127.0.0.1:{port}", "--quiet",
                            "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        seen = watch("127.0.0.1", port, 120.0, {"/state", "/tf"})
        _, stderr = run.communicate(timeout=120)
    finally:
        run.kill()
    assert run.returncode == 0, stderr
    assert f"live: ws://127.0.0.1:{port}" in stderr
    return seen, out, json.loads((out / "summary.json").read_text())


def _held_to_the_log(seen: dict, log: Path, topic: str, period_ns: int) -> int:
    """The client's messages on `topic` are the log's, every one of them from the first the client got to the
    end (the same log times and payloads), at the topic's period; returns how many."""
    got = seen["messages"][topic]
    logged = [(t_ns, msg) for _, t_ns, msg in iter_messages(log, {topic})]
    first = next(i for i, (t_ns, _) in enumerate(logged) if t_ns == got[0][0])
    assert [[t_ns, msg] for t_ns, msg in logged[first:]] == got
    steps = np.diff([t_ns for t_ns, _ in got])
    assert np.all(np.abs(steps - period_ns) <= 1000), (steps.min(), steps.max())  # run times are float sums
    return len(got)


@needs_sdk
def test_live_run_mpc_serves_state_and_tf_at_their_rates(tmp_path):
    seen, out, summary = _live_run(tmp_path, "run-mpc", "--duration", "2", "--sim", "ideal")
    assert {"/state", "/tf", "/command", "/truth", "/mpc", "/scene/robot", "/robot_description"} \
        <= set(seen["advertised"])
    n_state = _held_to_the_log(seen, out / "run.mcap", "/state", 1_000_000)
    n_tf = _held_to_the_log(seen, out / "run.mcap", "/tf", 20_000_000)
    assert n_state > 1000 and n_tf > 50  # the client was there for most of the 2 s run
    total = sum(1 for _ in iter_messages(out / "run.mcap"))
    assert summary["live"] == {"url": summary["live"]["url"], "sent": total, "dropped": 0}


@needs_sdk
def test_live_on_a_hardware_dry_run(tmp_path):
    seen, out, summary = _live_run(tmp_path, "drop-test", "--no-wheels", "--profile", "a1", "--backend",
                                   "hardware", "--dry-run", "--height", "0.05")
    assert _held_to_the_log(seen, out / "run.mcap", "/state", 1_000_000) > 100
    assert _held_to_the_log(seen, out / "run.mcap", "/tf", 20_000_000) > 5
    assert summary["live"]["dropped"] == 0


@needs_sdk
def test_a_taken_port_is_a_usage_error_before_the_backend_opens(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        start = time.monotonic()
        result = subprocess.run([sys.executable, "-m", "quadcal", "run-mpc", "--live", str(port), "--out",
                                 str(tmp_path / "run")], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and time.monotonic() - start < 10
    assert result.stderr.strip().splitlines() == [
        f"quadcal: error: --live 127.0.0.1:{port}: cannot listen there (Address already in use)"]
    assert not (tmp_path / "run").exists()


@pytest.mark.skipif(not SDK_MISSING, reason="foxglove-sdk is installed here")
def test_live_without_the_sdk_is_a_usage_error(tmp_path):
    result = subprocess.run([sys.executable, "-m", "quadcal", "run-mpc", "--live", "8765", "--out",
                             str(tmp_path / "run")], capture_output=True, text=True, timeout=60)
    assert (result.returncode, result.stderr.strip().splitlines()) == (
        2, ["quadcal: error: --live: the live view needs foxglove-sdk (pip install 'quadcal[live]')"])
    assert not (tmp_path / "run").exists()
