"""Every way a run is ended from outside, on real `quadcal` processes: SIGINT (also one OSQP takes inside a
solve), SIGTERM and SIGHUP end in the safe stop, summary.json with the outcome, a log the stock mcap reader
opens, and exit 128 + signal; a SIGKILL of the whole process group leaves the writer to finish the log; a log
whose writer was killed too is rebuilt by `quadcal log recover` into one the stock reader opens."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import orjson
import pytest
from mcap.reader import make_reader

from quadcal.record.reader import MAGIC, iter_messages

START_TIMEOUT_S = 60.0
END_TIMEOUT_S = 60.0
LONG_RUN = ("run-mpc", "--duration", "10")  # about 20 s of wall time: every signal below lands well before its end


def _start(argv: list[str], **kwargs) -> subprocess.Popen:
    """`quadcal ARGV` (or a driver script) in a process group of its own."""
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            stdin=subprocess.DEVNULL, **kwargs)


def _quadcal(*args: str) -> list[str]:
    return [sys.executable, "-m", "quadcal", *args]


def _wait_for(path: Path, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.02)


def _stock_messages(path: Path) -> tuple[int, list[tuple[str, dict]]]:
    """(the summary's message count, every message decoded) with the stock mcap reader alone."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        messages = [(channel.topic, orjson.loads(message.data))
                    for _, channel, message in reader.iter_messages(log_time_order=False)]
        return summary.statistics.message_count, messages


def _stock_metadata(path: Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}


@pytest.mark.parametrize("signum, delay_s", [
    (signal.SIGINT, 0.0),  # as the run starts: during the experiment's setup (the MPC's construction)
    (signal.SIGINT, 1.0),  # in the loop
    (signal.SIGTERM, 1.0),
    (signal.SIGHUP, 1.0),
], ids=["SIGINT-setup", "SIGINT-loop", "SIGTERM", "SIGHUP"])
def test_a_stop_signal_ends_in_the_safe_stop_with_summary_log_and_exit_code(tmp_path, signum, delay_s):
    out = tmp_path / "run"
    proc = _start(_quadcal(*LONG_RUN, "--out", str(out), "--json"))
    _wait_for(out / "run.mcap", proc)
    time.sleep(delay_s)
    proc.send_signal(signum)
    stdout, stderr = proc.communicate(timeout=END_TIMEOUT_S)
    name = signal.Signals(signum).name
    assert proc.returncode == 128 + signum, stderr
    assert stderr.strip().splitlines()[-1] == f"quadcal: interrupted ({name})" and "Traceback" not in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary == json.loads(stdout)
    assert summary["interrupted"] is True and summary["stop_signal"] == name and summary["safety_stop"] is None
    count, messages = _stock_messages(out / "run.mcap")
    assert count == len(messages) > 0
    commands = [msg for topic, msg in messages if topic == "/command"]
    assert commands[-1]["damping_only"] == 1 and not any(c["damping_only"] for c in commands[:-1])
    assert len(commands) == summary["ticks"] + 1  # every tick's command, then the safe stop
    outcome = _stock_metadata(out / "run.mcap")["outcome"]
    assert outcome["stop_signal"] == name and json.loads(outcome["interrupted"]) is True  # strings plain


DRIVER = textwrap.dedent("""
    # quadcal with OSQP slowed to ~0.1 s a solve, and a SIGINT sent 20 ms into the solve number SIGNAL_AT
    import os, signal, sys, threading
    from quadcal.control import convex_mpc
    from quadcal.cli.main import main

    SIGNAL_AT = 3  # the first is the warm-up in the controller's construction, the others are in the loop
    convex_mpc._OSQP_SETTINGS.update(max_iter=4000, check_termination=0)
    solve_once, calls = convex_mpc._ScaledQp._solve_once, []

    def signalled(qp):
        calls.append(None)
        if len(calls) == SIGNAL_AT:
            threading.Timer(0.02, os.kill, (os.getpid(), signal.SIGINT)).start()
        status = solve_once(qp)
        if status == convex_mpc._INTERRUPTED:
            print(f"driver: solve {len(calls)} returned interrupted", file=sys.stderr, flush=True)
        return status

    convex_mpc._ScaledQp._solve_once = signalled
    main(sys.argv[1:])
""")


