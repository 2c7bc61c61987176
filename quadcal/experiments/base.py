"""What an experiment is: a small object with hooks that the one runner calls.

    setup(ctx)            once, before the first tick (robot pose, controllers)
    step(ctx, state)      every control tick: the backend's state -> its command (the safety layer filters it)
    observe(ctx, state, cmd, truth)
                          every tick, after the command is sent: record what happened (truth: the simulator's
                          ground truth, None on a robot); it may not change what is commanded
    done(ctx, state)      True ends the run before its maximum duration (judged from the state, as on a robot)
    metrics(ctx)          after the loop: a JSON-able dict, the run's summary
    targets(metrics)      pass/fail lines against the experiment's targets, for the report
    plot(ctx, out_dir)    PNG files for the report

Ground truth reaches an experiment through `observe` only, after the tick's command went out: it grades a
run (metrics), it never steers one. Pushes (`disturbances()`) are the simulator's doing: the runner applies
them after the command, and refuses to start them on a backend that is not a Simulator.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from quadcal.backends.base import Backend, Simulator
from quadcal.experiments.disturbances import Disturbances
from quadcal.experiments.trace import Trace
from quadcal.robot import Command, GroundTruth, SceneSpec, StartPose
from quadcal.errors import InputError
from quadcal.model import standing
from quadcal.profile import Profile, ProfileFile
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
    recorder_hook: Callable[[str, float, dict[str, Any], dict[str, Any] | None], None] | None = None
    joint_hold: Command | None = None  # set by lock_joints; the runner applies it
    beside_loop_s: float = 0.0  # this step's compute that runs beside the control loop (`ran_beside_loop`)
    # The clock a step's compute time is read on (s): wall clock on a robot, where the loop's deadline is real; on a
    # simulator the thread's CPU time, since the host shares its cores with work a robot's control computer (the
    # loop at real-time priority) does not run, and the wall clock would charge the step for being preempted.
    compute_clock: Callable[[], float] = time.perf_counter
    safety_stop: str | None = None  # why the safety layer stopped the run (set by the runner before metrics)
    _trace_schemas: dict[str, dict[str, Any]] = field(default_factory=dict)  # per trace topic, built once

    def lock_joints(self, q_joint_rad: np.ndarray | None) -> None:
        """Hold the legs at q (None releases them): the runner gives every command that leaves the legs free
        (no gain, no torque) the profile's lock-gain hold at q, through the one safety layer; a simulator
        also holds them rigidly."""
        gains = self.profile.gains
        self.joint_hold = None if q_joint_rad is None else Command.joint_pd(
            q_joint_rad, gains.lock_kp_nm_per_rad, gains.lock_kd_nm_s_per_rad, self.backend.n_wheels)
        if isinstance(self.backend, Simulator):
            self.backend.lock_joints(q_joint_rad)

    @property
    def profile(self):
        return self.profile_file.profile

    def ran_beside_loop(self, seconds: float) -> None:
        """Part of this step stands for work a robot does on another thread beside the control loop (a planner
        whose result arrives late), `seconds` on `compute_clock`: the runner does not charge it to the step's
        compute time."""
        self.beside_loop_s += seconds

    def take_beside_loop_s(self) -> float:
        """This step's time beside the loop, reset for the next step (the runner's)."""
        seconds, self.beside_loop_s = self.beside_loop_s, 0.0
        return seconds

    def event(self, t_s: float, message: str) -> None:
        """Note something that happened (recorded on /events by the runner)."""
        self.events.append((t_s, message))

    def record(self, topic: str, t_s: float, msg: dict[str, Any]) -> None:
        """Log an experiment-specific message (e.g. /mpc) on its own topic."""
        if self.recorder_hook is not None:
            self.recorder_hook(topic, t_s, msg, None)

    def record_trace(self, topic: str, t_s: float, trace: Trace) -> None:
        """Log a trace's newest row on `topic` (a name holding /trace/, which the log keeps at float64), the topic
        declared with the trace's schema."""
        if self.recorder_hook is not None:
            schema = self._trace_schemas.get(topic)
            if schema is None:
                schema = self._trace_schemas[topic] = trace.json_schema(f"quadcal{topic.replace('/', '.')}")
            self.recorder_hook(topic, t_s, trace.row(), schema)


@dataclass(frozen=True)
class RecomputedMetrics:
    """Metrics computed again from a log (`Experiment.metrics_from_log`), and the summary's metrics that cannot be,
    each with the reason."""

    metrics: dict[str, Any]
    not_recomputed: dict[str, str] = field(default_factory=dict)

    @classmethod
    def without(cls, metrics: dict[str, Any], not_recomputed: dict[str, str]) -> RecomputedMetrics:
        """`metrics` less the keys of `not_recomputed` (the experiment computes those too, but not from a trace)."""
        return cls({k: v for k, v in metrics.items() if k not in not_recomputed}, not_recomputed)


def logged_truth(log_path: Path) -> bool:
    """Whether a log holds ground truth (/truth): its run was on a Simulator."""
    from quadcal.experiments.runner import TRUTH_TOPIC
    from quadcal.record.reader import read_log

    return TRUTH_TOPIC in {channel.topic for channel in read_log(log_path).channels.values()}


def logged_sim(log_path: Path) -> str | None:
    """The realism setting of a log's simulated plant ("realistic" or "ideal"; its `sim` metadata), None when the
    run was not on a simulator with one."""
    from quadcal.record.metadata import metadata_value
    from quadcal.record.reader import read_log

    section = read_log(log_path).metadata.get("sim", {})
    return metadata_value(section["sim"]) if "sim" in section else None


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

    def backend_options(self, backend_name: str) -> dict[str, Any]:
        """What opening the named backend takes from this experiment: MuJoCo its scene (a real robot's world,
        a beam or a box, is set up by hand)."""
        scene = self.scene()
        return {"scene": scene} if backend_name == "mujoco" and scene is not None else {}

    def disturbances(self) -> Disturbances | None:
        """The pushes the simulator applies during the run (None: none)."""
        return None

    def setup(self, ctx: RunContext) -> None:
        pass

    def step(self, ctx: RunContext, state: Any) -> Any:
        raise NotImplementedError

    def observe(self, ctx: RunContext, state: Any, cmd: Any, truth: GroundTruth | None) -> None:
        pass

    def done(self, ctx: RunContext, state: Any) -> bool:
        return False

    def metrics(self, ctx: RunContext) -> dict[str, Any]:
        return {}

    @classmethod
    def metrics_from_log(cls, log_path: Path, params: Any, profile: Profile) -> RecomputedMetrics | None:
        """The metrics of a finished run computed again from its log (its trace topics), with the run's `params`
        and `profile`; None where the experiment does not rebuild its trace from a log."""
        return None

    def targets(self, metrics: dict[str, Any]) -> list[Target]:
        return []

    def plot(self, ctx: RunContext, out_dir: Path) -> list[Path]:
        return []
