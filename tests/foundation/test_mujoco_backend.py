"""The MuJoCo backend: timing check, IMU physics, joint locks, external wrenches, ground truth, servo law."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from quadcal.robot import JOINT_NAMES, Command, StartPose
from quadcal.backends.mujoco_sim import DAMPING_MODE_KD_NM_S_PER_RAD, MujocoBackend
from quadcal.errors import InputError
from quadcal.model.kinematics import RobotKinematics

G = 9.81


def _with_dt(profile, control_dt_s, physics_dt_s=0.0005):
    return dataclasses.replace(
        profile, control=dataclasses.replace(profile.control, control_dt_s=control_dt_s),
        simulation=dataclasses.replace(profile.simulation, physics_dt_s=physics_dt_s))


def _stand(profile):
    return np.tile(profile.gains.stand_q_rad, 4)


def _stand_height(profile):
    kin = RobotKinematics(profile)
    return float(-kin.foot_positions_base(_stand(profile))[:, 2].min() + 0.02)


def _leg_actuators(backend):
    m = backend.model
    return np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{n}_motor") for n in JOINT_NAMES])


def _wheel_actuators(backend):
    m = backend.model
    return [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in ("roll_wheel_motor", "pitch_wheel_motor")]


def _run(backend, seconds):
    for _ in range(int(round(seconds / backend.control_dt_s))):
        backend.advance()


def _momenta(backend):
    """Total linear momentum and angular momentum about the CoM of the robot (world frame)."""
    m, d = backend.model, backend.data
    mujoco.mj_forward(m, d)
    mujoco.mj_subtreeVel(m, d)
    trunk = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    return (m.body_subtreemass[trunk] * d.subtree_linvel[trunk].copy(), d.subtree_angmom[trunk].copy(),
            d.subtree_com[trunk].copy())


@pytest.fixture(scope="module")
def rw(a1_rw_profile_file):
    return a1_rw_profile_file.profile


@pytest.fixture
def standing(rw):
    """a1_rw on the ground, joints locked at the stand pose, settled for 0.5 s."""
    q = _stand(rw)
    be = MujocoBackend(rw, start=StartPose((0.0, 0.0, _stand_height(rw) + 0.002), (0.0, 0.0, 0.0), tuple(q)))
    be.lock_joints(q)
    _run(be, 0.5)
    return be


# --- timing -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("control_dt_s", [0.00075, 0.0012, 0.0002])
def test_control_dt_not_whole_multiple_of_physics_dt(rw, control_dt_s):
    with pytest.raises(InputError, match="whole multiple"):
        MujocoBackend(_with_dt(rw, control_dt_s))


def test_advance_is_one_control_period(rw):
    be = MujocoBackend(_with_dt(rw, 0.002))
    assert be.substeps == 4 and be.physics_dt_s == pytest.approx(0.0005)
    t0 = be.read_state().t_s
    be.advance()
    assert be.read_state().t_s - t0 == pytest.approx(0.002, abs=1e-12)


# --- IMU ----------------------------------------------------------------------------------------------
def test_accelerometer_reads_plus_g_standing(standing):
    s = standing.read_state()
    np.testing.assert_allclose(s.imu_acc_m_s2, [0.0, 0.0, G], atol=0.05)
    np.testing.assert_allclose(s.imu_gyro_rad_s, 0.0, atol=1e-2)
    assert s.foot_force_raw.min() > 10.0  # the ideal sim's raw unit: the touch sensor's newton, rounded
    assert s.foot_force_raw.sum() == pytest.approx(standing.model.body_subtreemass[1] * G, rel=0.02)


def test_accelerometer_reads_zero_in_free_fall(rw):
    q = _stand(rw)
    be = MujocoBackend(rw, start=StartPose((0.0, 0.0, 3.0), (0.3, -0.4, 0.2), tuple(q)))
    be.lock_joints(q)
    for _ in range(100):
        be.advance()
        assert np.linalg.norm(be.read_state().imu_acc_m_s2) < 1e-3
    truth = be.truth()
    assert truth.base_lin_vel_world_m_s[2] == pytest.approx(-G * 0.1, rel=1e-3)  # really falling
    np.testing.assert_allclose(be.read_state().imu_quat_wxyz, truth.base_quat_wxyz, atol=1e-9)


def test_accelerometer_in_base_frame_when_tilted(rw):
    """Held still in the air at a tilt (a force m g at the CoM), the specific force is g up in the world,
    so the accelerometer reads R^T (0, 0, g) in the base frame."""
    q = _stand(rw)
    rpy = (0.3, -0.2, 0.0)
    be = MujocoBackend(rw, start=StartPose((0.0, 0.0, 1.0), rpy, tuple(q)))
    be.lock_joints(q)
    d = be.data
    trunk = mujoco.mj_name2id(be.model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    rot = d.xmat[trunk].reshape(3, 3).copy()
    point = rot.T @ (d.subtree_com[trunk] - d.xpos[trunk])
    be.apply_wrench("trunk", [0.0, 0.0, be.model.body_subtreemass[trunk] * G], [0.0, 0.0, 0.0], point)
    _run(be, 0.2)
    np.testing.assert_allclose(be.truth().base_lin_vel_world_m_s, 0.0, atol=1e-3)  # hovering
    np.testing.assert_allclose(be.read_state().imu_acc_m_s2, rot.T @ [0.0, 0.0, G], atol=0.02)
    assert abs(be.read_state().imu_acc_m_s2[0]) > 1.0  # the tilt shows up in the base frame


# --- joint locks --------------------------------------------------------------------------------------
def _spin_drop(rw, lock):
    """0.3 s of free fall with zero leg torque while the pitch wheel pushes 5 N m on the body."""
    q = _stand(rw)
    be = MujocoBackend(rw, start=StartPose((0.0, 0.0, 3.0), (0.0, 0.3, 0.0), tuple(q)))
    if lock:
        be.lock_joints(q)
    cmd = Command.zero(be.n_wheels)
    cmd.tau_wheel_nm[:] = [0.0, 5.0]
    be.write_command(cmd)
    worst = 0.0
    for _ in range(300):
        be.advance()
        worst = max(worst, float(np.abs(be.read_state().q_joint_rad - q).max()))
        assert not be.truth().foot_contact.any()
    return worst, be


def test_lock_joints_holds_during_drop(rw):
    locked, be = _spin_drop(rw, lock=True)
    assert locked < 1e-3
    assert np.linalg.norm(be.truth().base_ang_vel_base_rad_s) > 1.0  # the body did rotate
    unlocked, _ = _spin_drop(rw, lock=False)
    assert unlocked > 1e-2  # without the lock the same drop moves the legs


def test_release_lets_joints_move(standing, rw):
    q = _stand(rw)
    assert np.abs(standing.read_state().q_joint_rad - q).max() < 0.05
    standing.lock_joints(None)
    standing.write_command(Command.zero(standing.n_wheels))
    _run(standing, 0.3)
    assert np.abs(standing.read_state().q_joint_rad - q).max() > 0.1  # zero torque: the legs fold


# --- external wrenches --------------------------------------------------------------------------------
@pytest.fixture
def falling(rw):
    q = _stand(rw)
    be = MujocoBackend(rw, start=StartPose((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), tuple(q)))
    be.lock_joints(q)
    return be


def test_horizontal_force_changes_linear_momentum_by_impulse(falling):
    be = falling
    p0, _, _ = _momenta(be)
    force = np.array([30.0, -12.0, 0.0])
    n = 100
    be.apply_wrench("trunk", force, np.zeros(3))
    for _ in range(n):
        be.advance()
    be.apply_wrench("trunk", np.zeros(3), np.zeros(3))
    p1, _, _ = _momenta(be)
    impulse = force * n * be.control_dt_s
    np.testing.assert_allclose((p1 - p0)[0:2], impulse[0:2], rtol=0.01)
    mass = be.model.body_subtreemass[1]
    assert (p1 - p0)[2] == pytest.approx(-mass * G * n * be.control_dt_s, rel=0.01)  # gravity alone
    # removed: no more horizontal change
    _run(be, 0.05)
    p2, _, _ = _momenta(be)
    np.testing.assert_allclose((p2 - p1)[0:2], 0.0, atol=1e-3 * np.linalg.norm(impulse))


def test_offset_force_changes_angular_momentum(falling):
    be = falling
    trunk = mujoco.mj_name2id(be.model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    p0, l0, com = _momenta(be)
    np.testing.assert_allclose(l0, 0.0, atol=1e-12)
    point = np.array([0.05, 0.10, 0.02])  # in the trunk frame
    r = be.data.xpos[trunk] + be.data.xmat[trunk].reshape(3, 3) @ point - com
    force = np.array([20.0, -10.0, 5.0])
    n = 50
    be.apply_wrench("trunk", force, np.zeros(3), point)
    for _ in range(n):
        be.advance()
    be.apply_wrench("trunk", np.zeros(3), np.zeros(3))
    p1, l1, _ = _momenta(be)
    duration = n * be.control_dt_s
    expected = np.cross(r, force) * duration
    np.testing.assert_allclose(l1 - l0, expected, rtol=0.0, atol=0.01 * np.linalg.norm(expected))
    np.testing.assert_allclose((p1 - p0)[0:2], force[0:2] * duration, rtol=0.01)


def test_pure_torque_changes_angular_momentum(falling):
    be = falling
    _, l0, _ = _momenta(be)
    torque = np.array([0.0, 2.0, 0.0])
    be.apply_wrench("trunk", np.zeros(3), torque)
    _run(be, 0.05)
    _, l1, _ = _momenta(be)
    np.testing.assert_allclose(l1 - l0, torque * 0.05, atol=0.01 * 0.1)


def test_apply_wrench_unknown_body(falling):
    with pytest.raises(InputError, match="no_such_body"):
        falling.apply_wrench("no_such_body", np.ones(3), np.zeros(3))


# --- ground truth -------------------------------------------------------------------------------------
def test_truth_foot_contacts_when_standing(standing):
    truth = standing.truth()
    assert truth.foot_contact.tolist() == [True, True, True, True]
    assert not truth.non_foot_contact
    np.testing.assert_array_equal(truth.base_pos_world_m, standing.data.qpos[0:3])
    trunk = mujoco.mj_name2id(standing.model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    np.testing.assert_array_equal(truth.com_world_m, standing.data.subtree_com[trunk])


@pytest.mark.parametrize("profile_name", ["a1", "a1_rw"])
def test_truth_non_foot_contact_on_its_back(profile_name, a1_profile_file, a1_rw_profile_file):
    profile = (a1_profile_file if profile_name == "a1" else a1_rw_profile_file).profile
    q = _stand(profile)
    be = MujocoBackend(profile, start=StartPose((0.0, 0.0, 0.35), (np.pi, 0.0, 0.0), tuple(q)))
    be.lock_joints(q)
    _run(be, 0.6)
    truth = be.truth()
    assert truth.non_foot_contact
    assert not truth.foot_contact.any()
    up = be.data.xmat[1].reshape(3, 3)[:, 2]
    assert up[2] < -0.9  # really on its back


def test_truth_no_contact_in_the_air(falling):
    truth = falling.truth()
    assert not truth.foot_contact.any() and not truth.non_foot_contact


# --- the servo law ------------------------------------------------------------------------------------
@pytest.fixture
def one_step(rw):
    """control dt = physics dt, so the last physics step's torque is computed from the state before advance()."""
    q = _stand(rw)
    be = MujocoBackend(_with_dt(rw, 0.0005), start=StartPose((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), tuple(q)))
    assert be.substeps == 1
    be.data.qvel[6:18] = np.linspace(-2.0, 2.0, 12)
    be.data.qvel[18:20] = [30.0, -40.0]
    mujoco.mj_forward(be.model, be.data)
    return be