def test_a_ctrl_c_inside_an_mpc_solve_ends_the_run_like_any_ctrl_c(tmp_path):
    """The operator's Ctrl-C landing in OSQP (which takes it and returns 'interrupted') stops the run. OSQP is
    the structured solver's fallback; a profile with `mpc.solver: osqp` solves every tick with it."""
    driver = tmp_path / "driver.py"
    driver.write_text(DRIVER)
    profile = tmp_path / "osqp.yaml"
    profile.write_text("inherits: a1_rw\nname: a1_rw_osqp\nmpc:\n  solver: osqp\n")
    out = tmp_path / "run"
    proc = _start([sys.executable, str(driver), "run-mpc", "--profile", str(profile), "--duration", "3", "--out",
                   str(out), "--json"])
    stdout, stderr = proc.communicate(timeout=120)
    assert "driver: solve 3 returned interrupted" in stderr  # the signal did land inside a solve
    assert proc.returncode == 130, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["stop_signal"] == "SIGINT"
    assert summary["metrics"]["qp_failures"] == 0 and summary["duration_s"] < 2.0
    count, messages = _stock_messages(out / "run.mcap")
    assert count == len(messages)
    assert not any("interrupted" in msg["status"] for topic, msg in messages if topic == "/mpc")


def _children(pid: int) -> list[int]:
    with open(f"/proc/{pid}/task/{pid}/children") as f:
        return [int(p) for p in f.read().split()]


def _wait_gone(pid: int, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while Path(f"/proc/{pid}").exists() and Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z":
        assert time.monotonic() < deadline, f"process {pid} still running"
        time.sleep(0.05)


def _a_second_into_a_long_run(out: Path) -> tuple[subprocess.Popen, int]:
    """A long run-mpc writing into `out`, one second after its log appeared, and its writer process's pid."""
    proc = _start(_quadcal(*LONG_RUN, "--out", str(out)))
    _wait_for(out / "run.mcap", proc)
    time.sleep(1.0)
    (writer,) = _children(proc.pid)
    return proc, writer


def test_sigkill_of_the_whole_process_group_leaves_the_writer_to_finish_the_log(tmp_path):
    out = tmp_path / "run"
    proc, writer = _a_second_into_a_long_run(out)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    _wait_gone(writer)  # not our child: it is reaped by init once it has finished the file
    log = out / "run.mcap"
    assert log.read_bytes().endswith(MAGIC)
    count, messages = _stock_messages(log)
    assert count == len(messages) > 100
    assert not (out / "summary.json").exists()  # the run itself got no chance to finish


def test_log_recover_rebuilds_what_a_killed_writer_left_into_a_file_the_stock_reader_opens(tmp_path):
    out = tmp_path / "run"
    proc, writer = _a_second_into_a_long_run(out)
    os.kill(writer, signal.SIGKILL)  # the writer first, so nothing finishes the file
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=10)
    _wait_gone(writer)
    log = out / "run.mcap"
    assert not log.read_bytes().endswith(MAGIC)
    with open(log, "rb") as f, pytest.raises(Exception):  # what the stock reader makes of it
        list(make_reader(f).iter_messages())
    tolerant = list(iter_messages(log))  # quadcal's own record-by-record reading of the same bytes
    recovered = tmp_path / "recovered.mcap"
    result = subprocess.run(_quadcal("log", "recover", str(out), str(recovered)), capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f"{recovered}: {len(tolerant)} messages")
    count, messages = _stock_messages(recovered)
    assert count == len(messages) == len(tolerant) > 100
    assert [(topic, msg) for topic, msg in messages] == [(topic, msg) for topic, _, msg in tolerant]
    assert {"run", "params", "profile"} <= set(_stock_metadata(recovered))
    again = subprocess.run(_quadcal("log", "recover", str(out), str(recovered)), capture_output=True, text=True)
    assert again.returncode == 2 and again.stderr.count("\n") == 1 and "exists" in again.stderr


def test_the_centroidal_loop_ends_the_same_way(tmp_path):
    """`run-cimpc --backend centroidal` runs a loop of its own (no robot to stop): a SIGTERM still ends it with
    the summary, a finished log and exit 143."""
    out = tmp_path / "run"
    proc = _start(_quadcal("run-cimpc", "--backend", "centroidal", "--duration", "60", "--out", str(out)))
    _wait_for(out / "run.mcap", proc)
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=END_TIMEOUT_S)
    assert proc.returncode == 143, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["stop_signal"] == "SIGTERM"
    assert 0 < summary["duration_s"] < 60.0
    count, messages = _stock_messages(out / "run.mcap")
    assert count == len(messages) and sum(topic == "/centroidal" for topic, _ in messages) == summary["ticks"]
