"""The CI-MPC force-tracking controller as a Controller (quadcal.control.controller): eq. 3.32
(quadcal.cimpc.force_tracking) on the centroidal observer's view of the tick, toward the newest policy
targets (`set_targets`), the wheels held still relative to the body.

The policy reads the same view to plan, so the experiment calls `observe(state)` first in a tick; `compute`
then uses that view (and observes itself if the tick's state was not observed yet). The observer is reset by
its owner, which knows where the base starts.

A plan may arrive late, as on a robot where the policy solves beside the 1 kHz loop: `set_targets(targets,
arrives_at_s)` queues it until that time, and until then every tick tracks the targets in force (the previous
plan, held at its step's end once that has passed). Plans take effect in the order they were set.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

from quadcal.cimpc.force_tracking import FootTargets, ForceTrackingGains, tracking_torques
from quadcal.cimpc.observer import CentroidalObserver, CentroidalView
from quadcal.control.wheel_hold import wheel_hold_torque_nm
from quadcal.robot import Command, SensorState


@dataclass(frozen=True)
class PlanLatency:
    """How late a plan reaches the tracking controller after its solve starts, by the simulated plant's
    compute-time mode (`simulation.timing.compute`): `measured` the solve's measured time, `fixed_ms` the fixed
    time, `none` (and an ideal plant, which waits for the controller) no time at all."""

    mode: str = "none"
    fixed_s: float = 0.0

    @classmethod
    def of_plant(cls, sim_summary: dict[str, Any] | None) -> "PlanLatency":
        """From a TimedPlant's `sim_summary()` (None: not a timed plant)."""
        if sim_summary is None or sim_summary.get("sim") != "realistic":
            return cls()
        timing = sim_summary["timing"]
        return cls(timing["compute"], 1e-3 * float(timing["compute_fixed_ms"]))

    def delay_s(self, solve_s: float) -> float:
        return {"measured": solve_s, "fixed_ms": self.fixed_s}.get(self.mode, 0.0)


@dataclass(frozen=True)
class ForceTrackingInfo:
    """The view the torques were computed from and the targets they tracked."""

    view: CentroidalView
    targets: FootTargets


class ForceTrackingController:
    def __init__(self, observer: CentroidalObserver, gains: ForceTrackingGains, n_wheels: int):
        self.observer = observer
        self.gains = gains
        self.n_wheels = n_wheels
        self._targets: FootTargets | None = None
        self._in_flight: deque[tuple[float, FootTargets]] = deque()  # (arrival time, plan), in sending order
        self._view: CentroidalView | None = None
        self._view_state: SensorState | None = None

    def reset(self, state: SensorState) -> None:
        """Forget the targets (those in flight too) and the view: the next policy tick sets new ones."""
        self._targets, self._view, self._view_state = None, None, None
        self._in_flight.clear()

    def observe(self, state: SensorState) -> CentroidalView:
        """The observer's view of this tick (one observer update per tick), its odometry gated by the feet the
        plan in force at the state's time loads."""
        if self._view is None or self._view_state is not state:
            targets = self.targets_at(state.t_s)
            self._view = self.observer.update(state, None if targets is None else targets.loaded)
            self._view_state = state
        return self._view

    def set_targets(self, targets: FootTargets, arrives_at_s: float | None = None) -> None:
        """A policy tick's feet and forces, in force from arrives_at_s (None: now) until the next plan arrives.
        A plan never takes effect before one set earlier."""
        if arrives_at_s is None and not self._in_flight:
            self._targets = targets
            return
        due_s = -math.inf if arrives_at_s is None else arrives_at_s
        if self._in_flight:
            due_s = max(due_s, self._in_flight[-1][0])
        self._in_flight.append((due_s, targets))

    def targets_at(self, t_s: float) -> FootTargets | None:
        """The plan in force at t_s: the newest one arrived by then (the queue drops the ones it passes)."""
        while self._in_flight and self._in_flight[0][0] <= t_s:
            self._targets = self._in_flight.popleft()[1]
        return self._targets

    def compute(self, state: SensorState, t_s: float) -> tuple[Command, ForceTrackingInfo]:
        targets = self.targets_at(t_s)
        if targets is None:
            raise RuntimeError("ForceTrackingController: set_targets comes before compute, arriving by then")
        view = self.observe(state)
        est = view.estimate
        cmd = Command.zero(self.n_wheels)
        cmd.tau_joint_nm = tracking_torques(targets, self.gains, t_s, est.leg_jacobians_base,
                                            est.rot_base_to_world, est.feet_world_m, view.feet_vel_world_m_s,
                                            view.leg_gravity_nm)
        cmd.tau_wheel_nm = wheel_hold_torque_nm(state.wheel_speed_rad_s)
        return cmd, ForceTrackingInfo(view, targets)
