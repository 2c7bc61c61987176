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

from dataclasses import MISSING, dataclass, field, fields
from typing import Any

import numpy as np

from quadcal.backends.base import Simulator
from quadcal.errors import InputError
from quadcal.robot import GroundTruth
from quadcal.rotations import quat_wxyz_to_matrix
from quadcal.schema import check_fields, param

AXES = {"x": 0, "y": 1, "z": 2}
FRAMES = ("body", "world")
PUSH_FORCE_MAX_N = 5000.0
PUSH_POINT_MAX_M = 0.5  # the trunk is 0.27 × 0.19 × 0.11 m
PUSH_BODY = "trunk"


SCHEDULE = "push schedule"  # the one_of group of at_s and every_s


@dataclass(frozen=True)
class Push:
    """One push model (see the module notes): one schedule, `at_s` or `every_s`. The fields' metadata is the
    push options' (PushParams), so errors name the option."""

    force_n: float = param(0.0, "--push-n", "Push force on the trunk; 0: no push. Simulators only",
                           range=(-PUSH_FORCE_MAX_N, PUSH_FORCE_MAX_N))
    axis: str = param("y", "--push-axis", "Axis the push acts along (a negative --push-n pushes the other way)",
                      choices=tuple(AXES))
    frame: str = param("body", "--push-frame", "Frame of --push-axis: the trunk's at the push's start, or the world's",
                       choices=FRAMES)
    point_m: tuple[float, float, float] = param((0.0, 0.0, 0.0), "--push-point", "Where on the trunk, trunk frame",
                                                range=(-PUSH_POINT_MAX_M, PUSH_POINT_MAX_M), metavar="X Y Z")
    duration_s: float = param(0.1, "--push-duration-s", "How long each push lasts", range=(0.0, 1.0), open_low=True)
    at_s: float | None = param(None, "--push-at-s", "One push, starting at this run time", range=(0.0, 600.0),
                               one_of=SCHEDULE)
    every_s: tuple[float, float] | None = param(None, "--push-every-s", "Random pushes instead, each of random sign, "
                                                "MIN to MAX apart", range=(0.0, 600.0), open_low=True,
                                                metavar="MIN MAX", one_of=SCHEDULE)

    def __post_init__(self) -> None:
        check_fields(self)
        if self.at_s is not None and self.every_s is not None:
            raise InputError("--push-at-s and --push-every-s: expected one schedule, got both")
        if self.every_s is not None and not self.every_s[0] <= self.every_s[1]:
            raise InputError(f"--push-every-s: expected MIN ≤ MAX, got {self.every_s[0]:g} {self.every_s[1]:g}")

    @property
    def active(self) -> bool:
        """A push is scheduled (a force and a schedule)."""
        return self.force_n != 0 and (self.at_s is not None or self.every_s is not None)

    def check_within(self, duration_s: float) -> None:
        """A one-time push must end within a run of `duration_s`."""
        if self.force_n != 0 and self.at_s is not None and not self.at_s + self.duration_s <= duration_s:
            raise InputError(f"--push-at-s: expected the {self.duration_s:g} s push within the {duration_s:g} s "
                             f"run, 0 to {duration_s - self.duration_s:g} s, got {self.at_s:g}")

    def describe(self, sign: float = 1.0) -> str:
        return (f"push {sign * self.force_n:+g} N along {self.frame} {self.axis} for {self.duration_s:g} s"
                + (f" at ({', '.join(f'{v:g}' for v in self.point_m)}) m" if any(self.point_m) else ""))


_PUSH_FIELDS = {f.name: f for f in fields(Push)}


def push_param(name: str, default: Any = MISSING) -> Any:
    """A PushParams field: the Push field `name`'s option, help and checks, with its default or a command's own."""
    f = _PUSH_FIELDS[name]
    return field(default=f.default if default is MISSING else default, metadata=f.metadata)


@dataclass(frozen=True)
class PushParams:
    """The push options as fields of a command's Params (push_n … push_every_s); a command with other defaults
    redeclares those fields with `push_param(name, default)`. `push` is the one Push they describe."""

    push_n: float = push_param("force_n")
    push_axis: str = push_param("axis")
    push_frame: str = push_param("frame")
    push_point_m: tuple[float, float, float] = push_param("point_m")
    push_duration_s: float = push_param("duration_s")
    push_at_s: float | None = push_param("at_s")
    push_every_s: tuple[float, float] | None = push_param("every_s")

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

    def check_backend(self, backend_name: str, simulator: bool) -> None:
        """Pushes are a simulator's doing: an InputError when some are scheduled and the backend is not one."""
        if self.active and not simulator:
            raise InputError(f"--push-n: pushes need a simulator, the {backend_name} backend cannot push the robot")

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
