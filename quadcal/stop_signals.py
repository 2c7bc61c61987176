"""The signals that end a run early — SIGINT (Ctrl-C), SIGTERM (`timeout`, systemd, docker), SIGHUP (a closed
terminal) — as one exception, `StopSignal`, and the exit code 128 + signal number (130, 143, 129) it ends in.

Python turns SIGINT into KeyboardInterrupt wherever it lands; `raising_handlers()` gives SIGTERM and SIGHUP the
same (a StopSignal is a KeyboardInterrupt), so each of them unwinds through the `finally` blocks that stop the
robot and finish the log instead of killing the process where it stands. `DeferredStop` (the control loops)
only notes the first signal; `check()` raises it where no send, count or record can be cut in half.

A solver that takes SIGINT for itself while it iterates (OSQP) stops with an "interrupted" status and Python
never sees the signal: `solve_passing_sigint` sends it again to this process, so the Ctrl-C reaches whichever
handler is in place, and runs the solve again, so that the tick still gets a solution.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator
from types import FrameType, TracebackType
from typing import TypeVar

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
T = TypeVar("T")


class StopSignal(KeyboardInterrupt):
    """A stop signal, raised in the main thread; `exit_code` is the shell's 128 + signal number."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


def signal_of(exc: KeyboardInterrupt) -> int:
    """The signal behind a KeyboardInterrupt: a StopSignal's own, else SIGINT (Python's Ctrl-C)."""
    return exc.signum if isinstance(exc, StopSignal) else int(signal.SIGINT)


def _raise_stop(signum: int, frame: FrameType | None) -> None:
    raise StopSignal(signum)


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def raising_handlers() -> Iterator[None]:
    """Within the block every stop signal raises StopSignal where it lands (main thread only: elsewhere signals
    cannot be set); the previous handlers come back after it."""
    if not _in_main_thread():
        yield
        return
    previous = {signum: signal.signal(signum, _raise_stop) for signum in STOP_SIGNALS}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


class DeferredStop:
    """Within the block a stop signal only sets `signum`; `check()` raises it as StopSignal. A second stop
    signal raises at once. Nested blocks share what they note: an inner block starts with the signal the
    enclosing one noted and hands its own back on exit. Outside the main thread (where signals cannot be
    caught) it does nothing."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._previous: dict[int, object] = {}
        self._outer: DeferredStop | None = None

    def __enter__(self) -> DeferredStop:
        if _in_main_thread():
            for signum in STOP_SIGNALS:
                self._previous[signum] = signal.signal(signum, self._note)
            outer = getattr(self._previous[signal.SIGINT], "__self__", None)
            self._outer = outer if isinstance(outer, DeferredStop) else None
            if self._outer is not None and self.signum is None:
                self.signum = self._outer.signum
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        for signum, previous in self._previous.items():
            signal.signal(signum, previous)  # type: ignore[arg-type]
        self._previous.clear()
        if self._outer is not None and self._outer.signum is None:
            self._outer.signum = self.signum

    def _note(self, signum: int, frame: FrameType | None) -> None:
        if self.signum is not None:
            raise StopSignal(signum)
        self.signum = signum

    def check(self) -> None:
        """Raise the noted stop signal, if any."""
        if self.signum is not None:
            raise StopSignal(self.signum)


def solve_passing_sigint(solve: Callable[[], T], interrupted: Callable[[T], bool]) -> T:
    """`solve()` until its result is not `interrupted`, sending each SIGINT the solver took back to this
    process first (a Python handler that raises, e.g. the default one, ends the loop there)."""
    while True:
        result = solve()
        if not interrupted(result):
            return result
        signal.raise_signal(signal.SIGINT)  # CPython runs the Python handler before this returns
