"""CAN over UDP multicast stays on this computer: the socket options the kernel holds for the bus (read back with
getsockopt), the group joined on loopback only (/proc/net/igmp), and frames crossing to another process."""

from __future__ import annotations

import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import can
import pytest

from quadcal.backends.hardware.can_bus import open_bus
from quadcal.backends.hardware.can_udp import DEFAULT_GROUP
from quadcal.errors import InputError, ProfileError
from quadcal.profile import load_profile

RECEIVE_TIMEOUT_S = 5.0


@pytest.fixture
def bus():
    b = open_bus("udp_multicast", None)
    yield b
    b.shutdown()


def _socket_of(bus: can.BusABC) -> socket.socket:
    """A second handle on the bus's own socket (a dup of its descriptor: the same kernel socket)."""
    return socket.fromfd(bus.fileno(), socket.AF_INET, socket.SOCK_DGRAM)


def _igmp_devices(group: str) -> list[str]:
    """The interfaces on which this network namespace is a member of `group`, from /proc/net/igmp (groups are
    printed as the 32-bit address in host byte order, in hex)."""
    want = f"{int.from_bytes(socket.inet_aton(group), sys.byteorder):08X}"
    devices, device = [], ""
    for line in Path("/proc/net/igmp").read_text().splitlines()[1:]:
        if not line[:1].isspace():
            device = line.split()[1]
        elif line.split()[0] == want:
            devices.append(device)
    return devices


def test_the_default_bus_is_on_loopback_with_ttl_zero(bus):
    with _socket_of(bus) as sock:
        assert sock.getsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL) == 0
        assert sock.getsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP) == 1
        assert socket.inet_ntoa(sock.getsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, 4)) == "127.0.0.1"
        assert sock.getsockname() == ("239.74.163.2", 43113)
    assert _igmp_devices("239.74.163.2") == ["lo"]


def test_a_frame_reaches_a_bus_in_another_process(bus):
    child = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        from quadcal.backends.hardware.can_bus import open_bus
        bus = open_bus("udp_multicast", "{DEFAULT_GROUP}")
        print("ready", flush=True)
        while (msg := bus.recv({RECEIVE_TIMEOUT_S})) is not None and msg.arbitration_id != 0x123:
            pass
        print(msg.data.hex() if msg is not None else "nothing", flush=True)
        bus.shutdown()
        """)], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "ready"
        bus.send(can.Message(arbitration_id=0x123, data=b"\xca\xfe", is_extended_id=False))
        assert child.stdout.readline().strip() == "cafe"
        assert child.wait(RECEIVE_TIMEOUT_S) == 0
    finally:
        if child.poll() is None:
            child.kill()
        child.communicate()


def test_a_second_bus_here_receives_and_so_does_the_sender(bus):
    other = open_bus("udp_multicast", "239.74.163.2")
    try:
        bus.send(can.Message(arbitration_id=0x7, data=b"\x01", is_extended_id=False))
        got = other.recv(RECEIVE_TIMEOUT_S)
        own = bus.recv(RECEIVE_TIMEOUT_S)
        assert (got.arbitration_id, bytes(got.data)) == (0x7, b"\x01") and own.arbitration_id == 0x7
    finally:
        other.shutdown()


@pytest.mark.parametrize("channel", ["ff15::1", "10.0.0.1", "can0", "239.1.2"])
def test_a_channel_that_is_no_ipv4_group_is_one_input_error(channel):
    with pytest.raises(InputError, match=r"CAN udp_multicast channel .*expected an IPv4 multicast group"):
        open_bus("udp_multicast", channel)


def test_the_hop_limit_key_defaults_to_zero_and_is_range_checked(write_yaml):
    assert load_profile("a1_rw").profile.hardware.can_udp_hop_limit == 0
    assert load_profile("a1_rw_emulated").profile.hardware.can_udp_hop_limit == 0
    for bad in (-1, 256, 1.5):
        path = write_yaml(f"hop_{bad}.yaml", f"""
            inherits: a1_rw
            name: hop
            hardware:
              can_udp_hop_limit: {bad}
            """)
        with pytest.raises(ProfileError, match=r"hardware\.can_udp_hop_limit: expected a .*number in \[0, 255\]"):
            load_profile(path)
