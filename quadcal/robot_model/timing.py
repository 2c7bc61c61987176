"""Time on the way between the controller and the robot, at physics-step resolution.

A command sent at physics step n with delay d reaches the motors at step n + ceil(d / physics_dt) (a delay of
zero: at once); until then the motors keep the newest command that has arrived. A sensor reading the controller
gets at step n was taken at step n − round(latency / physics_dt).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Generic, TypeVar

T = TypeVar("T")

STEP_ROUNDING = 1e-9  # a delay that is a whole number of steps up to float error is that number


def delay_steps(delay_s: float, physics_dt_s: float) -> int:
    """Whole physics steps a delay takes, rounded up (0 s: 0 steps)."""
    return max(0, math.ceil(delay_s / physics_dt_s - STEP_ROUNDING))


class DelayLine(Generic[T]):
    """Values in flight: `send(v, step, delay_steps)`, then `at(step)` is the newest value arrived by `step`.
    Arrivals keep their sending order (a later value never overtakes an earlier one on one link)."""

    def __init__(self, initial: T):
        self._current = initial
        self._in_flight: deque[tuple[int, T]] = deque()
        self._last_due = -1

    def reset(self, initial: T) -> None:
        self._current = initial
        self._in_flight.clear()
        self._last_due = -1

    def send(self, value: T, step: int, n_delay_steps: int) -> None:
        due = max(step + n_delay_steps, self._last_due)
        self._last_due = due
        if due <= step:
            self._current = value
            self._in_flight.clear()
        else:
            self._in_flight.append((due, value))

    def at(self, step: int) -> T:
        q = self._in_flight
        while q and q[0][0] <= step:
            self._current = q.popleft()[1]
        return self._current


class SampleHistory(Generic[T]):
    """The last n+1 samples, one per physics step: `push(sample)` each step, `delayed()` is the one n steps old
    (the oldest kept until n steps have been pushed)."""

    def __init__(self, n_delay_steps: int, first: T):
        self.n = n_delay_steps
        self._buf: deque[T] = deque([first], maxlen=n_delay_steps + 1)

    def reset(self, first: T) -> None:
        self._buf.clear()
        self._buf.append(first)

    def push(self, sample: T) -> None:
        self._buf.append(sample)

    def delayed(self) -> T:
        return self._buf[0]
