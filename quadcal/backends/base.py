"""The Backend protocol: a robot to drive, simulated or real. The data that crosses it lives in quadcal.robot."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from quadcal.robot import Command, GroundTruth, SensorState


@runtime_checkable
class Backend(Protocol):
    """A robot to drive: read state, write command, advance one control period, close.

    `advance()` returns when the next control tick is due (simulation: after control_dt of physics;
    hardware: at the next tick deadline). `truth()` returns None where no ground truth exists.
    """

    name: str
    control_dt_s: float
    n_wheels: int

    def read_state(self) -> SensorState: ...

    def write_command(self, cmd: Command) -> None: ...

    def advance(self) -> None: ...

    def close(self) -> None: ...

    def truth(self) -> GroundTruth | None: ...

    def lock_joints(self, q_joint_rad: np.ndarray | None) -> None:
        """Hold the joints rigidly at q (None releases them)."""
        ...

    def apply_wrench(self, body: str, force_world_n: np.ndarray, torque_world_nm: np.ndarray,
                     point_in_body_m: np.ndarray | None = None) -> None:
        """Apply an external wrench to a body until the next call (zeros remove it). Simulation only."""
        ...
