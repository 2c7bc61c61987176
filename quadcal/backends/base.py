"""What a backend can do, as protocols checked with isinstance. The data that crosses them lives in quadcal.robot.

    Backend     every robot, simulated or real: read_state, write_command, advance, close; a context manager
    Simulator   a simulated world besides: ground truth, external wrenches, a rigid joint lock
    RobotLink   a link to real hardware: its health counters (for /link and the safety layer's watchdog)
    TimedPlant  a simulated robot that charges the controller's compute time to its commands (--sim realistic)

Code that needs a capability asks `isinstance(backend, Simulator)` (or RobotLink), never a backend's name.
"""

from __future__ import annotations

from types import TracebackType
from typing import Any, Protocol, TypeVar, runtime_checkable

import numpy as np

from quadcal.robot import Command, GroundTruth, SensorState


StateT = TypeVar("StateT", covariant=True)
CommandT = TypeVar("CommandT", contravariant=True)


@runtime_checkable
class Backend(Protocol[StateT, CommandT]):
    """A plant to drive: read state, write command, advance one control period, close (twice is harmless).

    `advance()` returns when the next control tick is due (simulation: after control_dt of physics;
    hardware: at the next tick deadline). A robot's backend reads SensorState and takes Command
    (`RobotBackend`); the centroidal model reads its configuration pair and takes leg forces.
    """

    name: str
    control_dt_s: float
    n_wheels: int

    def read_state(self) -> StateT: ...

    def write_command(self, cmd: CommandT) -> None: ...

    def advance(self) -> None: ...

    def close(self) -> None: ...

    def __enter__(self) -> Any: ...

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None: ...


RobotBackend = Backend[SensorState, Command]


@runtime_checkable
class Simulator(Protocol):
    """A simulated world: what a real robot cannot offer."""

    def truth(self) -> GroundTruth:
        """The world's state now (pose, velocities, contacts), for recording and metrics only."""
        ...

    def apply_wrench(self, body: str, force_world_n: np.ndarray, torque_world_nm: np.ndarray,
                     point_in_body_m: np.ndarray | None = None) -> None:
        """Apply an external wrench to a body until the next call (zeros remove it)."""
        ...

    def lock_joints(self, q_joint_rad: np.ndarray | None) -> None:
        """Hold the joints rigidly at q (None releases them)."""
        ...


@runtime_checkable
class RobotLink(Protocol):
    """A link to real hardware."""

    def link_status(self) -> dict[str, float | int | str]:
        """Packet counters and ages (the safety layer's watchdog reads state_age_ms, crc_error_streak, …)."""
        ...


@runtime_checkable
class TimedPlant(Protocol):
    """A simulated robot with a realism setting (`--sim realistic|ideal`), whose commands may carry the time the
    controller took to compute them."""

    def charge_compute(self, compute_s: float) -> float | None:
        """Charge the next `write_command` with the step's measured compute time: returns the delay it will carry
        (by the profile's timing mode), or None when this plant waits for the controller (ideal)."""
        ...

    def sim_summary(self) -> dict[str, Any]:
        """The realism setting and, when realistic, the run's drawn values and timing (for the log and summary)."""
        ...


@runtime_checkable
class MujocoWorld(Protocol):
    """A simulator whose world is a MuJoCo model: the log's 3D view draws its scene geoms, --view its data."""

    model: Any  # mujoco.MjModel (kept untyped so this module does not import MuJoCo)
    data: Any  # its mujoco.MjData, the simulation's state


class ClosingContext:
    """`with backend:` closes it on the way out (mixin for backends)."""

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Any:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


