"""Unitree A1 low-level UDP packets (unitree_legged_sdk v3.2/v3.3 `LowCmd`, `LowState`) and their mapping
to quadcal's `Command` / `SensorState`.

Wire structs are packed little-endian (A1 layout, no Go1 `head` field): LowCmd is 730 bytes, LowState 891,
each ending in a `crc32_core` word over the first size//4 - 1 words (bytes 0–723 / 0–883; CRC at 726 / 887).
Arrays in the dataclasses hold the 20 motor slots of the SDK; the A1 uses slots 0–11. After `unpack` they
carry the wire dtypes (float32, uint8, int8, int16); `pack` casts whatever it is given. LowState's `tick` is the
motion controller's clock in microseconds (the SDK's comm.h: "reference real-time from motion controller (unit:
us)"), a u32 that wraps after about 71.6 minutes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from quadcal.robot import Command, SensorState
from quadcal.backends.hardware.crc import crc32_core
from quadcal.errors import BackendError

LOWLEVEL = 0xFF
MODE_SERVO = 0x0A
MODE_DAMPING = 0x00
POS_STOP_F = 2.146e9
VEL_STOP_F = 16000.0
N_MOTOR_SLOTS = 20
LOWCMD_SIZE = 730
LOWSTATE_SIZE = 891
TICK_S = 1e-6  # one LowState tick: the robot's clock counts microseconds
# Used when a damping-only command carries no Kd of its own.
DAMPING_KD_NM_S_PER_RAD = 2.0

# Motor slot of each model joint (model order FR, FL, RR, RL x hip, thigh, calf); the identity on the A1.
MOTOR_OF_JOINT = np.array([0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11])

_HEADER = [("level_flag", "u1"), ("comm_version", "<u2"), ("robot_id", "<u2"), ("sn", "<u4"), ("bandwidth", "u1")]
_MOTOR_CMD_DT = np.dtype([("mode", "u1"), ("q_rad", "<f4"), ("dq_rad_s", "<f4"), ("tau_nm", "<f4"),
                          ("kp_nm_per_rad", "<f4"), ("kd_nm_s_per_rad", "<f4"), ("reserve", "<u4", (3,))])
_MOTOR_STATE_DT = np.dtype([("mode", "u1"), ("q_rad", "<f4"), ("dq_rad_s", "<f4"), ("ddq_rad_s2", "<f4"),
                            ("tau_est_nm", "<f4"), ("q_raw_rad", "<f4"), ("dq_raw_rad_s", "<f4"),
                            ("ddq_raw_rad_s2", "<f4"), ("temperature_c", "i1"), ("reserve", "<u4", (2,))])
_IMU_DT = np.dtype([("quat_wxyz", "<f4", (4,)), ("gyro_rad_s", "<f4", (3,)), ("acc_m_s2", "<f4", (3,)),
                    ("rpy_rad", "<f4", (3,)), ("temperature_c", "i1")])
_LOWCMD_DT = np.dtype(_HEADER + [("motor", _MOTOR_CMD_DT, (N_MOTOR_SLOTS,)), ("led_rgb", "u1", (4, 3)),
                                 ("wireless_remote", "u1", (40,)), ("reserve", "<u4"), ("crc", "<u4")])
_LOWSTATE_DT = np.dtype(_HEADER + [("imu", _IMU_DT), ("motor", _MOTOR_STATE_DT, (N_MOTOR_SLOTS,)),
                                   ("foot_force", "<i2", (4,)), ("foot_force_est", "<i2", (4,)), ("tick", "<u4"),
                                   ("wireless_remote", "u1", (40,)), ("reserve", "<u4"), ("crc", "<u4")])
_HEADER_NAMES = tuple(name for name, _ in _HEADER)
_MOTOR_CMD_NAMES = ("mode", "q_rad", "dq_rad_s", "tau_nm", "kp_nm_per_rad", "kd_nm_s_per_rad")
_MOTOR_STATE_NAMES = ("mode", "q_rad", "dq_rad_s", "ddq_rad_s2", "tau_est_nm", "q_raw_rad", "dq_raw_rad_s",
                      "ddq_raw_rad_s2", "temperature_c")
_IMU_NAMES = ("quat_wxyz", "gyro_rad_s", "acc_m_s2", "rpy_rad", "temperature_c")
_POS_STOP_F32 = np.float32(POS_STOP_F)
_VEL_STOP_F32 = np.float32(VEL_STOP_F)


class BadPacket(BackendError):
    """A received packet of the wrong size or with a wrong checksum."""

    def __init__(self, reason: Literal["size", "crc"], detail: str) -> None:
        super().__init__(f"bad packet ({reason}): {detail}")
        self.reason = reason


def _slots(dtype: str) -> np.ndarray:
    """Zeros for the 20 motor slots."""
    return np.zeros(N_MOTOR_SLOTS, dtype=dtype)


@dataclass
class MotorCmd:
    """Commands for the 20 motor slots, one (20,) array per field."""

    mode: np.ndarray = field(default_factory=lambda: _slots("u1"))
    q_rad: np.ndarray = field(default_factory=lambda: _slots("f4"))
    dq_rad_s: np.ndarray = field(default_factory=lambda: _slots("f4"))
    tau_nm: np.ndarray = field(default_factory=lambda: _slots("f4"))
    kp_nm_per_rad: np.ndarray = field(default_factory=lambda: _slots("f4"))
    kd_nm_s_per_rad: np.ndarray = field(default_factory=lambda: _slots("f4"))


@dataclass
class MotorState:
    """States of the 20 motor slots, one (20,) array per field."""

    mode: np.ndarray = field(default_factory=lambda: _slots("u1"))
    q_rad: np.ndarray = field(default_factory=lambda: _slots("f4"))
    dq_rad_s: np.ndarray = field(default_factory=lambda: _slots("f4"))
    ddq_rad_s2: np.ndarray = field(default_factory=lambda: _slots("f4"))
    tau_est_nm: np.ndarray = field(default_factory=lambda: _slots("f4"))
    q_raw_rad: np.ndarray = field(default_factory=lambda: _slots("f4"))
    dq_raw_rad_s: np.ndarray = field(default_factory=lambda: _slots("f4"))
    ddq_raw_rad_s2: np.ndarray = field(default_factory=lambda: _slots("f4"))
    temperature_c: np.ndarray = field(default_factory=lambda: _slots("i1"))


@dataclass
class Imu:
    """The A1's IMU: quaternion (w, x, y, z), gyro in rad/s, specific force in m/s², roll-pitch-yaw."""

    quat_wxyz: np.ndarray = field(default_factory=lambda: np.array([1, 0, 0, 0], dtype="f4"))
    gyro_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(3, dtype="f4"))
    acc_m_s2: np.ndarray = field(default_factory=lambda: np.zeros(3, dtype="f4"))
    rpy_rad: np.ndarray = field(default_factory=lambda: np.zeros(3, dtype="f4"))
    temperature_c: int = 0


