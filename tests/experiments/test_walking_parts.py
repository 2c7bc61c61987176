"""The walking experiments' shared parts: push schedules and frames, fall detection, the timeline, typed traces."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from quadcal.errors import InputError
from quadcal.experiments.disturbances import Disturbances, Push
from quadcal.experiments.falls import FallDetector
from quadcal.experiments.timeline import Timeline
from quadcal.experiments.trace import Trace
from quadcal.profile import FallThresholds
from quadcal.robot import GroundTruth

DT_S = 0.001


class _Sim:
    """Records every wrench applied, with the run time it was applied at."""

    def __init__(self) -> None:
        self.t_s = 0.0
        self.wrenches: list[tuple[float, np.ndarray, np.ndarray | None]] = []

    def apply_wrench(self, body, force_world_n, torque_world_nm, point_in_body_m=None):
        assert body == "trunk" and not np.any(torque_world_nm)
        self.wrenches.append((self.t_s, np.asarray(force_world_n, dtype=float), point_in_body_m))


def _truth(yaw_rad: float = 0.0) -> GroundTruth:
    q = np.array([np.cos(yaw_rad / 2), 0.0, 0.0, np.sin(yaw_rad / 2)])
    return GroundTruth(t_s=0.0, base_pos_world_m=np.zeros(3), base_quat_wxyz=q, base_lin_vel_world_m_s=np.zeros(3),
                       base_ang_vel_base_rad_s=np.zeros(3), com_world_m=np.zeros(3),
                       foot_contact=np.zeros(4, dtype=bool), non_foot_contact=False,
                       foot_pos_world_m=np.zeros((4, 3)))


def _run(disturbances: Disturbances, duration_s: float, yaw_rad: float = 0.0) -> tuple[_Sim, list[str]]:
    sim, events = _Sim(), []
    for k in range(int(round(duration_s / DT_S))):
        sim.t_s = k * DT_S
        message = disturbances.update(sim, sim.t_s, _truth(yaw_rad))
        if message is not None:
            events.append(message)
    return sim, events


def test_one_push_in_the_trunk_frame_is_turned_into_the_world_at_its_start():
    """Body +y under a 90° yaw is world −x; on at the first tick ≥ 0.2 s, off at the first tick ≥ 0.25 s."""
    push = Push(force_n=10.0, axis="y", frame="body", point_m=(0.1, 0.0, 0.0), duration_s=0.05, at_s=0.2)
    sim, events = _run(Disturbances(push, seed=0), 0.5, yaw_rad=np.pi / 2)
    (t_on, f_on, point), (t_off, f_off, _) = sim.wrenches
    assert (round(t_on / DT_S), round(t_off / DT_S)) == (200, 250)
    np.testing.assert_allclose(f_on, [-10.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(f_off, 0.0)
    np.testing.assert_array_equal(point, [0.1, 0.0, 0.0])
    assert events == ["push +10 N along body y for 0.05 s at (0.1, 0, 0) m"]


def test_a_world_frame_push_ignores_the_trunk_pose():
    push = Push(force_n=-20.0, axis="z", frame="world", duration_s=0.1, at_s=0.0)
    sim, _ = _run(Disturbances(push, seed=0), 0.2, yaw_rad=1.0)
    np.testing.assert_array_equal(sim.wrenches[0][1], [0.0, 0.0, -20.0])
    assert sim.wrenches[0][2] is None  # at the trunk's origin


def _pushes(sim: _Sim) -> list[tuple[float, float, float]]:
    """(start, end, signed force along world y) of each push."""
    on = [(t, f) for t, f, _ in sim.wrenches if f.any()]
    off = [t for t, f, _ in sim.wrenches if not f.any()]
    return [(t0, t1, float(f[1])) for (t0, f), t1 in zip(on, off)]


def test_random_pushes_keep_their_gaps_length_and_seed():
    push = Push(force_n=15.0, duration_s=0.1, every_s=(1.0, 2.0))
    sim, _ = _run(Disturbances(push, seed=3, random_from_s=2.0), 30.0)
    pushes = _pushes(sim)
    assert len(pushes) >= 10  # 28 s at one push per 1.1–2.1 s
    assert 3.0 - DT_S <= pushes[0][0] <= 4.0 + DT_S
    for start, end, _ in pushes:
        assert end - start == pytest.approx(0.1, abs=DT_S + 1e-9)
    for (_, end, _), (start, _, _) in zip(pushes, pushes[1:]):
        assert 1.0 - DT_S <= start - end <= 2.0 + DT_S
    assert {np.sign(f) for _, _, f in pushes} == {-1.0, 1.0} and {abs(f) for _, _, f in pushes} == {15.0}
    again, _ = _run(Disturbances(push, seed=3, random_from_s=2.0), 30.0)
    other, _ = _run(Disturbances(push, seed=4, random_from_s=2.0), 30.0)
    assert _pushes(again) == pushes and _pushes(other) != pushes


@pytest.mark.parametrize("kwargs, needle", [
    ({"at_s": 1.0, "every_s": (1.0, 2.0)}, "--push-at-s and --push-every-s: expected one schedule, got both"),
    ({"every_s": (2.0, 1.0)}, "--push-every-s: expected MIN ≤ MAX, got 2 1"),
    ({"axis": "w"}, "--push-axis: expected one of x, y, z, got 'w'"),
    ({"frame": "base"}, "--push-frame: expected one of body, world, got 'base'"),
    ({"duration_s": 0.0}, "--push-duration-s: expected a number in (0, 1] s, got 0"),
    ({"force_n": float("nan")}, "--push-n: expected a number in [-5000, 5000] N, got nan"),
])
def test_bad_pushes_are_input_errors_naming_the_option(kwargs, needle):
    with pytest.raises(InputError) as exc:
        Push(**kwargs)
    assert needle in str(exc.value)


def test_a_push_must_end_within_the_run():
    Push(force_n=1.0, duration_s=0.1, at_s=2.9).check_within(3.0)
    with pytest.raises(InputError, match="within the 3 s run, 0 to 2.9 s, got 2.95"):
        Push(force_n=1.0, duration_s=0.1, at_s=2.95).check_within(3.0)
    Push(force_n=0.0, duration_s=0.1, at_s=2.95).check_within(3.0)  # no force: no push to place


def test_fall_detector_takes_the_first_sample_past_a_threshold():
    falls = FallDetector(FallThresholds(height_min_m=0.12, attitude_max_rad=1.0))
    assert falls.update(0.0, 0.30, 0.99, -0.99) is None and not falls.fell
    assert falls.update(0.1, 0.30, 0.0, -1.01) == "height 0.300 m, roll 0.00, pitch -1.01 rad"
    assert falls.update(0.2, 0.05, 0.0, 0.0) is None and falls.fell_at_s == 0.1  # the first fall only
    low = FallDetector(FallThresholds(height_min_m=0.12, attitude_max_rad=1.0))
    assert low.update(0.5, 0.119, 0.0, 0.0) is not None and low.fell_at_s == 0.5
    touch = FallDetector(FallThresholds())
    assert touch.update(0.3, 0.3, 0.0, 0.0, non_foot_contact=True) == "a body other than a foot touched the world"


def test_timeline_ramps_the_speed_in_after_the_stand():
    timeline = Timeline(stand_s=1.0, ramp_s=0.5)
    assert [timeline.ramp(t) for t in (0.0, 1.0, 1.25, 1.5, 9.0)] == [0.0, 0.0, 0.5, 1.0, 1.0]
    assert not timeline.gait_started(0.999) and timeline.gait_started(1.0) and timeline.walk_start_s == 1.5
    t = np.array([0.5, 1.0, 1.4, 1.5])
    assert timeline.walking(t).tolist() == [False, True, True, True]
    assert timeline.ramped(t).tolist() == [False, False, False, True]


@dataclass(kw_only=True)
class _Trace(Trace):
    t_s: np.ndarray
    v_m_s: np.ndarray
    ok: np.ndarray
    DTYPES = {"ok": bool}


def test_a_trace_grows_past_its_estimate_and_views_what_was_written():
    trace = _Trace.allocate(2, {"t_s": (), "v_m_s": (3,), "ok": ()})
    for k in range(5):
        trace.append(t_s=0.1 * k, v_m_s=[k, -k, 2 * k], ok=k % 2 == 0)
    view = trace.view()
    assert view.n == 5 and view.t_s.shape == (5,) and view.v_m_s.shape == (5, 3) and view.ok.dtype == bool
    np.testing.assert_array_equal(view.v_m_s[:, 2], [0, 2, 4, 6, 8])
    assert view.ok.tolist() == [True, False, True, False, True]
    with pytest.raises(ValueError, match="shapes for"):
        _Trace.allocate(2, {"t_s": ()})
