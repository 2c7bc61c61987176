"""Every way a hardware run ends badly — the robot going silent (watchdog), garbage on the link (CRC), Ctrl-C —
ends in the same safe stop: the emulator sees damping commands last and idle wheels, and the log holds the
safe command after every command and state of the run. With 10 % of the replies lost, a run goes on."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time

import pytest

from quadcal.backends.hardware.backend import SAFE_STOP_REPEATS
from quadcal.backends.hardware.udp_link import UdpLink
from quadcal.backends.hardware.unitree_lowlevel import MODE_DAMPING

WATCHDOG_MS = 20.0
ONE_TICK_MS = 1.0
SCHEDULING_SLACK_MS = 5.0  # a loaded test machine may be a few ms late to notice
HELD = ("--start", "drop", "--release-after", "30")  # held in the air for the whole test
CAN_IPV4 = "udp_multicast:239.74.163.7"  # an administratively scoped IPv4 group: routed on loopback in the test netns


def _check_safe_stop(hw, run_dir, stats) -> None:
    """The emulator ended on damping with idle wheels; the log ends with the safe command and accounts for
    every packet the emulator saw. Every stop answers a state (Ctrl-C takes effect at the start of a tick)."""
    assert stats["last_mode"] == "damping" and stats["damping_commands"] >= SAFE_STOP_REPEATS + 1
    assert not stats["wheels_active"] and stats["wheel_torque_nm"] == [0.0, 0.0]
    commands = hw.messages(run_dir, "/command")
    assert commands[-1]["damping_only"] == 1 and not any(c["damping_only"] for c in commands[:-1])
    states = len(hw.messages(run_dir, "/state"))
    assert states == len(commands)
    link = hw.messages(run_dir, "/link")[-1]
    assert link["sent"] == stats["commands"]  # every command sent, safe stop included, counted on both ends
    # every reply counted, but for those still in flight when the socket closed after the last damping commands
    assert 0 <= stats["states_sent"] - (link["received"] + link["bad_crc"]) <= SAFE_STOP_REPEATS


def test_watchdog_stops_within_its_threshold_when_the_robot_goes_silent(cli, hw, hw_profile, emulator, tmp_path):
    path = hw_profile(watchdog_ms=WATCHDOG_MS)
    em = emulator(path, *HELD, "--stop-after", "0.3")
    code, _, err = cli(["drop-test", *hw.hardware_args(path, em, tmp_path)])
    stats = em.stop()
    assert code == 1 and stats["stopped_answering"], err
    # the emulator goes silent on UDP and CAN at once: whichever age passes the threshold first stops the run
    stop = re.search(r"safety stop: watchdog: newest (robot state|wheel feedback) is ([\d.]+) ms old", err)
    age_ms = float(stop.group(2))  # printed to 0.1 ms: an age just past 20 ms reads "20.0"
    assert WATCHDOG_MS <= age_ms <= WATCHDOG_MS + ONE_TICK_MS + SCHEDULING_SLACK_MS
    _check_safe_stop(hw, tmp_path, stats)


def test_crc_errors_in_a_row_stop_the_run(cli, hw, hw_profile, emulator, tmp_path):
    path = hw_profile(watchdog_ms=200.0)
    em = emulator(path, *HELD, "--corrupt-rate", "0.9", "--seed", "3")
    code, _, err = cli(["drop-test", *hw.hardware_args(path, em, tmp_path)])
    stats = em.stop()
    assert code == 1 and "state packets in a row failed their CRC" in err, err
    assert stats["corrupted"] > 0
    _check_safe_stop(hw, tmp_path, stats)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=lambda s: s.name)
def test_a_stop_signal_ends_in_the_safe_stop(hw, hw_profile, emulator, tmp_path, signum):
    """Ctrl-C, SIGTERM (timeout, systemd, docker) and SIGHUP (a closed terminal): damping, idle wheels, the
    summary with the outcome, exit 128 + signal."""
    path = hw_profile(watchdog_ms=200.0)
    em = emulator(path, *HELD, "--can", CAN_IPV4)
    args = [CAN_IPV4 if a == "udp_multicast" else a for a in hw.hardware_args(path, em, tmp_path)]
    client = subprocess.Popen([sys.executable, "-m", "quadcal", "drop-test", *args],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 30
        while not (tmp_path / "run.mcap").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)  # into the loop
        client.send_signal(signum)
        _, err = client.communicate(timeout=30)
    finally:
        if client.poll() is None:
            client.kill()
    stats = em.stop()
    assert client.returncode == 128 + signum and f"interrupted ({signum.name})" in err, err
    _check_safe_stop(hw, tmp_path, stats)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["stop_signal"] == signum.name


def test_a_run_goes_on_with_ten_percent_of_the_replies_lost(cli, hw, hw_profile, emulator, tmp_path):
    """Loss alone does not stop a run (the watchdog is set wide here so that a busy test machine cannot trip it;
    benchmarks/link_loop.py --drop-rate 0.1 runs the same with the profile's 20 ms)."""
    path = hw_profile(watchdog_ms=200.0)
    em = emulator(path, "--start", "drop", "--drop-rate", "0.1", "--seed", "1")
    code, _, err = cli(["drop-test", *hw.hardware_args(path, em, tmp_path)])
    stats = em.stop()
    assert code == 0, err
    link = hw.messages(tmp_path, "/link")[-1]
    assert stats["dropped"] > 0.05 * (stats["dropped"] + stats["states_sent"]) and link["lost"] > 0


class _CtrlCJustAfterSending:
    """A socket whose sendto sends, then gets a SIGINT before it returns: a Ctrl-C at the worst moment."""

    def __init__(self, sock: socket.socket) -> None:
        self._sock = sock

    def sendto(self, data: bytes, address: tuple[str, int]) -> int:
        sent = self._sock.sendto(data, address)
        os.kill(os.getpid(), signal.SIGINT)
        return sent


def test_a_ctrl_c_right_after_a_send_still_counts_it():
    robot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    robot.bind(("127.0.0.1", 0))
    robot.settimeout(1.0)
    link = UdpLink("127.0.0.1", robot.getsockname()[1], 0, "127.0.0.1")
    real = link._sock
    link._sock = _CtrlCJustAfterSending(real)
    # Python's own Ctrl-C handler whatever this process inherited (a shell's background job starts with SIGINT ignored)
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            link.send(b"lowcmd", MODE_DAMPING)
        assert robot.recv(64) == b"lowcmd" and link.stats.sent == 1
    finally:
        signal.signal(signal.SIGINT, inherited)
        real.close()
        robot.close()