def _crc_span_bytes(size: int) -> int:
    """Bytes covered by the CRC: the first size//4 - 1 whole words, as Unitree computes it."""
    return (size // 4 - 1) * 4


def _check(buf: bytes, size: int, dtype: np.dtype) -> np.ndarray:
    """Check size and CRC of a received packet and view it as a 0-d record."""
    if len(buf) != size:
        raise BadPacket("size", f"{len(buf)} bytes, expected {size}")
    got = int.from_bytes(buf[size - 4:], "little")
    want = crc32_core(bytes(buf[:_crc_span_bytes(size)]))
    if got != want:
        raise BadPacket("crc", f"crc 0x{got:08x}, computed 0x{want:08x}")
    return np.frombuffer(buf, dtype=dtype, count=1).reshape(())


def _seal(rec: np.ndarray) -> bytes:
    """Serialise a record with its CRC (the last 4 bytes) filled in."""
    data = rec.tobytes()
    crc = crc32_core(data[:_crc_span_bytes(len(data))])
    return data[:-4] + crc.to_bytes(4, "little")


def _copy_fields(rec: np.ndarray, names: tuple[str, ...]) -> dict:
    """Own copies of the named array fields of a record."""
    return {name: rec[name].copy() for name in names}


def _header_values(rec: np.ndarray) -> dict:
    """The 10-byte packet header as Python ints."""
    return {name: int(rec[name]) for name in _HEADER_NAMES}


@dataclass
class LowCmd:
    """One low-level command packet (controlling computer -> robot)."""

    motor: MotorCmd = field(default_factory=MotorCmd)
    level_flag: int = LOWLEVEL
    comm_version: int = 0
    robot_id: int = 0
    sn: int = 0
    bandwidth: int = 0
    led_rgb: np.ndarray = field(default_factory=lambda: np.zeros((4, 3), dtype="u1"))
    wireless_remote: np.ndarray = field(default_factory=lambda: np.zeros(40, dtype="u1"))

    def pack(self) -> bytes:
        """The 730-byte wire form, CRC included."""
        rec = np.zeros((), dtype=_LOWCMD_DT)
        for name in _HEADER_NAMES:
            rec[name] = getattr(self, name)
        motors = rec["motor"]
        for name in _MOTOR_CMD_NAMES:
            motors[name] = getattr(self.motor, name)
        rec["led_rgb"] = self.led_rgb
        rec["wireless_remote"] = self.wireless_remote
        return _seal(rec)

    @classmethod
    def unpack(cls, buf: bytes) -> LowCmd:
        """Decode a 730-byte packet; raises BadPacket on a wrong size or CRC."""
        rec = _check(buf, LOWCMD_SIZE, _LOWCMD_DT)
        return cls(motor=MotorCmd(**_copy_fields(rec["motor"], _MOTOR_CMD_NAMES)),
                   led_rgb=rec["led_rgb"].copy(), wireless_remote=rec["wireless_remote"].copy(),
                   **_header_values(rec))


@dataclass
class LowState:
    """One low-level state packet (robot -> controlling computer). `foot_force` is in the sensor's raw units."""

    imu: Imu = field(default_factory=Imu)
    motor: MotorState = field(default_factory=MotorState)
    foot_force: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype="<i2"))
    foot_force_est: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype="<i2"))
    tick: int = 0
    level_flag: int = LOWLEVEL
    comm_version: int = 0
    robot_id: int = 0
    sn: int = 0
    bandwidth: int = 0
    wireless_remote: np.ndarray = field(default_factory=lambda: np.zeros(40, dtype="u1"))

    def pack(self) -> bytes:
        """The 891-byte wire form, CRC included."""
        rec = np.zeros((), dtype=_LOWSTATE_DT)
        for name in _HEADER_NAMES:
            rec[name] = getattr(self, name)
        imu = rec["imu"]
        for name in _IMU_NAMES:
            imu[name] = getattr(self.imu, name)
        motors = rec["motor"]
        for name in _MOTOR_STATE_NAMES:
            motors[name] = getattr(self.motor, name)
        rec["foot_force"] = self.foot_force
        rec["foot_force_est"] = self.foot_force_est
        rec["tick"] = self.tick
        rec["wireless_remote"] = self.wireless_remote
        return _seal(rec)

    @classmethod
    def unpack(cls, buf: bytes) -> LowState:
        """Decode an 891-byte packet; raises BadPacket on a wrong size or CRC."""
        rec = _check(buf, LOWSTATE_SIZE, _LOWSTATE_DT)
        imu_fields = _copy_fields(rec["imu"], _IMU_NAMES)
        imu_fields["temperature_c"] = int(imu_fields["temperature_c"])
        return cls(imu=Imu(**imu_fields), motor=MotorState(**_copy_fields(rec["motor"], _MOTOR_STATE_NAMES)),
                   foot_force=rec["foot_force"].copy(), foot_force_est=rec["foot_force_est"].copy(),
                   tick=int(rec["tick"]), wireless_remote=rec["wireless_remote"].copy(),
                   **_header_values(rec))


