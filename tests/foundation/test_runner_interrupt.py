"""However a run ends — Ctrl-C, an exception, a safety stop, SIGKILL — the log stays readable, the safe stop
is sent and the outcome says what happened."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from quadcal.robot import Command, StartPose
from quadcal.backends.mujoco_sim import MujocoBackend
from quadcal.experiments.base import Experiment
from quadcal.experiments.runner import run_experiment
from quadcal.record.reader import iter_messages, read_log, topic_arrays
from quadcal.record.summarize import summarize

N_TICKS = 120


@dataclass(frozen=True)
class Params:
    seed: int = 0


class SpyBackend:
    """A MuJoCo backend that remembers every command written and whether it was closed."""

    def __init__(self, inner: MujocoBackend):
        self.inner = inner
        self.name, self.control_dt_s, self.n_wheels = inner.name, inner.control_dt_s, inner.n_wheels
        self.commands: list[Command] = []
        self.closed = False

    def read_state(self):
        return self.inner.read_state()

    def write_command(self, cmd):
        self.commands.append(cmd)
        self.inner.write_command(cmd)

    def advance(self):
        self.inner.advance()

    def close(self):
        self.closed = True
        self.inner.close()

    def truth(self):
        return self.inner.truth()

    def lock_joints(self, q):
        self.inner.lock_joints(q)

    def apply_wrench(self, *args, **kwargs):
        self.inner.apply_wrench(*args, **kwargs)


class FailAfter(Experiment):
    """Holds the stand pose for N ticks, then fails in the chosen way on tick N + 1."""

    name = "fail-after"
    max_duration_s = 5.0

    def __init__(self, n: int, how: str):
        self.n, self.how, self.calls = n, how, 0

    def setup(self, ctx):
        self.q = np.tile(ctx.profile.gains.stand_q_rad, 4)

    def step(self, ctx, state):
        self.calls += 1
        if self.calls > self.n:
            if self.how == "ctrl-c":
                raise KeyboardInterrupt
            if self.how == "error":
                raise RuntimeError("boom in step")
            if self.how == "nan":
                cmd = Command.joint_pd(self.q, 60.0, 2.0, ctx.backend.n_wheels)
                cmd.tau_joint_nm[4] = np.nan
                return cmd
        return Command.joint_pd(self.q, 60.0, 2.0, ctx.backend.n_wheels)

    def metrics(self, ctx):
        return {"calls": self.calls}


def _backend(profile_file):
    q = np.tile(profile_file.profile.gains.stand_q_rad, 4)
    return SpyBackend(MujocoBackend(profile_file.profile, start=StartPose((0.0, 0.0, 0.6), (0.0, 0.0, 0.0), tuple(q))))


def _events(path):
    return [msg for _, _, msg in iter_messages(path, {"/events"})]


def _check_state_log(path, n):
    """All n ticks of /state are there, 1 ms apart (plus, possibly, the state the run stopped at)."""
    contents = read_log(path)
    assert not contents.truncated
    n_state = contents.channels["/state"].message_count
    assert n_state in (n, n + 1)
    assert contents.channels["/command"].message_count in (n, n + 1)
    arrays = topic_arrays(path, "/state", ["t_s", "q_joint_rad"])
    assert arrays["q_joint_rad"].shape == (n_state, 12)
    np.testing.assert_allclose(np.diff(arrays["t_ns"]), 1_000_000, atol=1)
    return contents


def _assert_safe_stop_sent(backend):
    last = backend.commands[-1]
    assert last.damping_only and not np.any(last.tau_wheel_nm)
    assert backend.closed


def _assert_safe_stop_recorded(path, n):
    """The runner records the safe stop as the last /command (after the state it stopped at)."""
    commands = [msg for _, _, msg in iter_messages(path, {"/command"})]
    assert len(commands) == n + 1
    assert commands[-1]["damping_only"] == 1 and not any(commands[-1]["tau_wheel_nm"])
    assert all(c["damping_only"] == 0 for c in commands[:n])


def test_keyboard_interrupt_leaves_a_complete_log(a1_profile_file, tmp_path):
    backend = _backend(a1_profile_file)
    outcome = run_experiment(FailAfter(N_TICKS, "ctrl-c"), backend, a1_profile_file, Params(), tmp_path,
                             command_line="test")
    assert outcome.interrupted and outcome.safety_stop is None
    path = tmp_path / "run.mcap"
    _check_state_log(path, N_TICKS)
    summary = summarize(path)
    assert not summary.truncated
    assert {t.name: t.count for t in summary.topics}["/state"] in (N_TICKS, N_TICKS + 1)
    assert summary.metrics["calls"] == N_TICKS + 1
    assert json.loads(summary.metadata["outcome"]["interrupted"]) is True
    events = _events(path)
    assert any("interrupt" in e["message"].lower() for e in events), events
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["interrupted"] is True and on_disk["ticks"] == N_TICKS
    assert (tmp_path / "report.md").is_file()
    _assert_safe_stop_sent(backend)
    _assert_safe_stop_recorded(path, N_TICKS)


def test_exception_propagates_and_log_is_finished(a1_profile_file, tmp_path):
    backend = _backend(a1_profile_file)
    with pytest.raises(RuntimeError, match="boom in step"):
        run_experiment(FailAfter(N_TICKS, "error"), backend, a1_profile_file, Params(), tmp_path,
                       command_line="test")
    path = tmp_path / "run.mcap"
    contents = _check_state_log(path, N_TICKS)
    assert "run" in contents.metadata and "profile" in contents.metadata
    events = _events(path)
    assert any("RuntimeError" in e["message"] and "boom" in e["message"] for e in events), events
    assert max(e["level"] for e in events) == 5
    _assert_safe_stop_sent(backend)
    _assert_safe_stop_recorded(path, N_TICKS)


def test_safety_stop_on_nan_command(a1_profile_file, tmp_path):
    backend = _backend(a1_profile_file)
    outcome = run_experiment(FailAfter(N_TICKS, "nan"), backend, a1_profile_file, Params(), tmp_path,
                             command_line="test")
    assert outcome.safety_stop is not None and "tau_joint_nm" in outcome.safety_stop
    assert not outcome.interrupted
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["safety_stop"] == outcome.safety_stop and summary["ticks"] == N_TICKS
    path = tmp_path / "run.mcap"
    _check_state_log(path, N_TICKS)
    events = _events(path)
    stops = [e for e in events if "safety stop" in e["message"]]
    assert len(stops) == 1 and stops[0]["level"] == 4
    # the NaN command never reached the backend; the safe stop did
    assert all(np.all(np.isfinite(c.tau_joint_nm)) for c in backend.commands)
    _assert_safe_stop_sent(backend)
    _assert_safe_stop_recorded(path, N_TICKS)


def test_time_limit_end_sends_and_records_safe_stop(a1_profile_file, tmp_path):
    experiment = FailAfter(10**6, "never")
    experiment.max_duration_s = 0.05
    backend = _backend(a1_profile_file)
    outcome = run_experiment(experiment, backend, a1_profile_file, Params(), tmp_path, command_line="test")
    assert not outcome.interrupted and outcome.safety_stop is None
    assert outcome.summary["ticks"] == 50
    assert outcome.summary["duration_s"] == pytest.approx(0.05, abs=1e-9)
    path = tmp_path / "run.mcap"
    _check_state_log(path, 50)
    _assert_safe_stop_sent(backend)
    _assert_safe_stop_recorded(path, 50)


LONG_RUN = textwrap.dedent("""
    import sys
    from pathlib import Path
    import numpy as np
    from quadcal.robot import Command, StartPose
    from quadcal.backends.mujoco_sim import MujocoBackend
    from quadcal.experiments.base import Experiment
    from quadcal.experiments.runner import run_experiment
    from quadcal.profile import load_profile

    class Hold(Experiment):
        name = "hold"
        max_duration_s = 600.0

        def setup(self, ctx):
            self.q = np.tile(ctx.profile.gains.stand_q_rad, 4)
            ctx.backend.lock_joints(self.q)

        def step(self, ctx, state):
            return Command.joint_pd(self.q, 60.0, 2.0, ctx.backend.n_wheels)

    pf = load_profile("a1_rw")
    q = np.tile(pf.profile.gains.stand_q_rad, 4)
    backend = MujocoBackend(pf.profile, start=StartPose((0.0, 0.0, 1.0), (0.0, 0.4, 0.0), tuple(q)))
    run_experiment(Hold(), backend, pf, {"seed": 0}, Path(sys.argv[1]), command_line="hold")
