"""The emulator's wire carries the realistic robot model: the LowState bytes, read with a decoder written here from
the A1 layout (FACTS §3: 10-byte header, IMU at 10, 20 × 38-byte motor states at 63, footForce int16[4] at 823),
hold the same quantized encoders, noisy IMU and raw foot sensors as a MuJoCo backend of the same profile and seed
stepped in lockstep under the same commands, to float32 on the wire."""

from __future__ import annotations

import socket
import struct
import threading

import numpy as np

from quadcal.backends.emulator import Emulator, WorldSetup, start_pose
from quadcal.backends.hardware.unitree_lowlevel import LowCmd, command_to_lowcmd, lowcmd_to_command
from quadcal.backends.mujoco_sim import MujocoBackend
from quadcal.robot import Command

SEED = 5
N_PERIODS = 60


def _decode(buf: bytes) -> dict[str, np.ndarray]:
    imu = struct.unpack_from("<4f3f3f", buf, 10)
    motors = [struct.unpack_from("<B4f", buf, 63 + 38 * i) for i in range(12)]
    return {"quat": np.array(imu[0:4], "f4"), "gyro": np.array(imu[4:7], "f4"), "acc": np.array(imu[7:10], "f4"),
            "q": np.array([m[1] for m in motors], "f4"), "dq": np.array([m[2] for m in motors], "f4"),
            "tau": np.array([m[4] for m in motors], "f4"), "foot": np.array(struct.unpack_from("<4h", buf, 823))}


def test_the_wire_carries_the_same_model_values_as_the_mujoco_backend(a1_profile_file) -> None:
    profile = a1_profile_file.profile
    world = WorldSetup(start="stand")
    emulator = Emulator(profile, bind=("127.0.0.1", 0), world=world, sim="realistic", seed=SEED)
    stop = threading.Event()
    server = threading.Thread(target=emulator.serve, args=(stop.is_set,), daemon=True)
    server.start()
    reference = MujocoBackend(profile, sim="realistic", seed=SEED)
    reference.reset(start_pose(profile, world))
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.settimeout(5.0)
    try:
        q_stand = np.tile(profile.gains.stand_q_rad, 4)
        for k in range(N_PERIODS):
            cmd = Command.joint_pd(q_stand, 60.0, 2.0, 0)
            cmd.tau_joint_nm[1] = 2.0 * np.sin(0.1 * k)
            packet = command_to_lowcmd(cmd).pack()
            client.sendto(packet, emulator.local_address)
            wire = _decode(client.recv(2048))
            reference.write_command(lowcmd_to_command(LowCmd.unpack(packet), 0))  # as the wire rounds it
            reference.advance()
            s = reference.read_state()
            np.testing.assert_array_equal(wire["q"], s.q_joint_rad.astype("f4"))
            np.testing.assert_array_equal(wire["dq"], s.dq_joint_rad_s.astype("f4"))
            np.testing.assert_array_equal(wire["tau"], s.tau_joint_nm.astype("f4"))
            np.testing.assert_array_equal(wire["gyro"], s.imu_gyro_rad_s.astype("f4"))
            np.testing.assert_array_equal(wire["acc"], s.imu_acc_m_s2.astype("f4"))
            np.testing.assert_array_equal(wire["quat"], s.imu_quat_wxyz.astype("f4"))
            np.testing.assert_array_equal(wire["foot"], s.foot_force_raw)
        # the model is on: encoder readings on the 4.2e-5 rad grid (to float32), raw foot units, not newtons
        grid = profile.simulation.encoders.position_quantum_rad
        assert np.allclose(s.q_joint_rad / grid, np.round(s.q_joint_rad / grid), atol=1e-6)
        assert np.all(wire["foot"] > 4.0 * 20.0)  # ≥ 4 raw/N on ~30 N per foot
    finally:
        stop.set()
        server.join(5.0)
        emulator.close()
        client.close()
