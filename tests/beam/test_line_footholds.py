"""Footholds on a beam: the feet of one end never closer than 5 cm, over speeds and pushes (property test), and
the keep-apart rule on hand-made cases."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from quadcal.control.gait import GaitScheduler
from quadcal.control.line_support import keep_feet_apart, line_foothold_y
from quadcal.control.locomotion import HIP_OFFSET_X_M
from quadcal.control.swing import foothold_world, swing_reference
from quadcal.experiments.beam_walk import FOOT_GAP_M, FOOT_MOMENTUM_STEP_M_PER_NMS, foothold_half_width_m
from quadcal.profile import Profile

X = np.array([1.0, 0.0, 0.0])
MIN_CENTRE_DISTANCE_M = 0.05  # issue 17: a foot diameter (4 cm) plus 1 cm


def test_a_leading_swing_target_is_moved_ahead_of_its_standing_partner() -> None:
    feet = np.array([[0.20, 0.0, 0.0], [0.18, 0.0, 0.0], [-0.16, 0.0, 0.0], [-0.20, 0.0, 0.0]])
    stance = np.array([False, True, True, False])  # FR and RL swing
    targets = np.array([[0.21, 0.004, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [-0.19, -0.003, 0.0]])
    out = keep_feet_apart(targets, feet, stance, X, 0.06)
    np.testing.assert_allclose(out[0], [0.24, 0.004, 0.0])  # FR: 0.18 + 0.06, y untouched
    np.testing.assert_allclose(out[3], [-0.22, -0.003, 0.0])  # RL: −0.16 − 0.06
    np.testing.assert_array_equal(out[1:3], targets[1:3])  # stance rows as given


def test_both_feet_of_an_end_swinging_keep_the_gap_between_their_targets() -> None:
    targets = np.array([[0.20, 0.0, 0.0], [0.19, 0.0, 0.0], [-0.30, 0.0, 0.0], [-0.10, 0.0, 0.0]])
    out = keep_feet_apart(targets, np.zeros((4, 3)), np.zeros(4, bool), -X, 0.06)  # facing −x: right leads to −x
    assert out[0, 0] == pytest.approx(0.19 - 0.06) and out[1, 0] == pytest.approx(0.19)
    np.testing.assert_array_equal(out[2:], targets[2:])  # RR already 0.2 m ahead (toward −x) of RL


def _walk(speed_m_s: float, kicks: list[tuple[float, float, float]], rho_x_nms: float, seconds: float = 2.0,
          dt_s: float = 0.002, spread_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A kinematic narrow trot on the line y = 0: the base moves at the commanded speed plus push kicks (each a
    velocity jump (t, Δv_x, Δv_y) that decays with a 0.3 s time constant); stance feet stay put, swing feet
    follow the Bezier path from lift-off to their target, recomputed every tick as the controller does:
    eq. 2.20 from the hip (with the gait's stagger), the line band, then the keep-apart rule. Returns the feet
    (T, 4, 3) and every swing target (K, 3). spread_m replaces the gait's foot_spread_m."""
    gait = Profile(name="t").gaits["narrow-trot"]
    if spread_m is not None:
        gait = dataclasses.replace(gait, foot_spread_m=spread_m)
    sched = GaitScheduler(gait)
    stagger = (gait.foot_stagger_m * np.array([1.0, -1.0, 1.0, -1.0])
               + gait.foot_spread_m * np.array([1.0, 1.0, -1.0, -1.0]))
    hips = np.column_stack([np.array([1, 1, -1, -1]) * HIP_OFFSET_X_M + stagger, np.zeros(4), np.zeros(4)])
    half_width = foothold_half_width_m(0.06)
    base = np.zeros(3)
    feet = hips.copy()
    start, target = feet.copy(), feet.copy()
    was_stance = np.ones(4, bool)
    path, targets = [], []
    for k in range(int(seconds / dt_s)):
        t = k * dt_s
        v_des = np.array([speed_m_s, 0.0, 0.0])
        v = v_des + sum((np.array([dvx, dvy, 0.0]) * np.exp(-(t - t0) / 0.3) for t0, dvx, dvy in kicks if t >= t0),
                        np.zeros(3))
        base = base + v * dt_s
        phase = sched.at(t)
        lifting = was_stance & ~phase.stance
        start[lifting] = feet[lifting]
        raibert = foothold_world(base + hips, v, v_des, phase.stance_duration_s)
        raibert[:, 1] = line_foothold_y(raibert[:, 1], base[1] + hips[:, 1], 0.0, half_width,
                                        FOOT_MOMENTUM_STEP_M_PER_NMS, rho_x_nms)
        placed = keep_feet_apart(raibert, feet, phase.stance, X, FOOT_GAP_M)
        swing = ~phase.stance
        target[swing] = placed[swing]
        targets.extend(placed[swing])
        if swing.any():
            p, _ = swing_reference(start[swing], target[swing], gait.swing_height_m, phase.swing_progress[swing],
                                   phase.swing_duration_s)
            feet[swing] = p
        landing = ~was_stance & phase.stance
        feet[landing] = target[landing]
        was_stance = phase.stance
        path.append(feet.copy())
    return np.array(path), np.array(targets)


@settings(max_examples=40, deadline=None)
@given(speed_m_s=st.floats(0.0, 0.5),
       kicks=st.lists(st.tuples(st.floats(0.0, 1.5), st.floats(-0.4, 0.4), st.floats(-0.4, 0.4)), max_size=3),
       rho_x_nms=st.floats(-0.38, 0.38))
