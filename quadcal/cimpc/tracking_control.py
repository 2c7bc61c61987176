"""The CI-MPC force-tracking controller as a Controller (quadcal.control.controller): eq. 3.32
(quadcal.cimpc.force_tracking) on the centroidal observer's view of the tick, toward the newest policy
targets (`set_targets`), the wheels held still relative to the body.

The policy reads the same view to plan, so the experiment calls `observe(state)` first in a tick; `compute`
then uses that view (and observes itself if the tick's state was not observed yet). The observer is reset by
its owner, which knows where the base starts.
"""

from __future__ import annotations

from dataclasses import dataclass

from quadcal.cimpc.force_tracking import FootTargets, ForceTrackingGains, tracking_torques
from quadcal.cimpc.observer import CentroidalObserver, CentroidalView
from quadcal.control.wheel_hold import wheel_hold_torque_nm
from quadcal.robot import Command, SensorState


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
        self._view: CentroidalView | None = None
        self._view_state: SensorState | None = None

    def reset(self, state: SensorState) -> None:
        """Forget the targets and the view: the next policy tick sets new ones."""
        self._targets, self._view, self._view_state = None, None, None

    def observe(self, state: SensorState) -> CentroidalView:
        """The observer's view of this tick (one observer update per tick)."""
        if self._view is None or self._view_state is not state:
            self._view, self._view_state = self.observer.update(state), state
        return self._view

    def set_targets(self, targets: FootTargets) -> None:
        """The policy tick's feet and forces, held until the next tick."""
        self._targets = targets

    def compute(self, state: SensorState, t_s: float) -> tuple[Command, ForceTrackingInfo]:
        if self._targets is None:
            raise RuntimeError("ForceTrackingController: set_targets comes before compute")
        view = self.observe(state)
        est = view.estimate
        cmd = Command.zero(self.n_wheels)
        cmd.tau_joint_nm = tracking_torques(self._targets, self.gains, t_s, est.leg_jacobians_base,
                                            est.rot_base_to_world, est.feet_world_m, view.feet_vel_world_m_s,
                                            view.leg_bias_nm)
        cmd.tau_wheel_nm = wheel_hold_torque_nm(state.wheel_speed_rad_s)
        return cmd, ForceTrackingInfo(view, self._targets)
