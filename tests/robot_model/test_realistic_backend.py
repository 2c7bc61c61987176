"""The MuJoCo backend under --sim realistic: with every model parameter zero it is the ideal plant, bit for bit;
the motors' torque–speed envelope holds at every physics step."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from quadcal.backends.mujoco_sim import MujocoBackend
from quadcal.model.standing import standing_start
from quadcal.robot import Command

N_TICKS = 300


def _drive(backend: MujocoBackend, n_ticks: int) -> list[tuple[Any, Any]]:
    """A scripted run: stand on a PD hold with a sinusoidal hip torque, wheel torques, a push at tick 100."""
    profile_stand = np.tile([0.0, 0.9, -1.8], 4)
    out = []
    for k in range(n_ticks):
        state = backend.read_state()
        cmd = Command.joint_pd(profile_stand, 60.0, 2.0, backend.n_wheels)
        cmd.tau_joint_nm[0] = 3.0 * np.sin(0.05 * k)
        cmd.tau_wheel_nm[:] = 0.5 * np.cos(0.03 * k)
        backend.write_command(cmd)
        if k in (100, 120):
            backend.apply_wrench("trunk", np.array([0.0, 80.0 if k == 100 else 0.0, 0.0]), np.zeros(3))
        out.append((state, backend.truth()))
        backend.advance()
    return out


def test_zero_model_reproduces_the_ideal_plant_exactly(zero_model_profile: Any) -> None:
    profile = zero_model_profile("a1_rw").profile
    runs = [_drive(MujocoBackend(profile, start=standing_start(profile), sim=sim, seed=3), N_TICKS)
            for sim in ("ideal", "realistic")]
    for (s_ideal, t_ideal), (s_real, t_real) in zip(*runs):
        for f in dataclasses.fields(s_ideal):
            a, b = getattr(s_ideal, f.name), getattr(s_real, f.name)
            assert np.array_equal(a, b), (f.name, s_ideal.t_s)
        for f in dataclasses.fields(t_ideal):
            assert np.array_equal(getattr(t_ideal, f.name), getattr(t_real, f.name)), (f.name, t_ideal.t_s)


def test_the_default_model_changes_what_the_controller_sees(a1_rw_profile_file: Any) -> None:
    """The control case of the test above: the shipped model is not the ideal plant."""
    profile = a1_rw_profile_file.profile
    ideal, real = (_drive(MujocoBackend(profile, start=standing_start(profile), sim=sim, seed=3), 20)
                   for sim in ("ideal", "realistic"))
    assert not np.array_equal(ideal[-1][0].imu_gyro_rad_s, real[-1][0].imu_gyro_rad_s)
    assert not np.array_equal(ideal[-1][0].q_joint_rad, real[-1][0].q_joint_rad)


def test_motor_torque_stays_inside_the_speed_envelope(zero_model_profile: Any) -> None:
    """One physics step per tick, so the speed the servo law saw is the one read before each advance. The FR
    calf is whipped between two far targets with a stiff gain: it reaches high speed, where in the driving
    direction |τ| ≤ 33.5·(1 − |ω|/21) must hold and be reached."""
    pf = zero_model_profile("a1", joint_actuators={"no_load_speed_rad_s": 21.0})
    profile = dataclasses.replace(pf.profile, control=dataclasses.replace(pf.profile.control, control_dt_s=0.0005))
    backend = MujocoBackend(profile, start=standing_start(profile), sim="realistic", seed=0)
    calf = 2
    dof = backend._vadr[calf]
    act = backend._leg_act[calf]
    stand = np.tile([0.0, 0.9, -1.8], 4)
    at_envelope = 0
    for k in range(600):
        target = stand.copy()
        target[calf] = -2.6 if (k // 150) % 2 == 0 else -1.0
        backend.write_command(Command.joint_pd(target, 400.0, 0.0, 0))
        omega = float(backend.data.qvel[dof])
        backend.advance()
        tau = float(backend.data.actuator_force[act])
        if tau * omega > 0:
            bound = 33.5 * min(max(1.0 - abs(omega) / 21.0, 0.0), 1.0)
            assert abs(tau) <= bound + 1e-9, (k, omega, tau)
            at_envelope += abs(omega) > 5.0 and abs(abs(tau) - bound) < 1e-9
    assert at_envelope >= 5


def test_wheel_speed_arrives_at_the_can_feedback_rate(a1_rw_profile_file: Any) -> None:
    """ODrive encoder estimates every 10 ms (simulation.wheel_motors.feedback_period_s): under a wheel torque the
    reported speed is a staircase with a new value every 10 ticks, while the true speed changes every tick."""
    profile = a1_rw_profile_file.profile
    backend = MujocoBackend(profile, start=standing_start(profile), sim="realistic", seed=0)
    period_ticks = round(profile.simulation.wheel_motors.feedback_period_s / profile.control.control_dt_s)
    reported, true = [], []
    for _ in range(6 * period_ticks):
        state = backend.read_state()
        reported.append(state.wheel_speed_rad_s.copy())
        true.append(backend.data.qvel[backend._wheel_vadr].copy())
        cmd = Command.joint_pd(np.tile(profile.gains.stand_q_rad, 4), 60.0, 2.0, backend.n_wheels)
        cmd.tau_wheel_nm[:] = 1.0
        backend.write_command(cmd)
        backend.advance()
    reported_roll = np.array(reported)[:, 0]
    changes = np.flatnonzero(np.diff(reported_roll) != 0) + 1
    assert len(changes) >= 4 and np.all(np.diff(changes) == period_ticks), changes
    assert len(np.unique(np.array(true)[:, 0])) > 5 * period_ticks


def test_damping_mode_turns_the_wheels_off_on_the_realistic_robot(a1_rw_profile_file: Any) -> None:
    """The safe stop (damping mode) turns the wheel drivers off whatever torque the command carries, as on the
    ideal plant: what acts on a wheel is its bearing friction alone."""
    profile = a1_rw_profile_file.profile
    backend = MujocoBackend(profile, start=standing_start(profile), sim="realistic", seed=0)
    cmd = Command.zero(backend.n_wheels)
    cmd.tau_wheel_nm[:] = 2.0
    cmd.damping_only = True
    for _ in range(5):
        backend.write_command(cmd)
        backend.advance()
    friction = profile.simulation.wheel_motors.bearing_friction_nm
    assert np.all(np.abs(backend.data.ctrl[backend._wheel_act]) <= friction + 1e-12)
