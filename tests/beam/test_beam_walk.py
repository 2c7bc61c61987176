"""Beam walking: scene geometry, footholds on the line, eq. 2.19 momentum feedback, and a short CLI run."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from quadcal.backends import open_backend
from quadcal.cli.main import main
from quadcal.control import srb_model as srb
from quadcal.control.convex_mpc import ConvexMpc, MpcInput
from quadcal.control.locomotion import LocomotionController, VelocityCommand, mpc_config
from quadcal.control.line_support import LineSupport, line_com_reference_y, line_foothold_y
from quadcal.control.line_com_observer import LineComObserver, LineSupportState
from quadcal.model.standing import FOOT_RADIUS_M
from quadcal.experiments.beam_walk import (MOMENTUM_INTEGRAL_M_PER_NMS_S, OBSERVER_BANDWIDTH_RAD_S, BeamWalk,
                                           BeamWalkParams, foothold_half_width_m, narrow_stand_q)
from quadcal.model.kinematics import RobotKinematics
from quadcal.profile import ProfileFile

METRICS = ("completed", "distance_m", "fell", "time_s", "max_roll_error_rad", "rms_roll_error_rad",
           "foot_lateral_error_max_m", "wheel_speed_max_rpm", "wheel_torque_saturation_frac", "mpc_tick_ms",
           "com_error_estimate_mm", "min_foot_distance_m", "foot_outside_top_s")


def test_beam_scene_geometry_matches_parameters(a1_rw_profile_file: ProfileFile) -> None:
    exp = BeamWalk(BeamWalkParams(beam_width_m=0.05, beam_length_m=2.5, beam_height_m=0.4))
    backend = open_backend("mujoco", a1_rw_profile_file, exp.start_pose(a1_rw_profile_file), scene=exp.scene())
    try:
        beam = mujoco.mj_name2id(backend.model, mujoco.mjtObj.mjOBJ_GEOM, "beam")
        half = backend.model.geom_size[beam]
        centre = backend.model.geom_pos[beam]
        np.testing.assert_allclose(2 * half, [2.5, 0.05, 0.4])
        np.testing.assert_allclose(centre + half * [-1, 0, 1], [0.0, 0.0, 0.4])  # starts at x = 0, top at 0.4
    finally:
        backend.close()


def test_footholds_stay_on_the_line(a1_rw_profile_file: ProfileFile) -> None:
    """Narrow trot on the beam for 1 s without a foothold band: every swing foot's target lies on the line."""
    profile = a1_rw_profile_file.profile
    exp = BeamWalk(BeamWalkParams())
    backend = open_backend("mujoco", a1_rw_profile_file, exp.start_pose(a1_rw_profile_file), scene=exp.scene())
    ctrl = LocomotionController(dataclasses.replace(profile, mpc=profile.mpc_narrow), backend.control_dt_s,
                                use_wheels=True, mpc_every=5)
    ctrl.line = LineSupport(0.0)
    try:
        state = backend.read_state()
        ctrl.set_start_position(np.asarray(exp.start_pose(a1_rw_profile_file).base_pos_world_m))
        ctrl.reset(state)
        ctrl.set_velocity(VelocityCommand(0.2))
        ctrl.set_gait("narrow-trot", state.t_s)
        swung = np.zeros(4, dtype=bool)
        for _ in range(1000):
            cmd, info = ctrl.compute(state, state.t_s)
            swing = ~info.stance
            swung |= swing
            np.testing.assert_allclose(ctrl._foot_target[swing, 1], 0.0, atol=1e-12)
            backend.write_command(cmd)
            backend.advance()
            state = backend.read_state()
        assert swung.all()
    finally:
        backend.close()