def test_footholds_never_closer_than_5_cm(speed_m_s: float, kicks: list[tuple[float, float, float]],
                                          rho_x_nms: float) -> None:
    """Within the speeds beam-walk takes (--speed ≤ 1 m/s) with the kicks added: at 1.25 m/s (0.5 and three
    0.25 m/s kicks at once) a swing cannot reach a target 7 cm from its partner in time (4.2 cm apart)."""
    assume(speed_m_s + sum(abs(dvx) for _, dvx, _ in kicks) <= 1.0)
    path, targets = _walk(speed_m_s, kicks, rho_x_nms)
    i, j = np.triu_indices(4, 1)
    closest = np.linalg.norm(path[:, i] - path[:, j], axis=-1).min()
    assert closest >= MIN_CENTRE_DISTANCE_M
    assert np.abs(targets[:, 1]).max() <= foothold_half_width_m(0.06) + 1e-12  # within the beam's band


def test_the_start_pose_puts_the_feet_apart_on_the_beam_top(a1_rw_profile_file) -> None:
    """The standing start on the beam: every foot centre within the top face, the closest two ≥ 5 cm apart."""
    from quadcal.experiments.beam_walk import BeamWalk, BeamWalkParams
    from quadcal.model.kinematics import RobotKinematics

    exp = BeamWalk(BeamWalkParams())
    pose = exp.start_pose(a1_rw_profile_file)
    feet = RobotKinematics(a1_rw_profile_file.profile).foot_positions_base(np.asarray(pose.q_joint_rad))
    feet_world = feet + np.asarray(pose.base_pos_world_m)
    i, j = np.triu_indices(4, 1)
    assert np.linalg.norm(feet_world[i] - feet_world[j], axis=1).min() >= MIN_CENTRE_DISTANCE_M
    assert np.abs(feet_world[:, 1]).max() < 1e-6 and (feet_world[:, 0] > 0.0).all()
    np.testing.assert_allclose(feet_world[:, 2], 0.3 + 0.02, atol=1e-6)  # resting on the 0.3 m top


def test_foot_distance_and_top_face_metrics_on_hand_made_samples() -> None:
    from quadcal.experiments.beam_walk import min_foot_distance_m, outside_top_face

    feet = np.zeros((3, 4, 3))
    feet[:, :, 0] = [0.2, 0.1, -0.1, -0.2]
    feet[1, 1] = [0.17, 0.04, 0.0]  # FL beside FR: 3 cm along, 4 cm across → 5 cm; and off a 6 cm beam's face
    feet[2, 3] = [-0.2, 0.0, 0.0]
    feet[2, 2] = [-0.2, 0.0, 0.03]  # RR 3 cm above RL
    assert min_foot_distance_m(feet) == pytest.approx(0.03)
    np.testing.assert_array_equal(outside_top_face(feet + [1.0, 0.0, 0.0], 0.06, 3.0), [False, True, False])
    np.testing.assert_array_equal(outside_top_face(feet, 0.06, 3.0), [True, True, True])  # rear feet at x < 0


def _thigh_trunk_contacts(profile_file, spread_m: float) -> int:
    """Ticks (of every 10th over 1 s at 0.2 m/s) at which MuJoCo's self-collision (the realistic contact model)
    finds a thigh touching the trunk, the legs posed by IK on the kinematic narrow trot's feet, the base 0.25 m
    above the foot centres and clear of the ground."""
    from quadcal.backends import open_backend
    from quadcal.experiments.beam_walk import BeamWalk, BeamWalkParams
    from quadcal.model.kinematics import RobotKinematics

    path, _ = _walk(0.2, [], 0.0, seconds=1.0, spread_m=spread_m)
    kin = RobotKinematics(profile_file.profile)
    start = BeamWalk(BeamWalkParams()).start_pose(profile_file)
    backend = open_backend("mujoco", profile_file, start, sim="realistic")
    m, d = backend.model, backend.data
    trunk = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    thighs = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_thigh") for leg in ("FR", "FL", "RR", "RL")}
    names = [f"{leg}_{j}_joint" for leg in ("FR", "FL", "RR", "RL") for j in ("hip", "thigh", "calf")]
    adr = [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in names]
    q = np.asarray(start.q_joint_rad, float)
    touching = 0
    try:
        for k in range(0, len(path), 10):
            base = np.array([0.2 * k * 0.002, 0.0, 0.25])
            q = kin.leg_ik(path[k] - base, q)
            d.qpos[0:3], d.qpos[3:7], d.qpos[adr] = [0.0, 0.0, 2.0], [1.0, 0.0, 0.0, 0.0], q
            mujoco.mj_forward(m, d)
            bodies = [(m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]) for c in d.contact[:d.ncon]]
            touching += any({a, b} & thighs and trunk in (a, b) for a, b in bodies)
    finally:
        backend.close()
    return touching


def test_no_thigh_rubs_the_trunk_on_the_narrow_trot(a1_rw_profile_file) -> None:
    """With the feet under the centre line a front foot at or behind its hip swings its thigh alongside the trunk
    (on the realistic robot FL then stood 15–25 mm beside the others); the gait's spread keeps every thigh clear."""
    assert _thigh_trunk_contacts(a1_rw_profile_file, 0.0) > 0
    spread_m = a1_rw_profile_file.profile.gaits["narrow-trot"].foot_spread_m
    assert _thigh_trunk_contacts(a1_rw_profile_file, spread_m) == 0
