"""A minimal Foxglove WebSocket protocol client on the standard library alone (RFC 6455 framing written out here,
independent of the server's implementation): it subscribes to the topics asked for as they are advertised and
keeps each message's log time and JSON payload.

As a script: `python ws_client.py HOST PORT SECONDS TOPIC...` prints {"advertised": [...], "messages": {topic:
[[log_time_ns, payload], ...]}} once the server closes the connection or SECONDS have passed.
"""

from __future__ import annotations

import base64
import json
import os
import socket
import struct
import sys
import time

SUBPROTOCOL = "foxglove.sdk.v1"
_TEXT, _BINARY, _CLOSE, _PING, _PONG = 0x1, 0x2, 0x8, 0x9, 0xA
_MESSAGE_DATA = 0x01  # server binary opcode: subscription id (u32), log time (u64), payload


class Connection:
    """A socket and the bytes read from it but not yet used."""

    def __init__(self, sock: socket.socket, pending: bytes):
        self.sock, self.pending = sock, pending

    def read_exact(self, n: int) -> bytes:
        while len(self.pending) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError("closed")
            self.pending += chunk
        out, self.pending = self.pending[:n], self.pending[n:]
        return out


def connect(host: str, port: int, timeout_s: float) -> Connection:
    """Open the WebSocket (retrying until the server listens or `timeout_s` passes) and check the upgrade."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            sock = socket.create_connection((host, port), timeout=1.0)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall((f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                  f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                  f"Sec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n").encode())
    response = b""
    while b"\r\n\r\n" not in response:
        chunk = sock.recv(4096)
        if not chunk:
            raise ConnectionError("closed during the upgrade")
        response += chunk
    head, _, rest = response.partition(b"\r\n\r\n")
    if not head.startswith(b"HTTP/1.1 101"):
        raise ConnectionError(f"upgrade refused: {head.decode(errors='replace')}")
    sock.settimeout(0.5)
    return Connection(sock, rest)


def read_frame(conn: Connection) -> tuple[int, bytes]:
    """One whole (defragmented) frame from the server: opcode and payload (servers do not mask)."""
    opcode, payload = None, b""
    while True:
        b0, b1 = conn.read_exact(2)
        size = b1 & 0x7F
        if size == 126:
            (size,) = struct.unpack(">H", conn.read_exact(2))
        elif size == 127:
            (size,) = struct.unpack(">Q", conn.read_exact(8))
        mask = conn.read_exact(4) if b1 & 0x80 else None
        data = conn.read_exact(size)
        if mask is not None:
            data = bytes(c ^ mask[i % 4] for i, c in enumerate(data))
        if opcode is None or b0 & 0x0F:
            opcode = b0 & 0x0F
        payload += data
        if b0 & 0x80:
            return opcode, payload


def send_frame(conn: Connection, opcode: int, payload: bytes) -> None:
    """One masked frame (clients must mask)."""
    mask = os.urandom(4)
    size = len(payload)
    header = bytes([0x80 | opcode]) + (bytes([0x80 | size]) if size < 126 else
                                       bytes([0x80 | 126]) + struct.pack(">H", size) if size < 65536 else
                                       bytes([0x80 | 127]) + struct.pack(">Q", size))
    conn.sock.sendall(header + mask + bytes(c ^ mask[i % 4] for i, c in enumerate(payload)))


def watch(host: str, port: int, seconds: float, topics: set[str]) -> dict:
    """Subscribe to `topics` as they are advertised and collect their messages until the server closes or
    `seconds` pass (connecting counts)."""
    deadline = time.monotonic() + seconds
    conn = connect(host, port, seconds)
    advertised: list[str] = []
    by_subscription: dict[int, str] = {}
    messages: dict[str, list] = {topic: [] for topic in topics}
    try:
        while time.monotonic() < deadline:
            try:
                opcode, payload = read_frame(conn)
            except socket.timeout:
                continue
            except ConnectionError:
                break
            if opcode == _TEXT:
                op = json.loads(payload)
                if op.get("op") == "advertise":
                    subscriptions = []
                    for channel in op["channels"]:
                        advertised.append(channel["topic"])
                        if channel["topic"] in topics:
                            sub = len(by_subscription) + 1
                            by_subscription[sub] = channel["topic"]
                            subscriptions.append({"id": sub, "channelId": channel["id"]})
                    if subscriptions:
                        send_frame(conn, _TEXT, json.dumps({"op": "subscribe",
                                                            "subscriptions": subscriptions}).encode())
            elif opcode == _BINARY and payload[0] == _MESSAGE_DATA:
                sub, log_time_ns = struct.unpack_from("<IQ", payload, 1)
                messages[by_subscription[sub]].append([log_time_ns, json.loads(payload[13:])])
            elif opcode == _PING:
                send_frame(conn, _PONG, payload)
            elif opcode == _CLOSE:
                break
    finally:
        conn.sock.close()
    return {"advertised": advertised, "messages": messages}


if __name__ == "__main__":
    host, port, seconds, *wanted = sys.argv[1:]
    sys.stdout.write(json.dumps(watch(host, int(port), float(seconds), set(wanted))) + "\n")
