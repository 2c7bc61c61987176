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
from quadcal.control.locomotion import (LocomotionController, VelocityCommand, line_com_reference_y,
                                        line_foothold_y, mpc_config)
from quadcal.experiments.beam_walk import BeamWalk, BeamWalkParams, foothold_half_width_m, narrow_stand_q
from quadcal.model.kinematics import RobotKinematics
from quadcal.profile import ProfileFile

METRICS = ("completed", "distance_m", "fell", "time_s", "max_roll_error_rad", "rms_roll_error_rad",
           "foot_lateral_error_max_m", "wheel_speed_max_rpm", "wheel_torque_saturation_frac", "mpc_tick_ms")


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
    ctrl.line_y_world_m = 0.0
    try:
        state = backend.read_state()
        ctrl.reset(state, np.asarray(exp.start_pose(a1_rw_profile_file).base_pos_world_m))
        ctrl.set_gait("narrow-trot", state.t_s)
        swung = np.zeros(4, dtype=bool)
        for _ in range(1000):
            cmd, info = ctrl.compute(state, state.t_s, VelocityCommand(0.2))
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


def _momentum_under_com_error(profile, k_phi_rad_per_nms: float, error_m: float, seconds: float) -> np.ndarray:
    """ρ_x over time: the MPC on four feet in a line, the plant its own SRB model plus the gravity torque
    −m g (y + e − y_line) of a true CoM e to the +y side of the believed one (no simulator)."""
    narrow = dataclasses.replace(profile, mpc=dataclasses.replace(profile.mpc_narrow, k_phi_rad_per_nms=k_phi_rad_per_nms))
    kin = RobotKinematics(narrow)
    q = narrow_stand_q(kin, np.tile(profile.gains.stand_q_rad, 4), narrow.mpc.body_height_m)
    cfg = mpc_config(narrow, kin, q, use_wheels=True)
    mpc, model = ConvexMpc(cfg), srb.SrbModel(cfg.mass_kg, cfg.inertia_base_kgm2, cfg.wheel_axes)
    n, dt, h = cfg.horizon, cfg.dt_s, 0.3
    feet = np.array([[0.18, 0.0, -h], [0.18, 0.0, -h], [-0.18, 0.0, -h], [-0.18, 0.0, -h]])
    ad, bd, cd = (m[0] for m in model.discrete(np.zeros(1), feet, dt))
    inertia_inv = np.linalg.inv(cfg.inertia_base_kgm2)
    x = np.zeros(cfg.nx)
    x[srb.POS] = [0.0, 0.0, h]
    rho_x = []
    for _ in range(int(seconds / dt)):
        roll_momentum = float(cfg.wheel_axes[:, 0] @ x[srb.N_BASE_STATES:])
        ref_com = np.tile([0.0, line_com_reference_y(0.0, h, k_phi_rad_per_nms, roll_momentum), h], (n, 1))
        res = mpc.solve(MpcInput(
            rpy_rad=x[srb.THETA], com_world_m=x[srb.POS], ang_vel_world_rad_s=x[srb.OMEGA],
            lin_vel_world_m_s=x[srb.VEL], wheel_momentum_nms=x[srb.N_BASE_STATES:],
            feet_rel_com_world_m=feet - np.r_[x[3:5], 0.0], contact_schedule=np.ones((n, 4), bool),
            ref_rpy_rad=np.zeros((n, 3)), ref_com_world_m=ref_com, ref_ang_vel_world=np.zeros((n, 3)),
            ref_lin_vel_world=np.zeros((n, 3))))
        u = np.r_[res.forces_world_n.ravel(), res.wheel_torque_nm]
        gravity_torque_x = -cfg.mass_kg * 9.81 * (x[4] + error_m)
        x = ad @ x + bd @ u + cd
        x[6] += dt * inertia_inv[0, 0] * gravity_torque_x
        rho_x.append(float(cfg.wheel_axes[:, 0] @ x[srb.N_BASE_STATES:]))
    return np.array(rho_x)


def test_eq_2_19_feedback_stops_the_roll_wheel_drain(a1_rw_profile_file: ProfileFile) -> None:
    """Under a constant 2 mm CoM error the roll wheel saturates without eq. 2.19 (K_φ = 0); with the profile's
    K_φ the CoM reference moves until gravity balances, and the momentum stops short of its limit and turns
    back toward zero."""
    profile = a1_rw_profile_file.profile
    rho_max = profile.wheels[0].momentum_max_nms
    without = _momentum_under_com_error(profile, 0.0, 0.002, 4.0)
    with_feedback = _momentum_under_com_error(profile, profile.mpc_narrow.k_phi_rad_per_nms, 0.002, 4.0)
    assert np.abs(without).max() > 0.95 * rho_max
    assert np.abs(with_feedback).max() < 0.85 * rho_max
    last_second = with_feedback[-40:]
    assert last_second.max() - last_second.min() < 0.05 * rho_max  # no longer ramping
    assert abs(with_feedback[-1]) < np.abs(with_feedback).max()  # driven back from its peak


def test_short_cli_run_gives_a_complete_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as exc:
        main(["beam-walk", "--duration", "2", "--out", str(out), "--json"])
    assert exc.value.code == 0
    summary = json.loads(capsys.readouterr().out)
    metrics = summary["metrics"]
    assert all(k in metrics for k in METRICS)
    assert metrics["fell"] is False and metrics["completed"] is False  # 2 s is too short to cross
    assert set(metrics["mpc_tick_ms"]) >= {"median", "p99", "max"}
    assert (out / "beam_walk.png").is_file() and (out / "summary.json").is_file()
