"""The MuJoCo backend: the simulated robot behind the Backend protocol.

Physics runs at the MJCF/profile step (`simulation.physics_dt_s`, 1 kHz or finer); one `advance()` is
control_dt / physics_dt physics steps (a whole number, checked). The joint servo law
tau = tau_ff + kp (q_des − q) + kd (dq_des − dq) is evaluated at every physics step, as the A1's motor
drivers do (their 10–20 kHz loop is approximated by the physics rate), then clamped to the actuator range.
Sensors are what the robot has: encoders, the IMU (orientation, gyro, accelerometer at the `imu` site), foot
sensors and wheel speeds.

`sim="ideal"` is that and nothing more: exact sensors (the IMU quaternion is the true orientation, foot sensors
read round(F_z) in raw units), instant commands, the MJCF's joints and contacts. `sim="realistic"` puts the
profile's robot model (quadcal.robot_model) in between, drawn from `seed`: noisy, biased, quantized sensors and an
onboard attitude filter, latency, compute time, the motors' torque–speed envelope, strength and friction, the wheel
drivers' current loop, the ground's friction, foot compliance and self-collision.
"""

from __future__ import annotations

import numpy as np

from typing import Any

from quadcal.robot import LEG_NAMES, Command, GroundTruth, SceneSpec, SensorState, StartPose
from quadcal.backends.base import ClosingContext
from quadcal.errors import BackendError, InputError
from quadcal.jit import njit
from quadcal.model.builder import MJCF_JOINT_NAMES, load_mujoco
from quadcal.model.contact import apply_contact_model
from quadcal.robot_model.foot_sensors import INT16_MAX
from quadcal.robot_model.robot_model import RobotModel, TrueReadings
from quadcal.rotations import rpy_to_quat_wxyz
from quadcal.profile import Profile
from quadcal.resources import resolve_model_file

DAMPING_MODE_KD_NM_S_PER_RAD = 3.0  # passive damping of the motors in Unitree's damping mode
SIM_MODES = ("realistic", "ideal")


