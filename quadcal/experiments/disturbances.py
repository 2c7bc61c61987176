"""Pushes on the trunk: one model for every walking experiment, applied by a simulator.

A push is a force of `force_n` newtons along an axis (x, y or z) of the trunk's frame (fixed in the world at the
push's start, from the simulator's pose) or of the world frame, at a point of the trunk (m, trunk frame), for
`duration_s` seconds. Its schedule is either one push at `at_s`, from at_s to at_s + duration_s, or random
pushes: the first at the first tick after `random_from_s` + U(a, b), each with a random sign and lasting
duration_s from its first tick, the next U(a, b) after the tick that ended the one before (numpy's generator
seeded with the run's seed draws the gap, then the sign, in that order).

A push is a disturbance, not a control input: the runner applies it after the tick's command (so no
controller sees it), on Simulator backends only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.backends.base import Simulator
from quadcal.errors import InputError
from quadcal.robot import GroundTruth
from quadcal.rotations import quat_wxyz_to_matrix

AXES = {"x": 0, "y": 1, "z": 2}
FRAMES = ("body", "world")
PUSH_FORCE_MAX_N = 5000.0
PUSH_POINT_MAX_M = 0.5  # the trunk is 0.27 × 0.19 × 0.11 m
PUSH_BODY = "trunk"


@dataclass(frozen=True)
class Push:
    """One push model (see the module notes): one schedule, `at_s` or `every_s`."""

    force_n: float = 0.0
    axis: str = "y"
    frame: str = "body"
    point_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    duration_s: float = 0.1
    at_s: float | None = None
    every_s: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if not -PUSH_FORCE_MAX_N <= self.force_n <= PUSH_FORCE_MAX_N:
            raise InputError(f"--push-n: expected at most {PUSH_FORCE_MAX_N:g} N, got {self.force_n:g}")
        if self.axis not in AXES:
            raise InputError(f"--push-axis: expected x, y or z, got {self.axis!r}")
        if self.frame not in FRAMES:
            raise InputError(f"--push-frame: expected body or world, got {self.frame!r}")
        if not all(-PUSH_POINT_MAX_M <= v <= PUSH_POINT_MAX_M for v in self.point_m):
            raise InputError(f"--push-point: expected each coordinate within ±{PUSH_POINT_MAX_M:g} m of the "
                             f"trunk's origin, got {' '.join(f'{v:g}' for v in self.point_m)}")
        if not 0 < self.duration_s <= 1.0:
            raise InputError(f"--push-duration-s: expected 0 to 1 s, got {self.duration_s:g}")
        if self.at_s is not None and self.every_s is not None:
            raise InputError("--push-at-s and --push-every-s: expected one schedule, got both")
        if self.at_s is not None and not 0.0 <= self.at_s <= 600.0:
            raise InputError(f"--push-at-s: expected 0 to 600 s, got {self.at_s:g}")
        if self.every_s is not None and not 0.0 < self.every_s[0] <= self.every_s[1] <= 600.0:
            raise InputError(f"--push-every-s: expected 0 < MIN ≤ MAX ≤ 600 s, got "
                             f"{self.every_s[0]:g} {self.every_s[1]:g}")

    @property
    def active(self) -> bool:
        """A push is scheduled (a force and a schedule)."""
        return self.force_n != 0 and (self.at_s is not None or self.every_s is not None)

    def check_within(self, duration_s: float) -> None:
        """A one-time push must end within a run of `duration_s`."""
        one_push = self.force_n != 0 and self.at_s is not None
        if one_push and not self.at_s + self.duration_s <= duration_s:  # type: ignore[operator]
            raise InputError(f"--push-at-s: expected the {self.duration_s:g} s push within the {duration_s:g} s "
                             f"run, 0 to {duration_s - self.duration_s:g} s, got {self.at_s:g}")

    def describe(self, sign: float = 1.0) -> str:
        return (f"push {sign * self.force_n:+g} N along {self.frame} {self.axis} for {self.duration_s:g} s"
                + (f" at ({', '.join(f'{v:g}' for v in self.point_m)}) m" if any(self.point_m) else ""))


class PushParams:
    """For a command's Params dataclass that holds the push options as fields push_n … push_every_s (each command
    with its own defaults): `push` is the one Push they describe."""

    push_n: float
    push_axis: str
    push_frame: str
    push_point_m: tuple[float, float, float]
    push_duration_s: float
    push_at_s: float | None
    push_every_s: tuple[float, float] | None

    @property
    def push(self) -> Push:
        return Push(self.push_n, self.push_axis, self.push_frame, self.push_point_m, self.push_duration_s,
                    self.push_at_s, self.push_every_s)


class Disturbances:
    """The push schedule of one run, applied through a Simulator's `apply_wrench`."""

    def __init__(self, push: Push, seed: int, random_from_s: float = 0.0) -> None:
        self.push = push
        self.rng = np.random.default_rng(seed)
        self._on = False
        self._sign = 1.0
        self._end_s = -1.0
        self._next_s = (random_from_s + self.rng.uniform(*push.every_s)) if push.every_s is not None else np.inf

    @property
    def active(self) -> bool:
        return self.push.active

    def update(self, sim: Simulator, t_s: float, truth: GroundTruth) -> str | None:
        """Start or end a push at run time t_s (s); returns the event to note when one starts."""
        p = self.push
        if not p.active:
            return None
        if p.at_s is not None:
            wanted = p.at_s <= t_s < p.at_s + p.duration_s
            if wanted == self._on:
                return None
            return self._set(sim, wanted, truth)
        if not self._on and t_s >= self._next_s:
            self._sign = float(self.rng.choice([-1.0, 1.0]))
            self._end_s = t_s + p.duration_s
            return self._set(sim, True, truth)
        if self._on and t_s >= self._end_s:
            self._next_s = t_s + self.rng.uniform(*p.every_s)  # type: ignore[misc]
            self._set(sim, False, truth)
        return None

    def _set(self, sim: Simulator, on: bool, truth: GroundTruth) -> str | None:
        p = self.push
        force = np.zeros(3)
        if on:
            force[AXES[p.axis]] = self._sign * p.force_n
            if p.frame == "body":
                force = quat_wxyz_to_matrix(truth.base_quat_wxyz) @ force
        point = np.asarray(p.point_m, dtype=float) if any(p.point_m) else None
        sim.apply_wrench(PUSH_BODY, force, np.zeros(3), point)
        self._on = on
        return p.describe(self._sign) if on else None
