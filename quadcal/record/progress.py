"""A run's progress: what the loop reports (RunStatus, from RunTicker), a sweep's (SweepTally), and how a
command shows either (ProgressLine).

Library code builds statuses and hands them to a sink (any callable); only the CLI's sink writes to stderr.
ProgressLine redraws one line in place at most `TTY_PERIOD_S` apart on a terminal, from the start (a phase
change, `phase()`, at once). Otherwise (a log file, a CI console) it prints a plain status line every
`PLAIN_PERIOD_S`, the first one `PLAIN_PERIOD_S` after the start and no phase lines: a command that fails
early still writes its one error line alone, as scripts reading stderr expect.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol, TextIO

import numpy as np

TTY_PERIOD_S = 0.25
PLAIN_PERIOD_S = 5.0
_RAD_S_TO_RPM = 60.0 / (2.0 * np.pi)
_EVENT_CHARS = 60


@dataclass(frozen=True)
class RunStatus:
    """One progress report: run time against the planned duration, real-time factor, key figure, phase."""

    command: str
    phase: str
    t_s: float
    duration_s: float
    realtime_factor: float | None
    figure: str

    def line(self) -> str:
        rtf = f"{self.realtime_factor:.2f}x" if self.realtime_factor is not None else "-"
        figure = f" · {self.figure}" if self.figure else ""
        return (f"{self.command}: {self.phase} · {self.t_s:5.1f}/{self.duration_s:.1f} s · "
                f"real-time {rtf}{figure}")


class RunTicker:
    """Builds a RunStatus from the loop's state at most every `period_s` of wall time and passes it to `sink`.

    The phase is the experiment's latest event (e.g. "gait trot started", a calibration probe); the key
    figure the largest reaction wheel speed, when the robot has wheels.
    """

    def __init__(self, command: str, duration_s: float, sink: Callable[[RunStatus], None],
                 period_s: float = TTY_PERIOD_S):
        self._command, self._duration_s, self._sink, self._period_s = command, duration_s, sink, period_s
        self._phase = "running"
        self._wall0_s: float | None = None
        self._t0_s = 0.0
        self._next_wall_s = 0.0

    def tick(self, t_s: float, wheel_speed_rad_s: np.ndarray, events: Sequence[tuple[float, str]]) -> None:
        """Called every control tick with the tick's run time, wheel speeds and not-yet-flushed events."""
        if events:
            self._phase = events[-1][1][:_EVENT_CHARS]
        now_s = time.monotonic()
        if self._wall0_s is None:
            self._wall0_s, self._t0_s = now_s, t_s
        elif now_s < self._next_wall_s and not events:
            return
        self._next_wall_s = now_s + self._period_s
        wall_s = now_s - self._wall0_s
        elapsed_s = t_s - self._t0_s
        figure = (f"wheels {np.max(np.abs(wheel_speed_rad_s)) * _RAD_S_TO_RPM:.0f} rpm"
                  if len(wheel_speed_rad_s) else "")
        self._sink(RunStatus(self._command, self._phase, elapsed_s, self._duration_s,
                             elapsed_s / wall_s if wall_s > 0 else None, figure))


@dataclass
class SweepTally:
    """A sweep's runs: finished (ok, failed, kept from an earlier sweep), running, and the time left estimated
    from the runs done so far: (elapsed wall time / runs that ran) × runs left (the workers' parallelism is
    already in the elapsed time)."""

    total: int
    workers: int
    done: int = 0
    failed: int = 0
    kept: int = 0
    last: str = ""
    started_s: float = field(default_factory=lambda: time.monotonic())  # looked up at each call

    def add(self, name: str, status: str, ran: bool, error: str | None) -> SweepTally:
        """Count one finished run; returns self (a status for ProgressLine)."""
        self.done += 1
        self.failed += status != "ok"
        self.kept += not ran
        self.last = f"{name}: {status if ran else 'kept'}" + (f" ({error})" if error else "")
        return self

    def eta_s(self) -> float | None:
        ran = self.done - self.kept
        if ran == 0:
            return None
        return (time.monotonic() - self.started_s) / ran * (self.total - self.done)

    def line(self) -> str:
        eta = self.eta_s()
        running = min(self.workers, self.total - self.done)
        return (f"sweep: {self.done}/{self.total} done · {running} running · {self.failed} failed · "
                f"ETA {'-' if eta is None else f'{eta:.0f} s'} · {self.last}")


class _Status(Protocol):
    def line(self) -> str: ...


class ProgressLine:
    """The CLI's sink: one status line on `stream` (stderr), redrawn on a terminal, plain lines otherwise."""

    def __init__(self, stream: TextIO):
        self._stream = stream
        self._tty = stream.isatty()
        self._period_s = TTY_PERIOD_S if self._tty else PLAIN_PERIOD_S
        self._last_s: float | None = None if self._tty else time.monotonic()
        self._width = 0

    def phase(self, text: str) -> None:
        """On a terminal, show `text` now (e.g. "opening the backend"); the run's first status follows at once."""
        if self._tty:
            self._show(text)

    def __call__(self, status: _Status) -> None:
        now_s = time.monotonic()
        if self._last_s is not None and now_s - self._last_s < self._period_s:
            return
        self._last_s = now_s
        self._show(status.line())

    def close(self) -> None:
        """End a redrawn line, so what follows starts on a line of its own."""
        if self._tty and self._width:
            self._stream.write("\n")
            self._stream.flush()
        self._width = 0

    def _show(self, text: str) -> None:
        if self._tty:
            self._stream.write("\r" + text.ljust(self._width))
            self._width = len(text)
        else:
            self._stream.write(text + "\n")
        self._stream.flush()