class MujocoBackend(ClosingContext):
    """Simulated A1 (with the wheel module when the profile has one)."""

    name = "mujoco"

    def __init__(self, profile: Profile, *, start: StartPose = StartPose(), scene: SceneSpec | None = None,
                 sim: str = "ideal", seed: int = 0):
        import mujoco

        if sim not in SIM_MODES:
            raise InputError(f"--sim: expected one of {', '.join(SIM_MODES)}, got {sim!r}")
        self.sim = sim

        self._mj = mujoco
        if scene is None:
            self.model = load_mujoco(profile)
        else:
            self.model = load_mujoco(profile, resolve_model_file(scene.mjcf), scene.geom_overrides)
        self.data = mujoco.MjData(self.model)
        self.physics_dt_s = float(self.model.opt.timestep)
        self.control_dt_s = profile.control.control_dt_s
        ratio = self.control_dt_s / self.physics_dt_s
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise InputError(f"control.control_dt_s {self.control_dt_s:g} is not a whole multiple of "
                             f"simulation.physics_dt_s {self.physics_dt_s:g}")
        self.substeps = int(round(ratio))
        self.n_wheels = len(profile.wheels)
        m = self.model

        def jid(name: str) -> int:
            i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            if i < 0:
                raise BackendError(f"{profile.model.robot_mjcf}: MJCF has no joint '{name}'")
            return i

        legs = [jid(n) for n in MJCF_JOINT_NAMES]
        self._qadr = m.jnt_qposadr[legs].astype(np.intp)
        self._vadr = m.jnt_dofadr[legs].astype(np.intp)
        self._leg_act = np.array([self._actuator_for(j) for j in legs], dtype=np.intp)
        wheels = [jid(w.joint) for w in profile.wheels]
        self._wheel_vadr = m.jnt_dofadr[wheels].astype(int)
        self._wheel_qadr = m.jnt_qposadr[wheels].astype(int)
        self._wheel_act = np.array([self._actuator_for(j) for j in wheels], dtype=np.intp)
        self._leg_ctrl_max = m.actuator_ctrlrange[self._leg_act, 1].copy()
        self._wheel_ctrl_max = m.actuator_ctrlrange[self._wheel_act, 1].copy() if wheels else np.zeros(0)
        self._sensor = {name: self._sensor_slice(name) for name in
                        ["imu_quat", "imu_gyro", "imu_acc"] + [f"{leg}_foot_touch" for leg in LEG_NAMES]}
        # sensordata index of each foot's touch sensor (normal force, N): read by the sensors and the truth
        self._foot_touch_adr = np.array([self._sensor[f"{leg}_foot_touch"].start for leg in LEG_NAMES], dtype=np.intp)
        self._trunk = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "trunk")
        self._foot_bodies = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_foot")
                                      for leg in LEG_NAMES])
        self._lock_eq = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"lock_{n}")
                                  for n in MJCF_JOINT_NAMES])
        self._foot_of_geom = np.full(m.ngeom, -1, dtype=np.intp)  # leg index of each foot geom, −1 elsewhere
        for i, leg in enumerate(LEG_NAMES):
            self._foot_of_geom[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_foot_geom")] = i
        robot_bodies = self._subtree(self._trunk)
        self._robot_geom = np.isin(m.geom_bodyid, list(robot_bodies))
        self.robot_model: RobotModel | None = None
        self._envelope_peak_nm, self._envelope_no_load_rad_s = 0.0, 0.0  # 0: a flat clamp at the actuator range
        if sim == "realistic":
            self._apply_robot_model(profile, seed, legs)
        self._step = 0  # physics steps since reset
        self._state: SensorState | None = None  # this tick's report (read_state is the same until advance)
        self._cmd = c = Command.zero(self.n_wheels)
        # Load the compiled kernels (`quadcal.jit`) now, not in the first tick.
        _servo_ctrl(self.data.qpos, self.data.qvel, self._qadr, self._vadr, self._leg_act, self._wheel_act,
                    self._leg_ctrl_max, self._wheel_ctrl_max, c.tau_joint_nm, c.q_des_rad, c.dq_des_rad_s,
                    c.kp_nm_per_rad, c.kd_nm_s_per_rad, c.tau_wheel_nm, False, 0.0, 0.0, self.data.ctrl.copy())
        _robot_contacts(np.zeros((0, 2), np.int32), 0, self._robot_geom, self._foot_of_geom, np.zeros(4, bool))
        self.reset(start)

    # --- set-up -------------------------------------------------------------------------------
    def _apply_robot_model(self, profile: Profile, seed: int, leg_joints: list[int]) -> None:
        """The realistic plant: contact model, joint friction and rotor inertia, motor strength (as the actuator's
        gear, so the envelope and range clamp the commanded torque and the motor delivers strength × that),
        and the robot model for sensors, timing and wheels."""
        cfg = profile.simulation.robot_model()
        self.robot_model = rm = RobotModel(
            cfg, seed=seed, physics_dt_s=self.physics_dt_s, control_dt_s=self.control_dt_s,
            wheel_torque_max_nm=np.array([w.torque_max_nm for w in profile.wheels]),
            can_bitrate_bps=float(profile.hardware.can_bitrate))
        m, act = self.model, cfg.joint_actuators
        apply_contact_model(m, ground_friction=rm.draw.ground_friction,
                            foot_solref_timeconst_s=cfg.contact.foot_solref_timeconst_s,
                            self_collision=cfg.contact.self_collision)
        dofs = m.jnt_dofadr[leg_joints]
        m.dof_frictionloss[dofs] = act.coulomb_friction_nm
        if act.viscous_friction_nm_s_per_rad is not None:
            m.dof_damping[dofs] = act.viscous_friction_nm_s_per_rad
        if act.armature_kgm2 is not None:
            m.dof_armature[dofs] = act.armature_kgm2
        m.actuator_gear[self._leg_act, 0] = rm.draw.joint_strength_scale
        self._leg_ctrl_max = np.minimum(self._leg_ctrl_max, act.peak_torque_nm)
        if act.no_load_speed_rad_s is not None:
            self._envelope_peak_nm, self._envelope_no_load_rad_s = act.peak_torque_nm, act.no_load_speed_rad_s

    def _actuator_for(self, joint_id: int) -> int:
        m = self.model
        hits = np.flatnonzero((m.actuator_trnid[:, 0] == joint_id) &
                              (m.actuator_trntype == self._mj.mjtTrn.mjTRN_JOINT))
        if len(hits) != 1:
            raise BackendError(f"MJCF joint {self._mj.mj_id2name(m, self._mj.mjtObj.mjOBJ_JOINT, joint_id)} "
                               "needs exactly one motor actuator")
        return int(hits[0])

    def _sensor_slice(self, name: str) -> slice:
        i = self._mj.mj_name2id(self.model, self._mj.mjtObj.mjOBJ_SENSOR, name)
        if i < 0:
            raise BackendError(f"MJCF has no sensor '{name}'")
        adr, dim = int(self.model.sensor_adr[i]), int(self.model.sensor_dim[i])
        return slice(adr, adr + dim)

    def _subtree(self, root: int) -> set[int]:
        out = {root}
        for b in range(self.model.nbody):
            p = b
            while p > 0:
                if p in out:
                    out.add(b)
                    break
                p = int(self.model.body_parentid[p])
        return out

    def reset(self, start: StartPose) -> None:
        """Place the robot at the start pose, at rest, and clear commands, wrenches and locks."""
        mj, d = self._mj, self.data
        mj.mj_resetData(self.model, d)
        d.qpos[0:3] = start.base_pos_world_m
        d.qpos[3:7] = rpy_to_quat_wxyz(*start.base_rpy_rad)
        if start.q_joint_rad is not None:
            d.qpos[self._qadr] = start.q_joint_rad
        d.eq_active[self._lock_eq] = 0
        self._cmd = Command.zero(self.n_wheels)
        self._truth: GroundTruth | None = None
        self._state = None
        self._step = 0
        mj.mj_forward(self.model, d)
        if self.robot_model is not None:
            self.robot_model.reset(self._true_readings(), self._cmd)

    # --- Backend protocol ---------------------------------------------------------------------
    def _true_readings(self) -> TrueReadings:
        d, s = self.data, self._sensor
        return TrueReadings(
            q_joint_rad=d.qpos[self._qadr].copy(),
            dq_joint_rad_s=d.qvel[self._vadr].copy(),
            tau_joint_nm=d.actuator_force[self._leg_act].copy(),
            quat_wxyz=d.sensordata[s["imu_quat"]].copy(),
            gyro_rad_s=d.sensordata[s["imu_gyro"]].copy(),
            acc_m_s2=d.sensordata[s["imu_acc"]].copy(),
            foot_force_n=d.sensordata[self._foot_touch_adr],
            wheel_speed_rad_s=d.qvel[self._wheel_vadr].copy(),
        )

    def read_state(self) -> SensorState:
        """This tick's sensor report (the same object until the next advance or reset)."""
        if self._state is None:
            t_s, rm = float(self.data.time), self.robot_model
            if rm is not None:
                self._state = rm.sense(t_s, rm.delayed() if rm.needs_every_step else self._true_readings())
            else:
                r = self._true_readings()
                self._state = SensorState(
                    t_s=t_s, q_joint_rad=r.q_joint_rad, dq_joint_rad_s=r.dq_joint_rad_s, tau_joint_nm=r.tau_joint_nm,
                    imu_quat_wxyz=r.quat_wxyz, imu_gyro_rad_s=r.gyro_rad_s, imu_acc_m_s2=r.acc_m_s2,
                    wheel_speed_rad_s=r.wheel_speed_rad_s,
                    # round(F_z) in raw units, clipped as the zero foot model clips
                    foot_force_raw=np.clip(np.rint(r.foot_force_n), -INT16_MAX, INT16_MAX) + 0.0)
        return self._state

    def write_command(self, cmd: Command) -> None:
        if self.robot_model is not None:
            self.robot_model.send(cmd, self._step)
        self._cmd = cmd

    def charge_compute(self, compute_s: float) -> float | None:
        """The delay the next command carries for the controller's compute time (None: ideal, no delay)."""
        return None if self.robot_model is None else self.robot_model.charge_compute(compute_s)

    def sim_summary(self) -> dict[str, Any]:
        """`{"sim": "ideal"}`, or the realistic run's seed, drawn values and timing."""
        return {"sim": self.sim} if self.robot_model is None else {"sim": self.sim, **self.robot_model.summary()}

    def advance(self) -> None:
        mj, m, d, rm = self._mj, self.model, self.data, self.robot_model
        qpos, qvel, ctrl = d.qpos, d.qvel, d.ctrl
        peak, no_load = self._envelope_peak_nm, self._envelope_no_load_rad_s
        for _ in range(self.substeps):
            c = self._cmd if rm is None else rm.leg_command(self._step)
            _servo_ctrl(qpos, qvel, self._qadr, self._vadr, self._leg_act, self._wheel_act, self._leg_ctrl_max,
                        self._wheel_ctrl_max, c.tau_joint_nm, c.q_des_rad, c.dq_des_rad_s, c.kp_nm_per_rad,
                        c.kd_nm_s_per_rad, c.tau_wheel_nm, c.damping_only, peak, no_load, ctrl)
            if rm is not None and self.n_wheels:
                ctrl[self._wheel_act] = np.clip(rm.wheel_torque_nm(self._step, qvel[self._wheel_vadr]),
                                                -self._wheel_ctrl_max, self._wheel_ctrl_max)
            mj.mj_step(m, d)
            self._step += 1
            if rm is not None and rm.needs_every_step:
                rm.record(self._true_readings())
        self._truth = None
        self._state = None
        if not np.isfinite(qpos).all():
            raise BackendError("MuJoCo simulation diverged (non-finite state)")

    def close(self) -> None:
        """Nothing to release for a simulation."""

    def truth(self) -> GroundTruth:
        """Ground truth now (computed once per physics state; advance() and reset() invalidate it)."""
        if self._truth is None:
            self._truth = self._compute_truth()
        return self._truth

    def _compute_truth(self) -> GroundTruth:
        d = self.data
        contact = np.zeros(4, dtype=bool)
        non_foot = _robot_contacts(np.ascontiguousarray(d.contact.geom), d.ncon, self._robot_geom, self._foot_of_geom,
                                   contact)
        base_qpos, base_qvel = d.qpos[0:7].copy(), d.qvel[0:6].copy()
        return GroundTruth(
            t_s=float(d.time),
            base_pos_world_m=base_qpos[0:3],
            base_quat_wxyz=base_qpos[3:7],
            base_lin_vel_world_m_s=base_qvel[0:3],
            base_ang_vel_base_rad_s=base_qvel[3:6],
            com_world_m=d.subtree_com[self._trunk].copy(),
            foot_contact=contact,
            non_foot_contact=non_foot,
            foot_pos_world_m=d.xpos[self._foot_bodies].copy(),
            foot_force_n=d.sensordata[self._foot_touch_adr],
        )

    def lock_joints(self, q_joint_rad: np.ndarray | None) -> None:
        """Rigidly hold the leg joints at q (equality constraints); None releases them."""
        if q_joint_rad is None:
            self.data.eq_active[self._lock_eq] = 0
            return
        self.model.eq_data[self._lock_eq, 0] = q_joint_rad
        self.data.eq_active[self._lock_eq] = 1

    def apply_wrench(self, body: str, force_world_n: np.ndarray, torque_world_nm: np.ndarray,
                     point_in_body_m: np.ndarray | None = None) -> None:
        """External wrench on `body` (at a point given in the body frame, default its origin) until changed."""
        mj, d = self._mj, self.data
        b = mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_BODY, body)
        if b < 0:
            raise InputError(f"no body named '{body}' in the model")
        f = np.asarray(force_world_n, dtype=float)
        point = np.zeros(3) if point_in_body_m is None else np.asarray(point_in_body_m, dtype=float)
        p_world = d.xpos[b] + d.xmat[b].reshape(3, 3) @ point
        # xfrc_applied acts at the body's CoM: move the force's line of action there.
        d.xfrc_applied[b, 0:3] = f
        d.xfrc_applied[b, 3:6] = np.asarray(torque_world_nm, dtype=float) + np.cross(p_world - d.xipos[b], f)

    def wheel_angles_rad(self) -> np.ndarray:
        """Wheel rotor angles (encoders), used for kinematics only."""
        return self.data.qpos[self._wheel_qadr].copy()