def command_to_lowcmd(cmd: Command) -> LowCmd:
    """Map a Command to a LowCmd: servo mode, with the position / velocity term switched off (PosStopF /
    VelStopF) wherever its gain is zero; `damping_only` gives damping mode with Kd (DAMPING_KD_NM_S_PER_RAD
    where the command has none). Wheel torques are not part of this packet."""
    m = MotorCmd()
    j = MOTOR_OF_JOINT
    kp = np.asarray(cmd.kp_nm_per_rad, dtype=float)
    kd = np.asarray(cmd.kd_nm_s_per_rad, dtype=float)
    if cmd.damping_only:
        m.mode[j] = MODE_DAMPING
        m.q_rad[j] = POS_STOP_F
        m.kd_nm_s_per_rad[j] = np.where(kd > 0, kd, DAMPING_KD_NM_S_PER_RAD)
        return LowCmd(motor=m)
    m.mode[j] = MODE_SERVO
    m.q_rad[j] = np.where(kp != 0, cmd.q_des_rad, POS_STOP_F)
    m.dq_rad_s[j] = np.where(kd != 0, cmd.dq_des_rad_s, VEL_STOP_F)
    m.tau_nm[j] = cmd.tau_joint_nm
    m.kp_nm_per_rad[j] = kp
    m.kd_nm_s_per_rad[j] = kd
    return LowCmd(motor=m)


