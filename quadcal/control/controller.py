"""What a controller is: reset at the state it takes over from, then one Command per control tick.

    reset(state)             the controller starts from this measured state (estimators latched, clocks zeroed)
    compute(state, t_s)      SensorState at time t_s -> (Command, Info), Info a small typed record of the tick

A set-point that changes from tick to tick (a velocity command, a hold pose, a policy's foot targets) is given
through the controller's own setter before `compute`, so `compute` has one signature for every controller:
quadcal.control.locomotion (convex MPC walking), quadcal.control.attitude_bang_bang (mid-air wheel attitude),
quadcal.calibration.stance_control (joint PD with the weight fed forward), quadcal.calibration.balance (wheel
balance on two feet) and quadcal.cimpc.tracking_control (CI-MPC force tracking).
"""

from __future__ import annotations

from typing import Protocol, TypeVar, runtime_checkable

from quadcal.robot import Command, SensorState

InfoT = TypeVar("InfoT", covariant=True)


@runtime_checkable
class Controller(Protocol[InfoT]):
    def reset(self, state: SensorState) -> None:
        """Start from `state`."""
        ...

    def compute(self, state: SensorState, t_s: float) -> tuple[Command, InfoT]:
        """The command for this tick and what the controller did to make it."""
        ...