@njit
def _servo_ctrl(qpos: np.ndarray, qvel: np.ndarray, qadr: np.ndarray, vadr: np.ndarray, leg_act: np.ndarray,
                wheel_act: np.ndarray, leg_ctrl_max: np.ndarray, wheel_ctrl_max: np.ndarray, tau_ff: np.ndarray,
                q_des: np.ndarray, dq_des: np.ndarray, kp: np.ndarray, kd: np.ndarray, tau_wheel: np.ndarray,
                damping_only: bool, peak_nm: float, no_load_rad_s: float, ctrl: np.ndarray) -> None:
    """Actuator controls for one physics step: the servo law τ = τ_ff + kp (q_des − q) + kd (dq_des − dq)
    (damping mode: τ = −kd_damping dq, wheels 0), each clamped to its actuator's range and, when no_load_rad_s > 0,
    to the torque–speed envelope τ ≤ peak·clip(1 − ω/ω₀, 0, 1), τ ≥ −peak·clip(1 + ω/ω₀, 0, 1) (the driving
    direction loses torque with speed, braking keeps up to the peak)."""
    for j in range(qadr.shape[0]):
        q, dq = qpos[qadr[j]], qvel[vadr[j]]
        if damping_only:
            tau = -DAMPING_MODE_KD_NM_S_PER_RAD * dq
        else:
            tau = tau_ff[j] + kp[j] * (q_des[j] - q) + kd[j] * (dq_des[j] - dq)
        hi, lo = leg_ctrl_max[j], -leg_ctrl_max[j]
        if no_load_rad_s > 0.0:
            hi = min(hi, peak_nm * min(max(1.0 - dq / no_load_rad_s, 0.0), 1.0))
            lo = max(lo, -peak_nm * min(max(1.0 + dq / no_load_rad_s, 0.0), 1.0))
        ctrl[leg_act[j]] = min(max(tau, lo), hi)
    for w in range(wheel_act.shape[0]):
        tau = 0.0 if damping_only else tau_wheel[w]
        ctrl[wheel_act[w]] = min(max(tau, -wheel_ctrl_max[w]), wheel_ctrl_max[w])


@njit
def _robot_contacts(geom_pairs: np.ndarray, n_contacts: int, robot_geom: np.ndarray, foot_of_geom: np.ndarray,
                    foot_contact_out: np.ndarray) -> bool:
    """Contacts between the robot and the world: marks the feet touching in foot_contact_out, and returns
    whether any other robot geom touches the world. Robot–robot contacts are not counted."""
    non_foot = False
    for k in range(n_contacts):
        for a, b in ((geom_pairs[k, 0], geom_pairs[k, 1]), (geom_pairs[k, 1], geom_pairs[k, 0])):
            if robot_geom[a] and not robot_geom[b]:
                if foot_of_geom[a] >= 0:
                    foot_contact_out[foot_of_geom[a]] = True
                else:
                    non_foot = True
    return non_foot