def lowcmd_to_command(lc: LowCmd, n_wheels: int) -> Command:
    """Inverse of `command_to_lowcmd` (for an emulator): a stopped term reads as zero gain and zero target;
    any joint motor out of servo mode makes the whole command damping-only. Wheel torques are zero."""
    m = lc.motor
    j = MOTOR_OF_JOINT
    q = m.q_rad[j].astype(np.float32)
    dq = m.dq_rad_s[j].astype(np.float32)
    pos_on = q != _POS_STOP_F32
    vel_on = dq != _VEL_STOP_F32
    return Command(
        tau_joint_nm=m.tau_nm[j].astype(float),
        q_des_rad=np.where(pos_on, q.astype(float), 0.0),
        dq_des_rad_s=np.where(vel_on, dq.astype(float), 0.0),
        kp_nm_per_rad=np.where(pos_on, m.kp_nm_per_rad[j].astype(float), 0.0),
        kd_nm_s_per_rad=np.where(vel_on, m.kd_nm_s_per_rad[j].astype(float), 0.0),
        tau_wheel_nm=np.zeros(n_wheels),
        damping_only=bool(np.any(m.mode[j] != MODE_SERVO)),
    )


def lowstate_to_sensors(ls: LowState, t_s: float, wheel_speed_rad_s: np.ndarray) -> SensorState:
    """Map a LowState (plus the wheel speeds from CAN) to a SensorState in model joint order."""
    j = MOTOR_OF_JOINT
    m = ls.motor
    return SensorState(
        t_s=t_s,
        q_joint_rad=m.q_rad[j].astype(float),
        dq_joint_rad_s=m.dq_rad_s[j].astype(float),
        tau_joint_nm=m.tau_est_nm[j].astype(float),
        imu_quat_wxyz=ls.imu.quat_wxyz.astype(float),
        imu_gyro_rad_s=ls.imu.gyro_rad_s.astype(float),
        imu_acc_m_s2=ls.imu.acc_m_s2.astype(float),
        wheel_speed_rad_s=np.asarray(wheel_speed_rad_s, dtype=float).copy(),
        foot_force_raw=ls.foot_force.astype(float),
    )


def _rpy_from_quat_wxyz(q: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (Z-Y-X convention) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = (float(v) for v in q)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def sensors_to_lowstate(s: SensorState, tick: int, joint_mode: int | np.ndarray) -> LowState:
    """Inverse of `lowstate_to_sensors` (for an emulator): joint motors in `joint_mode` (one mode, or one per
    joint in model order: the modes the robot was commanded), raw = filtered values, the foot sensors' raw int16
    readings as they are (saturated at the int16 range), roll-pitch-yaw computed from the quaternion."""
    j = MOTOR_OF_JOINT
    m = MotorState()
    m.mode[j] = joint_mode
    m.q_rad[j] = m.q_raw_rad[j] = s.q_joint_rad
    m.dq_rad_s[j] = m.dq_raw_rad_s[j] = s.dq_joint_rad_s
    m.tau_est_nm[j] = s.tau_joint_nm
    imu = Imu(quat_wxyz=np.asarray(s.imu_quat_wxyz, dtype="f4"), gyro_rad_s=np.asarray(s.imu_gyro_rad_s, dtype="f4"),
              acc_m_s2=np.asarray(s.imu_acc_m_s2, dtype="f4"),
              rpy_rad=_rpy_from_quat_wxyz(s.imu_quat_wxyz).astype("f4"))
    info = np.iinfo(np.int16)
    foot = np.clip(s.foot_force_raw, info.min, info.max).astype("<i2")
    return LowState(imu=imu, motor=m, foot_force=foot, tick=tick & 0xFFFFFFFF)