def test_line_footholds_sit_on_the_line_at_rest_and_step_within_the_band() -> None:
    hip_y = np.array([0.004, 0.004, -0.003, -0.003])  # the body beside the line does not drag the feet with it
    np.testing.assert_allclose(line_foothold_y(hip_y, hip_y, 0.0, 0.015, 0.04, 0.0), 0.0)
    # Roll-wheel momentum −0.2 N·m·s (a push toward +y taken up by the wheel): step +8 mm, to where gravity on
    # the CoM unloads the wheel; a larger velocity step is clipped to the band.
    np.testing.assert_allclose(line_foothold_y(hip_y, hip_y, 0.0, 0.015, 0.04, -0.2), 0.008)
    np.testing.assert_allclose(line_foothold_y(hip_y + 0.05, hip_y, 0.0, 0.015, 0.04, 0.0), 0.015)
    np.testing.assert_allclose(line_foothold_y(hip_y + 0.05, hip_y, 0.1, 0.0, 0.04, -0.2), 0.1)  # no band
    assert foothold_half_width_m(0.06) == pytest.approx(0.015) and foothold_half_width_m(0.02) == 0.0


def _momentum_under_com_error(profile, k_phi_rad_per_nms: float, error_m: float, seconds: float,
                              observe: bool = False, integral_m_per_nms_s: float = 0.0) -> tuple[np.ndarray, float]:
    """ρ_x over time and the final CoM-error estimate: the MPC on four feet in a line, the plant its own SRB
    model (its lever arms fixed at the start) plus the gravity torque −m g (y + e − y_line) of a true CoM e to the
    +y side of the model's, starting at rest with the true CoM over the line (no simulator). With
    `observe`, the line CoM observer's estimate corrects the CoM the MPC is given; with integral_m_per_nms_s,
    so does −K_I ∫ρ_x dt (the second value is then that correction)."""
    narrow = dataclasses.replace(profile, mpc=dataclasses.replace(profile.mpc_narrow,
                                                                  k_phi_rad_per_nms=k_phi_rad_per_nms))
    kin = RobotKinematics(narrow)
    q = narrow_stand_q(kin, np.tile(profile.gains.stand_q_rad, 4), narrow.mpc.body_height_m, 0.0)
    cfg = mpc_config(narrow, kin, q, use_wheels=True)
    mpc, model = ConvexMpc(cfg), srb.SrbModel(cfg.mass_kg, cfg.inertia_base_kgm2, cfg.wheel_axes)
    observer = LineComObserver(cfg.mass_kg, float(cfg.inertia_base_kgm2[0, 0]), 0.0, FOOT_RADIUS_M,
                               OBSERVER_BANDWIDTH_RAD_S)
    n, dt, h = cfg.horizon, cfg.dt_s, 0.3
    feet = np.array([[0.18, 0.0, 0.0], [0.18, 0.0, 0.0], [-0.18, 0.0, 0.0], [-0.18, 0.0, 0.0]])
    ad, bd, cd = (m[0] for m in model.discrete(np.zeros(1), feet - [0.0, 0.0, h], dt))
    inertia_inv = np.linalg.inv(cfg.inertia_base_kgm2)
    x = np.zeros(cfg.nx)
    x[srb.POS] = [0.0, -error_m, h]
    rho_x = []
    integral_m = 0.0
    for _ in range(int(seconds / dt)):
        roll_momentum = float(cfg.wheel_axes[:, 0] @ x[srb.N_BASE_STATES:])
        integral_m -= integral_m_per_nms_s * roll_momentum * dt
        com = x[srb.POS] + [0.0, observer.bias_y_m + integral_m, 0.0]
        ref_com = np.tile([0.0, line_com_reference_y(0.0, h, k_phi_rad_per_nms, roll_momentum), h], (n, 1))
        res = mpc.solve(MpcInput(
            rpy_rad=x[srb.THETA], com_world_m=com, ang_vel_world_rad_s=x[srb.OMEGA],
            lin_vel_world_m_s=x[srb.VEL], wheel_momentum_nms=x[srb.N_BASE_STATES:],
            feet_rel_com_world_m=feet - com, contact_schedule=np.ones((n, 4), bool),
            ref_rpy_rad=np.zeros((n, 3)), ref_com_world_m=ref_com, ref_ang_vel_world=np.zeros((n, 3)),
            ref_lin_vel_world=np.zeros((n, 3))))
        if observe:
            observer.update(LineSupportState(
                model_com_world_m=x[srb.POS], com_vel_world_m_s=x[srb.VEL], ang_vel_world_rad_s=x[srb.OMEGA],
                roll_momentum_nms=roll_momentum, stance_feet_world_m=feet + [0.0, 0.0, FOOT_RADIUS_M],
                stance_fz_n=res.forces_world_n[:, 2]), dt)
        u = np.r_[res.forces_world_n.ravel(), res.wheel_torque_nm]
        x = ad @ x + bd @ u + cd
        x[6] += dt * inertia_inv[0, 0] * (-cfg.mass_kg * 9.81 * (x[4] + error_m))
        rho_x.append(float(cfg.wheel_axes[:, 0] @ x[srb.N_BASE_STATES:]))
    return np.array(rho_x), observer.bias_y_m + integral_m


