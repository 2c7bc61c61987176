"""--robot / --can parsing, the confirmation a hardware run asks for, and --dry-run sending nothing."""

from __future__ import annotations

import json
import socket
import uuid

import can
import pytest

NOT_SENT = 0.05  # s to wait for a packet that must not come


@pytest.fixture
def listener():
    """A UDP socket where a robot would be: (port, received datagrams)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(NOT_SENT)

    def received() -> list[bytes]:
        out = []
        try:
            while True:
                out.append(sock.recv(2048))
        except (TimeoutError, socket.timeout):
            return out

    yield sock.getsockname()[1], received
    sock.close()


def _one_error_line(err: str, start: str) -> None:
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"quadcal: error: {start}"), err


@pytest.mark.parametrize("value", ["robot", "robot:", ":8007", "10.0.0.1:0", "10.0.0.1:65536", "10.0.0.1:80a",
                                   "a b:8007", "::1:8007"])
def test_bad_robot_address(cli, value):
    code, out, err = cli(["drop-test", "--backend", "hardware", "--robot", value, "--yes"])
    assert code == 2 and out == ""
    _one_error_line(err, "--robot: expected HOST:PORT")


@pytest.mark.parametrize("value", ["can0", "nosuch:can0", "socketcan:", ""])
def test_bad_can_address(cli, value):
    code, out, err = cli(["drop-test", "--backend", "hardware", "--can", value, "--yes"])
    assert code == 2 and out == ""
    _one_error_line(err, "--can: expected INTERFACE[:CHANNEL]")


@pytest.mark.parametrize("option", [["--robot", "127.0.0.1:8007"], ["--can", "virtual"], ["--dry-run"]])
def test_hardware_options_need_the_hardware_backend(cli, option):
    code, _, err = cli(["drop-test", *option])
    assert code == 2
    _one_error_line(err, "--robot, --can and --dry-run need --backend hardware")


def test_no_terminal_and_no_yes_refuses_and_sends_nothing(cli, hw_profile, listener):
    port, received = listener
    code, out, err = cli(["drop-test", "--no-wheels", "--profile", str(hw_profile(base="a1")), "--backend", "hardware",
                          "--robot", f"127.0.0.1:{port}"])
    assert code == 2 and out == ""
    _one_error_line(err, f"a hardware run moves the robot at 127.0.0.1:{port}: confirm with --yes")
    assert received() == []


def test_dry_run_sends_nothing_and_logs_the_commands(cli, hw, hw_profile, listener, tmp_path):
    port, received = listener
    channel = f"dry-{uuid.uuid4()}"
    bus = can.Bus(interface="virtual", channel=channel)
    try:
        code, out, err = cli(["drop-test", "--profile", str(hw_profile()), "--backend", "hardware", "--dry-run",
                              "--robot", f"127.0.0.1:{port}", "--can", f"virtual:{channel}", "--height", "0.05",
                              "--json", "--out", str(tmp_path / "run")])
        frames = bus.recv(timeout=NOT_SENT)
    finally:
        bus.shutdown()
    assert code == 0, err
    summary = json.loads(out)
    assert summary["backend"] == "hardware-dry-run" and summary["safety_stop"] is None
    assert received() == [] and frames is None
    commands = hw.messages(tmp_path / "run", "/command")
    assert len(commands) == summary["ticks"] + 1 and commands[-1]["damping_only"] == 1
    assert commands[0]["kp_nm_per_rad"] == [0.0] * 12  # the soft start begins at zero gain
    assert max(commands[-2]["kp_nm_per_rad"]) > 0
