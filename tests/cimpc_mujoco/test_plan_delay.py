"""A late plan: the force-tracking controller tracks the plan in force until the next one arrives, and how late
a plan arrives follows the plant's compute-time mode."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from quadcal.cimpc.force_tracking import FootTargets, ForceTrackingGains
from quadcal.cimpc.tracking_control import ForceTrackingController, PlanLatency
from quadcal.robot import SensorState

KP_N_PER_M = 100.0


def _state(t_s: float) -> SensorState:
    z3 = np.zeros(12)
    return SensorState(t_s=t_s, q_joint_rad=z3, dq_joint_rad_s=z3, tau_joint_nm=z3,
                       imu_quat_wxyz=np.array([1.0, 0.0, 0.0, 0.0]), imu_gyro_rad_s=np.zeros(3),
                       imu_acc_m_s2=np.zeros(3), wheel_speed_rad_s=np.zeros(0), foot_force_raw=np.zeros(4))


def _controller() -> ForceTrackingController:
    """Identity Jacobians and rotation, feet at the origin, no bias: τ = K_p p^d per axis."""
    est = SimpleNamespace(leg_jacobians_base=np.tile(np.eye(3), (4, 1, 1)), rot_base_to_world=np.eye(3),
                          feet_world_m=np.zeros((4, 3)))
    view = SimpleNamespace(estimate=est, feet_vel_world_m_s=np.zeros((4, 3)), leg_gravity_nm=np.zeros(12))
    observer = SimpleNamespace(update=lambda state, planned_loaded=None: view)
    return ForceTrackingController(observer, ForceTrackingGains(np.full(3, KP_N_PER_M), np.zeros(3)), 0)


def _plan(t_s: float, position_m: float) -> FootTargets:
    """A plan holding every foot at `position_m` on every axis (no motion, no force)."""
    return FootTargets(t_s, 0.05, np.full((4, 3), position_m), np.zeros((4, 3)), np.zeros((4, 3)))


def test_a_late_plan_takes_over_only_when_it_arrives() -> None:
    ctrl = _controller()
    ctrl.set_targets(_plan(0.0, 0.01))  # in force at once
    ctrl.set_targets(_plan(0.05, 0.02), arrives_at_s=0.053)  # solved from the state at 0.05, 3 ms late
    torques = {t: ctrl.compute(_state(t), t)[0].tau_joint_nm[0] for t in (0.05, 0.052, 0.053, 0.06)}
    assert torques == pytest.approx({0.05: 1.0, 0.052: 1.0, 0.053: 2.0, 0.06: 2.0})  # 100 N/m × 1 cm, × 2 cm


def test_plans_take_effect_in_the_order_they_were_set() -> None:
    ctrl = _controller()
    ctrl.set_targets(_plan(0.0, 0.01))
    ctrl.set_targets(_plan(0.05, 0.02), arrives_at_s=0.09)  # a slow solve …
    ctrl.set_targets(_plan(0.06, 0.03), arrives_at_s=0.062)  # … is not overtaken by a quick later one
    assert ctrl.compute(_state(0.07), 0.07)[0].tau_joint_nm[0] == pytest.approx(1.0)
    assert ctrl.compute(_state(0.09), 0.09)[0].tau_joint_nm[0] == pytest.approx(3.0)  # both arrived: the newest


def test_a_first_plan_still_in_flight_is_refused() -> None:
    ctrl = _controller()
    ctrl.set_targets(_plan(0.0, 0.01), arrives_at_s=0.004)
    with pytest.raises(RuntimeError):
        ctrl.compute(_state(0.001), 0.001)


@pytest.mark.parametrize("summary, solve_s, delay_s", [
    (None, 0.003, 0.0),  # not a timed plant
    ({"sim": "ideal"}, 0.003, 0.0),  # the world waits for the controller
    ({"sim": "realistic", "timing": {"compute": "measured", "compute_fixed_ms": 0.0}}, 0.003, 0.003),
    ({"sim": "realistic", "timing": {"compute": "fixed_ms", "compute_fixed_ms": 2.5}}, 0.003, 0.0025),
    ({"sim": "realistic", "timing": {"compute": "none", "compute_fixed_ms": 2.5}}, 0.003, 0.0),
])
def test_plan_latency_follows_the_plants_compute_mode(summary, solve_s: float, delay_s: float) -> None:
    assert PlanLatency.of_plant(summary).delay_s(solve_s) == pytest.approx(delay_s)