def test_eq_2_19_feedback_stops_the_roll_wheel_drain(a1_rw_profile_file: ProfileFile) -> None:
    """Under a constant 2 mm CoM error the roll wheel saturates without eq. 2.19 (K_φ = 0); with the profile's
    K_φ the CoM reference moves until gravity balances, and the momentum stops short of its limit and turns
    back toward zero."""
    profile = a1_rw_profile_file.profile
    rho_max = profile.wheels[0].momentum_max_nms
    without, _ = _momentum_under_com_error(profile, 0.0, 0.002, 4.0)
    with_feedback, _ = _momentum_under_com_error(profile, profile.mpc_narrow.k_phi_rad_per_nms, 0.002, 4.0)
    assert np.abs(without).max() > 0.95 * rho_max
    assert np.abs(with_feedback).max() < 0.85 * rho_max
    last_second = with_feedback[-40:]
    assert last_second.max() - last_second.min() < 0.05 * rho_max  # no longer ramping
    assert abs(with_feedback[-1]) < np.abs(with_feedback).max()  # driven back from its peak


def test_com_observer_empties_the_roll_wheel_under_a_10_mm_error(a1_rw_profile_file: ProfileFile) -> None:
    """10 mm is about what eq. 2.19 alone can hold with the whole momentum (K_φ ρ_max h ≈ 11 mm): the wheel sits
    at its limit. With the observer's estimate in the MPC's model it stays below the limit and returns to
    near zero, and the estimate is the true error."""
    profile = a1_rw_profile_file.profile
    rho_max = profile.wheels[0].momentum_max_nms
    k_phi = profile.mpc_narrow.k_phi_rad_per_nms
    alone, _ = _momentum_under_com_error(profile, k_phi, 0.01, 3.0)
    observed, bias_m = _momentum_under_com_error(profile, k_phi, 0.01, 3.0, observe=True)
    steps_per_s = round(1.0 / profile.mpc_narrow.dt_s)
    assert (np.abs(alone) > 0.95 * rho_max).sum() > steps_per_s  # at the limit for more than a second
    assert np.abs(observed).max() < 0.95 * rho_max
    assert np.abs(observed[-steps_per_s // 2:]).max() < 0.05 * rho_max
    assert bias_m == pytest.approx(0.01, abs=5e-4)


def test_momentum_integral_empties_the_wheel_the_observer_does_not(a1_rw_profile_file: ProfileFile) -> None:
    """A 2 mm CoM error and no observer: eq. 2.19 alone holds the wheel three-quarters full (ρ_x = Δ / (K_φ h));
    with the beam walk's integral of ρ_x in the CoM correction the momentum of the last second is under a tenth
    of the limit and the correction has become the true error."""
    profile = a1_rw_profile_file.profile
    rho_max = profile.wheels[0].momentum_max_nms
    k_phi = profile.mpc_narrow.k_phi_rad_per_nms
    alone, _ = _momentum_under_com_error(profile, k_phi, 0.002, 10.0)
    integral, correction_m = _momentum_under_com_error(profile, k_phi, 0.002, 10.0,
                                                       integral_m_per_nms_s=MOMENTUM_INTEGRAL_M_PER_NMS_S)
    steps_per_s = round(1.0 / profile.mpc_narrow.dt_s)
    assert np.abs(alone[-steps_per_s:]).min() > 0.6 * rho_max
    assert np.abs(integral[-steps_per_s:]).max() < 0.1 * rho_max
    assert correction_m == pytest.approx(0.002, abs=3e-4)


def test_short_cli_run_gives_a_complete_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as exc:
        main(["beam-walk", "--sim", "ideal", "--duration", "3", "--com-error-mm", "10", "--out", str(out), "--json"])
    assert exc.value.code == 0
    summary = json.loads(capsys.readouterr().out)
    metrics = summary["metrics"]
    assert all(k in metrics for k in METRICS)
    assert metrics["fell"] is False and metrics["completed"] is False  # 3 s is too short to cross
    assert metrics["com_error_estimate_mm"] == pytest.approx(10.0, abs=1.5)  # the observer found the model's error
    assert set(metrics["mpc_tick_ms"]) >= {"median", "p99", "max"}
    assert metrics["min_foot_distance_m"] >= 0.05  # staggered feet, self-collision or not
    assert metrics["foot_outside_top_s"] == 0.0
    assert (out / "beam_walk.png").is_file() and (out / "summary.json").is_file()


def test_estimate_drift_against_hand_values() -> None:
    """Three samples, the last without truth: the largest |estimate − truth| of x, y, yaw (wrapped) and roll over
    the samples with truth, and the x error at the last of them."""
    from quadcal.experiments.beam_walk import BeamWalkTrace, estimate_drift

    tr = BeamWalkTrace.allocate(3, BeamWalkTrace.shapes(2))
    nan3 = np.full(3, np.nan)
    rows = [(np.array([0.30, 0.001, 0.3]), np.array([0.30, 0.0, 0.3]), np.array([0.01, 0.0, 3.14]), -3.14, 0.0),
            (np.array([0.52, -0.004, 0.3]), np.array([0.50, 0.002, 0.3]), np.array([-0.02, 0.0, 0.0]), 0.002, 0.005),
            (np.array([0.70, 0.0, 0.3]), nan3, np.zeros(3), np.nan, np.nan)]
    for est, true, rpy, true_yaw, true_roll in rows:
        tr.append(t_s=0.0, x_m=0.0, est_x_m=est[0], est_pos_world_m=est, true_pos_world_m=true, est_rpy_rad=rpy,
                  true_yaw_rad=true_yaw, roll_rad=true_roll, pitch_rad=0.0, rho_x_nms=0.0,
                  wheel_torque_nm=np.zeros(2), wheel_speed_rad_s=np.zeros(2), feet_world_m=np.zeros((4, 3)),
                  non_foot_contact=False, com_bias_y_m=0.0, yaw_bias_rad_s=np.nan, mpc_tick_ms=np.nan, qp_failures=0)
    out = estimate_drift(tr.view(), np.ones(3, bool))
    assert out["estimate_drift_x_max_m"] == pytest.approx(0.02)
    assert out["estimate_drift_y_max_m"] == pytest.approx(0.006)
    assert out["estimate_drift_x_end_m"] == pytest.approx(0.02)
    assert out["estimate_yaw_error_max_rad"] == pytest.approx(2 * np.pi - 6.28)  # 3.14 − (−3.14), wrapped
    assert out["estimate_roll_error_max_rad"] == pytest.approx(0.025)
    assert all(v is None for v in estimate_drift(tr.view(), np.array([False, False, True])).values())


def test_start_pose_stands_the_com_over_the_beam_centre_line(a1_rw_profile_file: ProfileFile) -> None:
    """MuJoCo's whole-robot CoM (the simulator's, not the controller's kinematics) of the start pose lies over the
    beam's centre line, and all four foot centres on one line beside it within 0.1 mm."""
    exp = BeamWalk(BeamWalkParams())
    backend = open_backend("mujoco", a1_rw_profile_file, exp.start_pose(a1_rw_profile_file), scene=exp.scene())
    try:
        truth = backend.truth()
        assert abs(truth.com_world_m[1]) < 2e-4
        feet_y = truth.foot_pos_world_m[:, 1]
        assert np.ptp(feet_y) < 1e-4 and abs(feet_y.mean()) < 2e-4
    finally:
        backend.close()
