"""The MuJoCo backend: the simulated robot behind the Backend protocol.

Physics runs at the MJCF/profile step (`simulation.physics_dt_s`, 1 kHz or finer); one `advance()` is
control_dt / physics_dt physics steps (a whole number, checked). The joint servo law
tau = tau_ff + kp (q_des − q) + kd (dq_des − dq) is evaluated at every physics step, as the A1's motor
drivers do, then clamped to the actuator range. Sensors are what the robot has: encoders, the IMU
(orientation, gyro, accelerometer at the `imu` site), foot-contact force and wheel speeds.
"""

from __future__ import annotations

import numpy as np

from quadcal.robot import LEG_NAMES, Command, GroundTruth, SceneSpec, SensorState, StartPose
from quadcal.backends.base import ClosingContext
from quadcal.errors import BackendError, InputError
from quadcal.jit import njit
from quadcal.model.builder import MJCF_JOINT_NAMES, load_mujoco
from quadcal.rotations import rpy_to_quat_wxyz
from quadcal.profile import Profile
from quadcal.resources import resolve_model_file

DAMPING_MODE_KD_NM_S_PER_RAD = 3.0  # passive damping of the motors in Unitree's damping mode


class MujocoBackend(ClosingContext):
    """Simulated A1 (with the wheel module when the profile has one)."""

    name = "mujoco"

    def __init__(self, profile: Profile, *, start: StartPose = StartPose(), scene: SceneSpec | None = None):
        import mujoco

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
        self._cmd = c = Command.zero(self.n_wheels)
        # Load the compiled kernels (`quadcal.jit`) now, not in the first tick.
        _servo_ctrl(self.data.qpos, self.data.qvel, self._qadr, self._vadr, self._leg_act, self._wheel_act,
                    self._leg_ctrl_max, self._wheel_ctrl_max, c.tau_joint_nm, c.q_des_rad, c.dq_des_rad_s,
                    c.kp_nm_per_rad, c.kd_nm_s_per_rad, c.tau_wheel_nm, False, self.data.ctrl.copy())
        _robot_contacts(np.zeros((0, 2), np.int32), 0, self._robot_geom, self._foot_of_geom, np.zeros(4, bool))
        self.reset(start)

    # --- set-up -------------------------------------------------------------------------------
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
        mj.mj_forward(self.model, d)

    # --- Backend protocol ---------------------------------------------------------------------
    def read_state(self) -> SensorState:
        d, s = self.data, self._sensor
        return SensorState(
            t_s=float(d.time),
            q_joint_rad=d.qpos[self._qadr].copy(),
            dq_joint_rad_s=d.qvel[self._vadr].copy(),
            tau_joint_nm=d.actuator_force[self._leg_act].copy(),
            imu_quat_wxyz=d.sensordata[s["imu_quat"]].copy(),
            imu_gyro_rad_s=d.sensordata[s["imu_gyro"]].copy(),
            imu_acc_m_s2=d.sensordata[s["imu_acc"]].copy(),
            wheel_speed_rad_s=d.qvel[self._wheel_vadr].copy(),
            foot_force_raw=np.clip(np.rint([d.sensordata[s[f"{leg}_foot_touch"]][0] for leg in LEG_NAMES]),
                                   -32768.0, 32767.0),  # 1 raw unit per N of the touch sensor
        )

    def write_command(self, cmd: Command) -> None:
        self._cmd = cmd

    def advance(self) -> None:
        mj, m, d, c = self._mj, self.model, self.data, self._cmd
        qpos, qvel, ctrl = d.qpos, d.qvel, d.ctrl
        for _ in range(self.substeps):
            _servo_ctrl(qpos, qvel, self._qadr, self._vadr, self._leg_act, self._wheel_act, self._leg_ctrl_max,
                        self._wheel_ctrl_max, c.tau_joint_nm, c.q_des_rad, c.dq_des_rad_s, c.kp_nm_per_rad,
                        c.kd_nm_s_per_rad, c.tau_wheel_nm, c.damping_only, ctrl)
            mj.mj_step(m, d)
        self._truth = None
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
                damping_only: bool, ctrl: np.ndarray) -> None:
    """Actuator controls for one physics step: the servo law τ = τ_ff + kp (q_des − q) + kd (dq_des − dq)
    (damping mode: τ = −kd_damping dq, wheels 0), each clamped to its actuator's range."""
    for j in range(qadr.shape[0]):
        q, dq = qpos[qadr[j]], qvel[vadr[j]]
        if damping_only:
            tau = -DAMPING_MODE_KD_NM_S_PER_RAD * dq
        else:
            tau = tau_ff[j] + kp[j] * (q_des[j] - q) + kd[j] * (dq_des[j] - dq)
        ctrl[leg_act[j]] = min(max(tau, -leg_ctrl_max[j]), leg_ctrl_max[j])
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