def test_servo_law_produces_commanded_torque(one_step):
    be = one_step
    acts = _leg_actuators(be)
    rng = np.random.default_rng(3)
    s = be.read_state()
    cmd = Command(tau_joint_nm=rng.uniform(-3, 3, 12), q_des_rad=s.q_joint_rad + rng.uniform(-0.1, 0.1, 12),
                  dq_des_rad_s=rng.uniform(-1, 1, 12), kp_nm_per_rad=rng.uniform(10, 60, 12),
                  kd_nm_s_per_rad=rng.uniform(0.5, 3, 12), tau_wheel_nm=np.array([1.5, -2.5]))
    expected = (cmd.tau_joint_nm + cmd.kp_nm_per_rad * (cmd.q_des_rad - s.q_joint_rad)
                + cmd.kd_nm_s_per_rad * (cmd.dq_des_rad_s - s.dq_joint_rad_s))
    assert np.abs(expected).max() < 33.5
    be.write_command(cmd)
    be.advance()
    np.testing.assert_allclose(be.data.actuator_force[acts], expected, atol=1e-9)
    np.testing.assert_allclose(be.read_state().tau_joint_nm, expected, atol=1e-9)
    wheel_acts = _wheel_actuators(be)
    np.testing.assert_allclose(be.data.actuator_force[wheel_acts], [1.5, -2.5], atol=1e-12)


