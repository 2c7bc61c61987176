"""JSON schemas of quadcal's own log channels: every field declared, its unit (and frame or order) in its
description, so Foxglove's message-path completion and `log summarize` show what a number means.

Leg arrays are 12 long in the order FR, FL, RR, RL × hip, thigh, calf; foot arrays 4 long in FR, FL, RR, RL;
wheel arrays one per profile wheel in the profile's order. A topic without a declared schema here (an
experiment's own free-form topic) is recorded with PERMISSIVE_SCHEMA.
"""

from __future__ import annotations

from typing import Any

from quadcal.record.writer import PERMISSIVE_SCHEMA

LEGS = "legs FR, FL, RR, RL × hip, thigh, calf"
FEET = "feet FR, FL, RR, RL"


def _field(kind: str, description: str) -> dict[str, Any]:
    if kind == "array":
        return {"type": "array", "items": {"type": "number"}, "description": description}
    return {"type": kind, "description": description}


def schema(title: str, fields: dict[str, tuple[str, str]]) -> dict[str, Any]:
    """An object schema titled `title` from {field: (JSON type or "array" of numbers, description with unit)}."""
    return {"title": title, "type": "object",
            "properties": {name: _field(kind, description) for name, (kind, description) in fields.items()}}


STATE_SCHEMA = schema("quadcal.SensorState", {
    "t_s": ("number", "run time, s"),
    "q_joint_rad": ("array", f"joint angles, rad; {LEGS}"),
    "dq_joint_rad_s": ("array", f"joint velocities, rad/s; {LEGS}"),
    "tau_joint_nm": ("array", f"measured joint torques, N m; {LEGS}"),
    "imu_quat_wxyz": ("array", "IMU attitude, unit quaternion (w, x, y, z), base in world"),
    "imu_gyro_rad_s": ("array", "IMU angular velocity, rad/s, base frame (x, y, z)"),
    "imu_acc_m_s2": ("array", "IMU specific force, m/s², base frame (x, y, z)"),
    "wheel_speed_rad_s": ("array", "reaction wheel speeds, rad/s; one per profile wheel"),
    "foot_force_raw": ("array", "foot contact sensors, raw int16 pressure units (not N; the profile's "
                                f"sensors.foot_force maps them to N); {FEET}")})
COMMAND_SCHEMA = schema("quadcal.Command", {
    "tau_joint_nm": ("array", f"feed-forward joint torques, N m; {LEGS}"),
    "q_des_rad": ("array", f"joint angle targets, rad; {LEGS}"),
    "dq_des_rad_s": ("array", f"joint velocity targets, rad/s; {LEGS}"),
    "kp_nm_per_rad": ("array", f"joint stiffness, N m/rad; {LEGS}"),
    "kd_nm_s_per_rad": ("array", f"joint damping, N m s/rad; {LEGS}"),
    "tau_wheel_nm": ("array", "reaction wheel torque commands, N m; one per profile wheel"),
    "damping_only": ("integer", "1: the safe stop (damping only), 0: normal command")})
TRUTH_SCHEMA = schema("quadcal.GroundTruth", {
    "t_s": ("number", "run time, s"),
    "base_pos_world_m": ("array", "base origin, m, world frame (x, y, z)"),
    "base_quat_wxyz": ("array", "base attitude, unit quaternion (w, x, y, z), base in world"),
    "base_lin_vel_world_m_s": ("array", "base linear velocity, m/s, world frame"),
    "base_ang_vel_base_rad_s": ("array", "base angular velocity, rad/s, base frame"),
    "com_world_m": ("array", "whole-robot centre of mass, m, world frame"),
    "foot_contact": ("array", f"1 where the foot touches anything, else 0; {FEET}"),
    "non_foot_contact": ("integer", "1 when a part other than a foot touches the world"),
    "foot_force_n": ("array", f"true normal contact force on each foot, N; {FEET}")})
MPC_SCHEMA = schema("quadcal.mpc", {
    "status": ("string", "the QP solver's status"),
    "build_ms": ("number", "time to build the QP, ms"),
    "solve_ms": ("number", "time to solve the QP, ms"),
    "fallback": ("boolean", "true when the previous plan was used instead of this solve"),
    "forces_world_n": ("array", f"planned ground reaction forces of the first step, N, world frame; {FEET} × "
                                "(x, y, z)"),
    "wheel_torque_nm": ("array", "planned reaction wheel torques, N m; one per profile wheel")})
_COUNT = "integer"
LINK_SCHEMA = schema("quadcal.link", {
    "sent": (_COUNT, "low-level commands sent, packets"), "received": (_COUNT, "states received, packets"),
    "bad_crc": (_COUNT, "received packets failing their CRC"), "bad_size": (_COUNT, "packets of a wrong size"),
    "lost": (_COUNT, "states missing in the robot's tick sequence"), "late": (_COUNT, "states arriving late"),
    "stale_ticks": (_COUNT, "control ticks without a new state, ticks"),
    "foreign": (_COUNT, "packets from another address"), "tick_jumps": (_COUNT, "jumps of the robot's tick counter"),
    "bad_quaternion": (_COUNT, "states with a non-unit IMU quaternion"),
    "bad_mode": (_COUNT, "states with a motor not in servo mode"),
    "link_fault": ("string", "the link's first fault, empty when none"),
    "behind_ticks": (_COUNT, "control ticks the loop ran behind its deadline, ticks"),
    "state_age_ms": ("number", "age of the newest state, ms"),
    "crc_error_streak": (_COUNT, "consecutive packets failing their CRC"),
    "overruns": (_COUNT, "ticks that overran the control period"),
    "lock_active": (_COUNT, "1 while the joint lock holds the legs"),
    "realtime_priority": (_COUNT, "SCHED_FIFO priority granted, 0 when none"),
    "realtime_refused": ("string", "why real-time scheduling was refused, empty when granted or not asked"),
    "wheel_feedback_age_ms": ("number", "age of the newest wheel feedback, ms"),
    "wheel_errors": (_COUNT, "wheel drive errors reported"),
    "wheel_fault": ("string", "the first wheel drive error, empty when none")})

_DECLARED = {"/mpc": MPC_SCHEMA, "/link": LINK_SCHEMA}


def extra_topic_schema(topic: str) -> tuple[str, dict[str, Any]]:
    """The schema name and schema of a topic the runner records for an experiment or backend."""
    declared = _DECLARED.get(topic)
    if declared is not None:
        return declared["title"], declared
    return f"quadcal{topic.replace('/', '.')}", PERMISSIVE_SCHEMA
