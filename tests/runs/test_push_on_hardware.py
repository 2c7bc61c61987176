"""A push asked of the hardware backend is refused in one line, exit 2, before any backend is made or any socket
opened: the robot's address (a UDP socket of the test's own on 127.0.0.1) receives nothing, no backend class is
constructed and no run folder is made. The same holds for a run file with such a command and under --check."""

from __future__ import annotations

import socket
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

import quadcal.backends as backends
from quadcal.backends.hardware.backend import HardwareBackend

Cli = Callable[..., tuple[int, str, str]]
REFUSAL = "quadcal: error: --push-n: pushes need a simulator, the hardware backend cannot push the robot"
PUSH = ["--push-n", "40"]


@pytest.fixture
def robot_port() -> Iterator[socket.socket]:
    """A UDP socket on 127.0.0.1 standing for the robot: anything sent to it is a packet that left for the robot."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.3)
    yield sock
    sock.close()


@pytest.fixture
def constructed(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The names of the backends opened and of HardwareBackend instances made while the test runs."""
    made: list[str] = []
    open_backend, init = backends.open_backend, HardwareBackend.__init__

    def opening(name: str, *args, **kwargs):
        made.append(f"open_backend({name})")
        return open_backend(name, *args, **kwargs)

    def making(self, *args, **kwargs):
        made.append("HardwareBackend")
        init(self, *args, **kwargs)

    monkeypatch.setattr(backends, "open_backend", opening)
    monkeypatch.setattr(HardwareBackend, "__init__", making)
    return made


def _nothing_received(sock: socket.socket) -> bool:
    try:
        sock.recvfrom(2048)
    except TimeoutError:
        return True
    return False


@pytest.mark.parametrize("argv", [
    ["run-mpc", "--duration", "2", "--push-at-s", "1.5", *PUSH],
    ["beam-walk", "--duration", "2", *PUSH],
    ["run-cimpc", "--duration", "2", "--push-at-s", "1.0", *PUSH],
])
def test_a_push_on_hardware_is_refused_before_the_backend_opens(argv: list[str], quadcal: Cli, tmp_path: Path,
                                                                 robot_port: socket.socket,
                                                                 constructed: list[str]) -> None:
    host, port = robot_port.getsockname()
    out = tmp_path / "run"
    code, stdout, stderr = quadcal(*argv, "--backend", "hardware", "--robot", f"{host}:{port}", "--yes",
                                   "--out", str(out), "--quiet")
    assert (code, stdout, stderr.strip()) == (2, "", REFUSAL)
    assert constructed == [] and not out.exists()
    assert _nothing_received(robot_port)


def test_a_run_file_with_a_push_on_hardware_is_refused_and_checked(quadcal: Cli, tmp_path: Path,
                                                                  robot_port: socket.socket,
                                                                  constructed: list[str]) -> None:
    host, port = robot_port.getsockname()
    profile = tmp_path / "robot.yaml"  # the emulated robot's profile (loopback), at the test's port
    profile.write_text(f"inherits: a1_rw_emulated\nname: here\nhardware: {{robot_host: {host}, robot_port: {port}}}\n")
    run_file = tmp_path / "push.yaml"
    run_file.write_text(f"command: run-mpc\nprofile: {profile}\nbackend: hardware\n"
                        "params: {duration: 2.0, push_n: 40.0, push_at_s: 1.5}\n")
    code, _, stderr = quadcal("run", str(run_file), "--out", str(tmp_path / "run"))
    assert (code, stderr.strip()) == (2, REFUSAL)
    code, _, stderr = quadcal("run", "--check", str(run_file))  # the check names the file
    assert (code, stderr.strip()) == (2, REFUSAL.replace("error: ", f"error: {run_file}: "))
    assert constructed == [] and not (tmp_path / "run").exists()
    assert _nothing_received(robot_port)


def test_the_same_push_on_the_simulator_checks_out(quadcal: Cli, tmp_path: Path) -> None:
    """The refusal is the hardware's: the same run file on MuJoCo passes its check."""
    run_file = tmp_path / "push.yaml"
    run_file.write_text("command: run-mpc\nbackend: mujoco\nparams: {duration: 2.0, push_n: 40.0, push_at_s: 1.5}\n")
    code, _, stderr = quadcal("run", "--check", str(run_file))
    assert code == 0, stderr