def test_servo_torque_clamped_to_actuator_range(one_step):
    be = one_step
    acts = _leg_actuators(be)
    s = be.read_state()
    cmd = Command.joint_pd(s.q_joint_rad + np.array([2.0, -2.0] * 6), 100.0, 0.0, be.n_wheels)
    cmd.tau_joint_nm[:] = np.array([50.0, -50.0] * 6)
    cmd.tau_wheel_nm[:] = [12.0, -9.0]
    be.write_command(cmd)
    be.advance()
    np.testing.assert_allclose(be.data.actuator_force[acts], np.array([33.5, -33.5] * 6), atol=1e-12)
    wheel_acts = _wheel_actuators(be)
    np.testing.assert_allclose(be.data.actuator_force[wheel_acts], [5.0, -5.0], atol=1e-12)


def test_damping_mode(one_step):
    be = one_step
    acts = _leg_actuators(be)
    s = be.read_state()
    cmd = Command.joint_pd(s.q_joint_rad + 1.0, 100.0, 5.0, be.n_wheels)
    cmd.tau_joint_nm[:] = 10.0
    cmd.tau_wheel_nm[:] = [3.0, 3.0]
    cmd.damping_only = True
    be.write_command(cmd)
    be.advance()
    np.testing.assert_allclose(be.data.actuator_force[acts], -DAMPING_MODE_KD_NM_S_PER_RAD * s.dq_joint_rad_s,
                               atol=1e-9)
    wheel_acts = _wheel_actuators(be)
    np.testing.assert_array_equal(be.data.actuator_force[wheel_acts], 0.0)  # damping mode: wheels unpowered