""")


def _state_count(path: Path) -> int:
    if not path.is_file() or path.stat().st_size < 4096:
        return 0
    channel = read_log(path).channels.get("/state")
    return 0 if channel is None else channel.message_count


def test_sigkill_mid_run_leaves_a_complete_log(tmp_path):
    out = tmp_path / "run"
    path = out / "run.mcap"
    proc = subprocess.Popen([sys.executable, "-c", LONG_RUN, str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60.0
        while _state_count(path) < 2000:
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "the long run never logged 2000 /state messages"
            time.sleep(0.1)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    # the recorder's writer process outlives the run and finishes the log with everything the run had sent
    deadline = time.monotonic() + 30.0
    while (summary := summarize(path)).truncated:  # must not raise, even while the summary is being written
        assert time.monotonic() < deadline, f"the killed run's log was never finished: {summary.lost}"
        time.sleep(0.05)
    counts = {t.name: t.count for t in summary.topics}
    assert counts["/state"] >= 2000
    state_rate = {t.name: t.rate_hz for t in summary.topics}["/state"]
    assert state_rate == pytest.approx(1000.0, rel=0.01)
    assert "run" in summary.metadata and "hold" in summary.metadata["run"]["command"]
    assert not (out / "summary.json").exists()
    # every /state message is whole and in order
    arrays = topic_arrays(path, "/state", ["q_joint_rad"])
    assert arrays["q_joint_rad"].shape == (counts["/state"], 12)
    assert np.all(np.diff(arrays["t_ns"]) > 0)
    # and the CLI reads it too, with no error
    cli = subprocess.run([sys.executable, "-m", "quadcal", "log", "summarize", str(path)],
                         capture_output=True, text=True, timeout=120)
    assert cli.returncode == 0, cli.stderr
    assert "/state" in cli.stdout
