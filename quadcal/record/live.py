"""The live view: a run's log channels served over the Foxglove WebSocket protocol (foxglove-sdk) while it runs.

A `LiveSender` lives in the recorder's writer process (quadcal.record.writer), which receives every record of the
log in order and off the control loop's process: the loop pays nothing for it. The writer process offers each
message, as the log stores it, to a bounded queue (`QUEUE_MESSAGES`); a sender thread takes them from there into
foxglove-sdk's server, whose own threads (Rust, outside the GIL) send them to each client, keeping a backlog per
client and dropping that client's oldest when it falls behind. When the queue is full the message is not queued
but dropped and counted (`LiveStats.dropped`), so a slow sender never holds up the log, let alone the loop.
Every channel of the log is advertised (schemas as in the log); messages carry their log times.

The server binds to 127.0.0.1 unless a host is given: the live view is for this machine unless asked otherwise.
"""

from __future__ import annotations

import queue
import socket
import threading
import time
from dataclasses import dataclass
from types import ModuleType
from typing import Any

from quadcal.errors import InputError

DEFAULT_HOST = "127.0.0.1"
QUEUE_MESSAGES = 4096  # about 1 s of a run-mpc log (4 topics at 1 kHz)
SERVER_NAME = "quadcal"
_LINGER_S = 0.3  # the last messages' time to reach connected clients
_JOIN_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class LiveAddress:
    """Where the live view listens."""

    host: str
    port: int

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"


@dataclass(frozen=True)
class LiveReady:
    """The writer process's word that the server listens (sent before the first record is read)."""

    url: str


@dataclass(frozen=True)
class LiveStats:
    """What the live view did: messages handed to the server and messages dropped because the queue was full."""

    url: str
    sent: int
    dropped: int


def parse_live_address(text: str, option: str = "--live") -> LiveAddress:
    """'[HOST:]PORT' (host default 127.0.0.1, port 1-65535) -> LiveAddress; anything else is an InputError."""
    host, sep, port = text.rpartition(":")
    host = host if sep else DEFAULT_HOST
    if not host or any(c.isspace() or c == ":" for c in host) or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise InputError(f"{option}: expected [HOST:]PORT with a port 1-65535 (e.g. 8765 or 127.0.0.1:8765), "
                         f"got {text!r}")
    return LiveAddress(host, int(port))


def check_listenable(address: LiveAddress, option: str = "--live") -> None:
    """An InputError unless a TCP server could listen on `address` now (as the server binds: SO_REUSEADDR)."""
    try:
        with socket.socket(socket.AF_INET6 if ":" in address.host else socket.AF_INET) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            probe.bind((address.host, address.port))
            probe.listen(1)
    except OSError as exc:
        raise InputError(f"{option} {address.host}:{address.port}: cannot listen there ({exc.strerror or exc})"
                         ) from None


def foxglove_sdk(option: str = "--live") -> ModuleType:
    """The foxglove-sdk module, or an InputError saying how to install it."""
    try:
        import foxglove
    except ImportError:
        raise InputError(f"{option}: the live view needs foxglove-sdk (pip install 'quadcal[live]')") from None
    if not hasattr(foxglove, "start_server"):  # (the repo's foxglove/ layout folder imports as a namespace)
        raise InputError(f"{option}: the live view needs foxglove-sdk (pip install 'quadcal[live]')")
    return foxglove


class LiveSender:
    """A Foxglove WebSocket server and the thread that feeds it from a bounded queue (see the module docstring).

    Call `add_channel` and `offer` from one thread; `close` stops the server and returns the counts.
    """

    def __init__(self, address: LiveAddress, queue_messages: int = QUEUE_MESSAGES):
        """Start listening on `address`; an OSError (say, the port is taken) names the address."""
        self._fox = foxglove_sdk()
        self._fox.set_log_level("CRITICAL")  # the SDK logs nothing at CRITICAL: library code does not print
        self._context = self._fox.Context()
        try:
            self._server = self._fox.start_server(name=SERVER_NAME, host=address.host, port=address.port,
                                                  context=self._context)
        except Exception as exc:  # foxglove-sdk raises its own error type for a failed bind
            raise OSError(f"{address.url}: cannot listen ({exc})") from exc
        self.url = address.url
        self._queue: queue.Queue[tuple[Any, int, bytes] | None] = queue.Queue(maxsize=queue_messages)
        self.sent = 0
        self.dropped = 0
        self._thread = threading.Thread(target=self._send, name="quadcal-live", daemon=True)
        self._thread.start()

    def add_channel(self, topic: str, schema_name: str, json_schema: bytes) -> Any:
        """Advertise a JSON channel with its JSON schema; returns the handle `offer` takes."""
        schema = self._fox.Schema(name=schema_name, encoding="jsonschema", data=json_schema)
        return self._fox.Channel(topic, schema=schema, message_encoding="json", context=self._context)

    def offer(self, channel: Any, log_time_ns: int, payload: bytes) -> None:
        """Queue one message for the sender thread, or drop and count it when the queue is full."""
        try:
            self._queue.put_nowait((channel, log_time_ns, payload))
        except queue.Full:
            self.dropped += 1

    def close(self) -> LiveStats:
        """Send what is queued, stop the server and return the counts."""
        self._queue.put(None)
        self._thread.join(_JOIN_TIMEOUT_S)
        # The SDK sends to each client from a queue of its own and has no flush: stopping at once could cut
        # off a run's last messages (its safe stop), so the server lingers before it stops.
        time.sleep(_LINGER_S)
        self._server.stop()
        return LiveStats(self.url, self.sent, self.dropped)

    def _send(self) -> None:
        while (item := self._queue.get()) is not None:
            channel, log_time_ns, payload = item
            channel.log(payload, log_time=log_time_ns)
            self.sent += 1
