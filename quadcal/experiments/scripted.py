"""Experiments whose procedure is one script of robot motions (calibrate-com, excite-inertia).

The script is a generator: each `yield` hands one control tick's Command to the runner, and the tick's
SensorState is in `self.state` when the script resumes. The robot stands under a StanceController
(quadcal.calibration.stance_control) that the subclass builds in `setup`; it is reset on the first tick,
before the script starts. When the script returns, `finish` is called, the run is done and the last pose is held.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from quadcal.calibration.stance_control import StanceController
from quadcal.experiments.base import Experiment, RunContext
from quadcal.robot import Command, SensorState


class ScriptedExperiment(Experiment):
    """Subclasses set `self.control` and `self.q_des` (12) in `setup` and write `procedure`."""

    control: StanceController
    q_des: np.ndarray   # the joint angles the script holds between moves
    state: SensorState  # the present tick's measurement, for the script

    def __init__(self) -> None:
        self.finished = False
        self._script: Iterator[Command] | None = None

    def procedure(self, ctx: RunContext) -> Iterator[Command]:
        """The script: one Command per control tick."""
        raise NotImplementedError

    # --- the runner's hooks ------------------------------------------------------------------------
    def step(self, ctx: RunContext, state: SensorState) -> Command:
        self.state = state
        if self._script is None:
            self.control.reset(state)
            self._script = self.procedure(ctx)
        try:
            return next(self._script)
        except StopIteration:
            self.finished = True
            self.finish(ctx)
            return self.pd(self.q_des)

    def done(self, ctx: RunContext, state: SensorState) -> bool:
        return self.finished

    def finish(self, ctx: RunContext) -> None:
        """Called once, on the tick the script returns (e.g. to log that it finished)."""

    # --- motion primitives -------------------------------------------------------------------------
    def pd(self, q_des: np.ndarray, dq_des: np.ndarray | None = None) -> Command:
        """This tick's command holding q_des (moving at dq_des), the weight fed forward."""
        self.control.set_target(q_des, dq_des)
        return self.control.compute(self.state, self.state.t_s)[0]

    def hold(self, duration_s: float) -> Iterator[Command]:
        """Hold q_des for duration_s."""
        t_end = self.state.t_s + duration_s
        while self.state.t_s < t_end:
            yield self.pd(self.q_des)
