"""The Backend contract on MuJoCo and on the hardware backend over the emulator; what the hardware backend
sends before the first state and when no state comes; the parts only a simulator has."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest

from quadcal.robot import N_JOINTS, Command, GroundTruth, SensorState, StartPose
from quadcal.backends.hardware.backend import OPEN_TIMEOUT_S, HardwareBackend, null_sensor_state
from quadcal.backends.hardware.udp_link import UdpRobotEndpoint
from quadcal.backends.hardware.unitree_lowlevel import MODE_DAMPING, MODE_SERVO, LowCmd, LowState, \
    sensors_to_lowstate
from quadcal.backends.mujoco_sim import MujocoBackend
from quadcal.cli.common import HardwareOptions, with_hardware_addresses
from quadcal.errors import BackendError, InputError
from quadcal.profile import load_profile

TICKS = 20


def _hardware(profile_path, robot: tuple[str, int], can=("udp_multicast", None)) -> HardwareBackend:
    pf = with_hardware_addresses(load_profile(profile_path), HardwareOptions(robot=robot, can=can))
    return HardwareBackend(pf.profile)


@pytest.fixture(params=["mujoco", "hardware"])
def backend(request, hw_profile, emulator):
    path = hw_profile()
    if request.param == "mujoco":
        profile = load_profile(path).profile
        stand = tuple(np.tile(profile.gains.stand_q_rad, 4))
        b = MujocoBackend(profile, start=StartPose((0, 0, 0.5), q_joint_rad=stand))
    else:
        em = emulator(path, "--start", "stand")
        b = _hardware(path, ("127.0.0.1", em.port))
    yield b
    b.close()


def test_read_write_advance_close(backend):
    s0 = backend.read_state()
    assert isinstance(s0, SensorState)
    assert s0.q_joint_rad.shape == s0.dq_joint_rad_s.shape == s0.tau_joint_nm.shape == (N_JOINTS,)
    assert s0.imu_quat_wxyz.shape == (4,) and s0.wheel_speed_rad_s.shape == (backend.n_wheels,) == (2,)
    cmd = Command.joint_pd(s0.q_joint_rad, 60.0, 2.0, backend.n_wheels)
    for _ in range(TICKS):
        backend.write_command(cmd)
        backend.advance()
        s = backend.read_state()
    dt = backend.control_dt_s
    periods = (s.t_s - s0.t_s) / dt
    assert 0 < periods <= TICKS + 1e-6 and abs(periods - round(periods)) < 1e-6  # robot time, in whole ticks
    assert np.allclose(s.q_joint_rad, s0.q_joint_rad, atol=0.05)
    truth = backend.truth()
    assert isinstance(truth, GroundTruth) if backend.name == "mujoco" else truth is None
    backend.close()
    backend.close()  # a second close does nothing


@pytest.mark.parametrize("wheel_driver", ["odrive", "mit"])
def test_wheel_torque_over_can_spins_the_wheels(hw_profile, emulator, wheel_driver):
    """Relative to the held trunk, ω = τ t / I_spin in rad/s over robot time t: no turns/s, sign or inertia slip.
    5 %: the trunk turns a little in its hold, and a state read a tick late may come with the newer wheel speed."""
    path = hw_profile(wheel_driver=wheel_driver)
    em = emulator(path, "--start", "drop", "--release-after", "30")
    b = _hardware(path, ("127.0.0.1", em.port))
    tau_nm = np.array([0.5, -0.5])
    try:
        s0 = s = b.read_state()
        cmd = Command.joint_pd(s.q_joint_rad, 60.0, 2.0, 2)
        cmd.tau_wheel_nm[:] = tau_nm
        for _ in range(100):
            b.write_command(cmd)
            b.advance()
            s = b.read_state()
        for _ in range(20):  # take the answers still on their way (on a loaded machine the emulator lags)
            b.advance()
            s = b.read_state()
    finally:
        b.close()
    spin_kgm2 = np.array([w.spin_inertia_kgm2 for w in load_profile(path).profile.wheels])
    assert s.t_s - s0.t_s > 0.09
    np.testing.assert_allclose(s.wheel_speed_rad_s, tau_nm * (s.t_s - s0.t_s) / spin_kgm2, rtol=0.05)
    stats = em.stop()
    assert not stats["wheels_active"] and stats["wheel_torque_nm"] == [0.0, 0.0]


def test_hardware_advance_paces_at_control_dt(hw_profile, emulator):
    path = hw_profile()
    em = emulator(path, "--start", "stand")
    b = _hardware(path, ("127.0.0.1", em.port))
    try:
        b.read_state()
        t0 = time.monotonic()
        for _ in range(200):
            b.write_command(Command.zero(2))
            b.advance()
            b.read_state()
        assert 200 * b.control_dt_s <= time.monotonic() - t0 < 5.0  # paced, not free-running (a busy machine is slower)
    finally:
        b.close()
    stats = em.stop()
    assert stats["last_mode"] == "damping" and not stats["wheels_active"]


def test_only_safe_commands_before_the_first_state(hw_profile):
    robot = UdpRobotEndpoint("127.0.0.1", 0)
    seen: list[LowCmd] = []
    done = threading.Event()

    def serve() -> None:  # answer from the fourth command on
        while not done.is_set():
            if (lc := robot.poll()) is not None:
                seen.append(lc)
                if len(seen) > 3:
                    robot.reply(LowState(tick=1000 * len(seen)).pack())  # a 1 ms period on the µs clock
            time.sleep(0.0002)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        b = _hardware(hw_profile(base="a1"), robot.local_address)
        first = len(seen)
        b.read_state()
        b.write_command(Command.joint_pd(np.tile([0.0, 0.9, -1.8], 4), 60.0, 2.0, 0))
        time.sleep(0.01)
        b.close()
    finally:
        done.set()
        thread.join()
        robot.close()
    assert first >= 4
    modes = [lc.motor.mode[:N_JOINTS] for lc in seen]
    assert all((m == MODE_DAMPING).all() for m in modes[:first])
    servo = [i for i, m in enumerate(modes) if (m == MODE_SERVO).all()]
    assert len(servo) == 1 and all((m == MODE_DAMPING).all() for m in modes[servo[0] + 1:])  # closes damped


def test_no_state_is_a_backend_error_naming_the_robot(hw_profile):
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))
    port = silent.getsockname()[1]
    try:
        t0 = time.monotonic()
        with pytest.raises(BackendError, match=f"no state from robot 127.0.0.1:{port} within 1 s"):
            _hardware(hw_profile(base="a1"), ("127.0.0.1", port))
        assert time.monotonic() - t0 < OPEN_TIMEOUT_S + 0.5
    finally:
        silent.close()


def test_no_state_through_the_cli_is_one_line(hw_profile, cli):
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))
    port = silent.getsockname()[1]
    try:
        code, out, err = cli(["drop-test", "--no-wheels", "--profile", str(hw_profile(base="a1")), "--backend",
                              "hardware", "--robot", f"127.0.0.1:{port}", "--yes"])
    finally:
        silent.close()
    assert code == 1 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"quadcal: error: no state from robot 127.0.0.1:{port}")


def test_no_wheel_feedback_names_the_can_bus(hw_profile):
    robot = UdpRobotEndpoint("127.0.0.1", 0)
    done = threading.Event()

    def serve() -> None:
        while not done.is_set():
            if robot.poll() is not None:
                robot.reply(LowState(tick=1).pack())
            time.sleep(0.0002)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        with pytest.raises(BackendError, match="no wheel feedback on CAN virtual:nobody-here"):
            _hardware(hw_profile(), robot.local_address, can=("virtual", "nobody-here"))
    finally:
        done.set()
        thread.join()
        robot.close()


def test_pushes_need_a_simulator(hw_profile, emulator):
    path = hw_profile()
    em = emulator(path, "--start", "stand")
    b = _hardware(path, ("127.0.0.1", em.port))
    try:
        with pytest.raises(InputError, match="pushes need a simulator"):
            b.apply_wrench("trunk", np.zeros(3), np.zeros(3))
    finally:
        b.close()


def test_lock_sends_the_lock_gains_after_the_soft_start(hw_profile):
    """lock_joints(q) makes the legs a servo hold at q with the profile's lock gains (ramped in like any command)."""
    robot = UdpRobotEndpoint("127.0.0.1", 0)
    seen: list[LowCmd] = []
    done = threading.Event()

    def serve() -> None:  # a standing robot whose µs clock jumps by 1 s a command (within the 2 × 0.5 s watchdog
        # the link allows): the soft start is soon over
        while not done.is_set():
            if (lc := robot.poll()) is not None:
                seen.append(lc)
                robot.reply(sensors_to_lowstate(standing, 1_000_000 * len(seen), lc.motor.mode[:N_JOINTS]).pack())
            time.sleep(0.0002)

    path = hw_profile(base="a1")
    standing = null_sensor_state(load_profile(path).profile)
    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    gains = load_profile(path).profile.gains
    q = np.tile(gains.stand_q_rad, 4)
    try:
        b = _hardware(path, robot.local_address)
        b.lock_joints(q)
        for _ in range(3):
            b.read_state()
            b.write_command(Command.zero(0))
            b.advance()
        time.sleep(0.01)
        held = seen[-1]
        b.lock_joints(None)
        b.write_command(Command.zero(0))
        time.sleep(0.01)
        released = seen[-1]
        b.close()
    finally:
        done.set()
        thread.join()
        robot.close()
    m = held.motor
    assert (m.mode[:N_JOINTS] == MODE_SERVO).all()
    np.testing.assert_allclose(m.kp_nm_per_rad[:N_JOINTS], gains.lock_kp_nm_per_rad, rtol=1e-6)
    np.testing.assert_allclose(m.kd_nm_s_per_rad[:N_JOINTS], gains.lock_kd_nm_s_per_rad, rtol=1e-6)
    np.testing.assert_allclose(m.q_rad[:N_JOINTS], q, atol=1e-6)
    np.testing.assert_array_equal(released.motor.kp_nm_per_rad[:N_JOINTS], 0.0)
