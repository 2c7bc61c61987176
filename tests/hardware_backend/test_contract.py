"""The Backend contract on the FakeBackend, MuJoCo and the hardware backend over the emulator, with each one's
capabilities; what the hardware backend sends before the first state and when no state comes; pushes and the
joint-lock hold through the runner."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest

from quadcal.robot import N_JOINTS, Command, GroundTruth, SensorState, StartPose
from quadcal.backends.base import Backend, RobotLink, Simulator
from quadcal.backends.fake import JOINT_INERTIA_KGM2, FakeBackend
from quadcal.backends.hardware.backend import OPEN_TIMEOUT_S, HardwareBackend
from quadcal.backends.hardware.udp_link import UdpRobotEndpoint
from quadcal.backends.hardware.unitree_lowlevel import MODE_DAMPING, MODE_SERVO, LowCmd, LowState
from quadcal.backends.mujoco_sim import MujocoBackend
from quadcal.cli.common import HardwareOptions, with_hardware_addresses
from quadcal.errors import BackendError, InputError
from quadcal.experiments.base import Experiment
from quadcal.experiments.run_mpc import RunMpc, RunMpcParams
from quadcal.experiments.runner import run_experiment
from quadcal.profile import load_profile

TICKS = 20


def _hardware(profile_path, robot: tuple[str, int], can=("udp_multicast", None)) -> HardwareBackend:
    pf = with_hardware_addresses(load_profile(profile_path), HardwareOptions(robot=robot, can=can))
    return HardwareBackend(pf.profile)


CAPABILITIES = {"fake": (False, False), "mujoco": (True, False), "hardware": (False, True)}  # Simulator, RobotLink


@pytest.fixture(params=["fake", "mujoco", "hardware"])
def backend(request, hw_profile, emulator):
    path = hw_profile()
    profile = load_profile(path).profile
    stand = tuple(np.tile(profile.gains.stand_q_rad, 4))
    if request.param == "fake":
        b = FakeBackend(profile, start=StartPose(q_joint_rad=stand))
    elif request.param == "mujoco":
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
    # robot time, in whole ticks: one a command; on the emulator one more when a handshake command's answer came
    # later than the period the open waits for it (a loaded test host), and that answer ticked its clock too
    extra = 1 if backend.name == "hardware" else 0
    assert 0 < periods <= TICKS + extra + 1e-6 and abs(periods - round(periods)) < 1e-6
    assert np.allclose(s.q_joint_rad, s0.q_joint_rad, atol=0.05)
    assert isinstance(backend, Backend)
    assert (isinstance(backend, Simulator), isinstance(backend, RobotLink)) == CAPABILITIES[backend.name]
    if isinstance(backend, Simulator):
        assert isinstance(backend.truth(), GroundTruth)
    with backend as same:
        assert same is backend
    backend.close()  # a second close does nothing


def test_fake_joint_follows_the_servo_law_by_semi_implicit_euler(hw_profile):
    """One period from rest at q = 0 under kp = 10, τ_ff = 0.5: τ = 0.5 + 10 (q_des − 0), dq = τ/I dt, q = dq dt."""
    profile = load_profile(hw_profile()).profile
    b = FakeBackend(profile, start=StartPose(q_joint_rad=tuple(np.zeros(N_JOINTS))))
    cmd = Command.joint_pd(np.full(N_JOINTS, 0.01), 10.0, 0.0, b.n_wheels)
    cmd.tau_joint_nm[:] = 0.5
    b.write_command(cmd)
    b.advance()
    s = b.read_state()
    dt = profile.control.control_dt_s
    tau = 0.5 + 10.0 * 0.01
    np.testing.assert_allclose(s.tau_joint_nm, tau, rtol=1e-12)
    np.testing.assert_allclose(s.dq_joint_rad_s, tau / JOINT_INERTIA_KGM2 * dt, rtol=1e-12)
    np.testing.assert_allclose(s.q_joint_rad, tau / JOINT_INERTIA_KGM2 * dt * dt, rtol=1e-12)
    assert s.t_s == dt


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


def test_pushes_need_a_simulator(hw_profile, tmp_path):
    """A push on a backend that is not a Simulator is refused before the run starts, and the backend closed."""
    pf = load_profile(hw_profile())
    b = FakeBackend(pf.profile)
    params = RunMpcParams(duration_s=2.0, push_n=50.0, push_at_s=1.5)
    with pytest.raises(InputError, match="--push-n: pushes need a simulator"):
        run_experiment(RunMpc(params), b, pf, params, tmp_path / "run", command_line="test")
    assert b.closed and not (tmp_path / "run").exists()


class _LockAndLetGo(Experiment):
    """Locks the joints at q in setup and commands nothing on the legs (zero gains, zero torque)."""

    name = "lock"
    max_duration_s = 0.01

    def __init__(self, q):
        self.q = q

    def setup(self, ctx):
        ctx.lock_joints(self.q)

    def step(self, ctx, state):
        return Command.zero(ctx.backend.n_wheels)


class _Spy(FakeBackend):
    def __init__(self, profile):
        super().__init__(profile)
        self.sent: list[Command] = []

    def write_command(self, cmd):
        self.sent.append(cmd)
        super().write_command(cmd)


def test_the_runner_holds_locked_joints_with_the_lock_gains(hw_profile, tmp_path):
    """ctx.lock_joints(q): a command that leaves the legs free goes out as the hold at q with the profile's lock
    gains (through the safety layer); the run's safe stop is still damping."""
    pf = load_profile(hw_profile(base="a1"))
    gains = pf.profile.gains
    q = np.tile(gains.stand_q_rad, 4) + 0.01
    b = _Spy(pf.profile)
    run_experiment(_LockAndLetGo(q), b, pf, {"seed": 0}, tmp_path / "run", command_line="test")
    held, last = b.sent[-2], b.sent[-1]
    np.testing.assert_array_equal(held.kp_nm_per_rad, gains.lock_kp_nm_per_rad)
    np.testing.assert_array_equal(held.kd_nm_s_per_rad, gains.lock_kd_nm_s_per_rad)
    np.testing.assert_array_equal(held.q_des_rad, q)
    assert last.damping_only and len(b.sent) == 10 + 1  # 10 ticks of 1 ms, then the safe stop
