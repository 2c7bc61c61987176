"""CI-MPC policy: tracking from a perturbed start, closed loop on the trot, time-budget fallback."""

import numpy as np

from quadcal.cimpc.dynamics import simulate
from quadcal.cimpc.policy import CIMPCPolicy, PolicyOptions
from quadcal.cimpc.reference import Reference

GENEROUS_BUDGET_S = 10.0
WEIGHTS = np.concatenate([[30.0, 30.0, 100.0], [30.0, 30.0, 30.0], np.full(12, 100.0)])


def _perturbed_start(ref: Reference, dx_m: float, dpitch_rad: float) -> tuple[np.ndarray, np.ndarray]:
    q0, q1 = ref.q[0].copy(), ref.q[1].copy()
    q1[0] += dx_m  # also a forward velocity of dx / h
    q1[4] += dpitch_rad
    return q0, q1


def _tracking_cost(ref: Reference, q: np.ndarray) -> float:
    """Σ_t ‖W (q_t − q̄_t)‖² over a rollout starting at knot 0."""
    knots = np.arange(q.shape[0]) % ref.n_knots
    wraps = np.arange(q.shape[0]) // ref.n_knots
    err = q - (ref.q[knots] + np.outer(wraps, ref.shift()))
    return float(np.sum((WEIGHTS * err) ** 2))


def test_policy_reduces_tracking_cost_from_perturbed_start(trot: Reference) -> None:
    dyn = trot.dynamics()
    q0, q1 = _perturbed_start(trot, 0.005, 0.02)
    policy = CIMPCPolicy(trot, PolicyOptions(horizon=2, time_budget_s=GENEROUS_BUDGET_S))
    closed = simulate(dyn, policy, q0, q1, 16)
    open_loop = simulate(dyn, lambda qa, qb, t: trot.u[t % trot.n_knots], q0, q1, 16)
    assert _tracking_cost(trot, closed.q) < 0.2 * _tracking_cost(trot, open_loop.q)
    assert policy.fallbacks == 0


def test_closed_loop_trot_tracks_three_cycles_without_sinking(trot: Reference) -> None:
    dyn = trot.dynamics()
    q0, q1 = _perturbed_start(trot, 0.003, 0.01)
    policy = CIMPCPolicy(trot, PolicyOptions(horizon=2, time_budget_s=GENEROUS_BUDGET_S))
    steps = 3 * trot.n_knots
    rollout = simulate(dyn, policy, q0, q1, steps)
    phi = np.array([dyn.residual.signed_distances(q) for q in rollout.q])
    assert phi.min() >= -1e-4
    last_cycle = rollout.q[-trot.n_knots:]
    knots = np.arange(steps + 2 - trot.n_knots, steps + 2) % trot.n_knots
    err = last_cycle - trot.q[knots]
    assert np.abs(err[:, :3]).max() < 0.03
    assert np.abs(err[:, 3:6]).max() < 0.05
    swing_height = last_cycle[:, 8::3].max()
    assert swing_height > 0.05  # still trotting, not standing


def test_budget_overrun_falls_back_to_previous_plan(trot: Reference) -> None:
    policy = CIMPCPolicy(trot, PolicyOptions(horizon=2, time_budget_s=0.0))
    first = policy.solve(trot.q[0], trot.q[1], 0)
    assert first.status == "fallback"
    np.testing.assert_allclose(first.u, trot.u[0])  # no previous plan: the reference
    second = policy.solve(trot.q[1], first.plan_q[2], 1)
    assert second.status == "fallback"
    np.testing.assert_allclose(second.u, first.plan_u[1])
    assert policy.fallbacks == 2 and policy.overruns == 2


def test_periodic_window_wraps_with_stride(trot: Reference) -> None:
    policy = CIMPCPolicy(trot, PolicyOptions(horizon=3))
    base, offsets = policy.knot_window(15, 3)
    np.testing.assert_array_equal(base, [15, 0, 1])
    np.testing.assert_allclose(offsets[1], trot.shift())
    np.testing.assert_allclose(offsets[0], 0.0)


def test_closed_loop_box_climb_keeps_feet_out_of_the_box(box_climb: Reference) -> None:
    ref = box_climb
    dyn = ref.dynamics()
    q0, q1 = _perturbed_start(ref, 0.003, 0.0)
    policy = CIMPCPolicy(ref, PolicyOptions(horizon=2, time_budget_s=GENEROUS_BUDGET_S))
    rollout = simulate(dyn, policy, q0, q1, ref.n_knots + 4)
    phi = np.array([dyn.residual.signed_distances(q) for q in rollout.q])
    assert phi.min() >= -1e-4
    final_err = rollout.q[-1] - ref.q[-1]
    assert np.abs(final_err[:3]).max() < 0.01
    assert rollout.q[-1, 8] > 0.19 and rollout.q[-1, 11] > 0.19
