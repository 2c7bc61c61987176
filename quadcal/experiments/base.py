"""What an experiment is: a small object with hooks that the one runner calls.

    setup(ctx)            once, before the first tick (robot pose, controllers)
    step(ctx, state)      every control tick: SensorState -> Command (the safety layer filters it)
    done(ctx, state)      True ends the run before its maximum duration
    metrics(ctx)          after the loop: a JSON-able dict, the run's summary
    targets(metrics)      pass/fail lines against the experiment's targets, for the report
    plot(ctx, out_dir)    PNG files for the report

An experiment never reads `ctx.backend.truth()` inside `step`; ground truth is for metrics only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from quadcal.backends.base import Backend
from quadcal.robot import Command, SceneSpec, SensorState, StartPose
from quadcal.errors import InputError
from quadcal.model import standing
from quadcal.profile import ProfileFile
from quadcal.record.targets import Target

SEED_MAX = 2**63 - 1


def check_seed(seed: int) -> None:
    """Seeds are what numpy's generators take: whole numbers 0 to 2⁶³ − 1."""
    if not 0 <= seed <= SEED_MAX:
        raise InputError(f"--seed: expected a whole number 0 to 2^63 - 1, got {seed}")


def standing_start(profile_file: ProfileFile, clearance_m: float = 0.0) -> StartPose:
    """Standing on flat ground in the profile's stand pose, feet `clearance_m` above the ground
    (quadcal.model.standing, which the emulator uses too)."""
    return standing.standing_start(profile_file.profile, clearance_m)


@dataclass
class RunContext:
    profile_file: ProfileFile
    backend: Backend
    params: Any
    events: list[tuple[float, str]] = field(default_factory=list)
    recorder_hook: Callable[[str, float, dict[str, Any]], None] | None = None

    @property
    def profile(self):
        return self.profile_file.profile

    def event(self, t_s: float, message: str) -> None:
        """Note something that happened (recorded on /events by the runner)."""
        self.events.append((t_s, message))

    def record(self, topic: str, t_s: float, msg: dict[str, Any]) -> None:
        """Log an experiment-specific message (e.g. /mpc) on its own topic."""
        if self.recorder_hook is not None:
            self.recorder_hook(topic, t_s, msg)


class Experiment:
    """Base class: override the hooks you need."""

    name = "experiment"
    max_duration_s: float = 10.0

    def start_pose(self, profile_file: ProfileFile) -> StartPose:
        """Where a simulated run starts (the real robot is placed by hand)."""
        return StartPose()

    def scene(self) -> SceneSpec | None:
        """The simulated world, when it is not the profile's default scene."""
        return None

    def setup(self, ctx: RunContext) -> None:
        pass

    def step(self, ctx: RunContext, state: SensorState) -> Command:
        raise NotImplementedError

    def done(self, ctx: RunContext, state: SensorState) -> bool:
        return False

    def metrics(self, ctx: RunContext) -> dict[str, Any]:
        return {}

    def targets(self, metrics: dict[str, Any]) -> list[Target]:
        return []

    def plot(self, ctx: RunContext, out_dir: Path) -> list[Path]:
        return []
