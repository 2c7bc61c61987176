"""Locomotion controller (thesis Fig. 2.1): gait scheduler, convex MPC for the stance feet (and wheels),
Raibert footholds and task-space PD for the swing feet, from the state estimator's view of the robot.

Joint torques: `leg_torques` (stance −Jᵀ Rᵀ f, eq. 2.18; swing eq. 2.21 on the Bezier reference toward the
eq. 2.20 foothold).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadcal.robot import Command, SensorState
from quadcal.control.contact_force import ContactForces
from quadcal.control.convex_mpc import ConvexMpc, MpcConfig, MpcInput, MpcResult, WheelModel
from quadcal.control.estimator import ACCEL_NOISE_M_S2, BodyEstimate, LegImuEstimator
from quadcal.control.gait import GaitScheduler
from quadcal.control.wheel_hold import wheel_hold_torque_nm
from quadcal.control.leg_torques import leg_torques
from quadcal.control.line_support import LineSupport, keep_feet_apart, line_com_reference_y, line_foothold_y
from quadcal.control.swing import foothold_world
from quadcal.model.kinematics import RobotKinematics
from quadcal.jit import njit
from quadcal.profile import Gait, Profile
from quadcal.rotations import cross

HIP_OFFSET_X_M = 0.1805  # hip joints ahead of (behind) the base origin
HIP_OFFSET_Y_M = 0.047 + 0.0838  # hip joint + thigh offset: where a foot sits under its hip
SWING_JOINT_KD_NM_S_PER_RAD = 0.5


def mpc_config(profile: Profile, kin: RobotKinematics, q_stand: np.ndarray, use_wheels: bool) -> MpcConfig:
    """The convex MPC's model and weights from the profile (inertia about the CoM in the stand pose)."""
    s = profile.mpc
    wheel = None
    q_w: list[float] = []
    if use_wheels and profile.wheels:
        wheel = WheelModel(axes_in_base=np.array([w.axis_in_base for w in profile.wheels]),
                           torque_max_nm=min(w.torque_max_nm for w in profile.wheels),
                           momentum_max_nms=np.array([w.momentum_max_nms for w in profile.wheels]))
        q_w = [s.q_wheel_momentum] * len(profile.wheels)
    return MpcConfig(horizon=s.horizon, dt_s=s.dt_s, mass_kg=kin.mass_kg,
                     inertia_base_kgm2=kin.composite_inertia_base(q_stand), mu=profile.control.friction_mu,
                     fz_min_n=s.fz_min_n, fz_max_n=s.fz_max_n,
                     q_weights=np.r_[s.q_rpy, s.q_com_m, s.q_ang_vel, s.q_lin_vel, q_w],
                     r_force=s.r_force, r_wheel_torque=s.r_wheel_torque, wheel=wheel,
                     k_phi_rad_per_nms=s.k_phi_rad_per_nms if wheel is not None else 0.0, solver=s.solver)


@njit
def _swing_targets(stance: np.ndarray, swing_progress: np.ndarray, swing_duration_s: float, stance_duration_s: float,
                   dt_s: float, feet_world_m: np.ndarray, base_pos_world_m: np.ndarray, hips_yaw_frame_m: np.ndarray,
                   rot_yaw: np.ndarray, com_vel_world_m_s: np.ndarray, v_des_world_m_s: np.ndarray, ground_z_m: float,
                   touchdown_depth_m: float, swing_start_world_m: np.ndarray, hips_world_out: np.ndarray,
                   target_out: np.ndarray) -> float:
    """One tick of the swing bookkeeping; returns the new ground height.

    Ground height: low-pass (1 % per tick) toward the mean stance-foot height. A foot lifting off (within 1.5
    ticks of its swing start) starts its swing where it is. Hips on the ground: p + R_z h_i (h_i from
    `_hips_on_ground_yaw_frame`); footholds by eq. 2.20 (`foothold_world`) touchdown_depth_m below the ground.
    """
    n_stance, z_sum = 0, 0.0
    for leg in range(4):
        if stance[leg]:
            n_stance += 1
            z_sum += feet_world_m[leg, 2]
        elif swing_progress[leg] * swing_duration_s < dt_s * 1.5:
            swing_start_world_m[leg] = feet_world_m[leg]
        hips_world_out[leg] = base_pos_world_m + rot_yaw @ hips_yaw_frame_m[leg]
    if n_stance:
        ground_z_m += 0.01 * (z_sum / n_stance - ground_z_m)
    target_out[:, :] = foothold_world(hips_world_out, com_vel_world_m_s, v_des_world_m_s, stance_duration_s)
    target_out[:, 2] = ground_z_m - touchdown_depth_m
    return ground_z_m


def _hips_on_ground_yaw_frame(gait: Gait) -> np.ndarray:
    """(4, 3) offsets from the base origin, in the yaw frame, of where each foot would sit under its hip
    (height 0: the foothold's height comes from the ground estimate; narrow gaits: at foot_lateral_m), the
    right feet foot_stagger_m ahead of their hips and the left feet as far behind, the front feet foot_spread_m
    further ahead and the rear feet as far further behind."""
    lateral = HIP_OFFSET_Y_M if gait.foot_lateral_m is None else gait.foot_lateral_m
    front, rear = HIP_OFFSET_X_M + gait.foot_spread_m, -HIP_OFFSET_X_M - gait.foot_spread_m
    st = gait.foot_stagger_m
    return np.array([[front + st, -lateral, 0.0], [front - st, lateral, 0.0], [rear + st, -lateral, 0.0],
                     [rear - st, lateral, 0.0]])


@dataclass(frozen=True)
class VelocityCommand:
    """Desired body velocity in the yaw frame: forward vx, lateral vy (m/s), yaw rate wz (rad/s)."""

    vx_m_s: float = 0.0
    vy_m_s: float = 0.0
    wz_rad_s: float = 0.0


@dataclass
class LocomotionInfo:
    estimate: BodyEstimate
    mpc: MpcResult
    stance: np.ndarray
    foot_des_world_m: np.ndarray
    com_world_m: np.ndarray          # (3,) the CoM the MPC used (belief + com_correction_base_m)
    com_vel_world_m_s: np.ndarray
    mpc_solved: bool  # the MPC ran this tick (else `mpc` is the newest earlier result)


def mpc_ticks(rate_hz: float, control_dt_s: float) -> int:
    """Control ticks between MPC solves for `rate_hz` solves per second (at least 1: every tick)."""
    return max(1, int(round(1.0 / (rate_hz * control_dt_s))))


class LocomotionController:
    """A Controller (quadcal.control.controller): compute(state, t) → (Command, LocomotionInfo) toward the
    velocity of `set_velocity`; the MPC runs every `mpc_every` ticks (1 = every tick; default: the profile's
    `mpc.rate_hz`, rounded to whole ticks). `reset` latches the
    estimator at the base position of `set_start_position` (the world origin until set; the sensors do not
    measure it)."""

    def __init__(self, profile: Profile, control_dt_s: float, *, use_wheels: bool, mpc_every: int | None = None,
                 kin: RobotKinematics | None = None, contact_threshold_n: float | None = None,
                 contact_settle_s: float = 0.0, accel_noise_m_s2: float = ACCEL_NOISE_M_S2,
                 foot_roll_radius_m: float = 0.0):
        """contact_threshold_n: when set, the estimator counts a scheduled stance foot as standing only once its
        vertical contact force (`contact_forces`, quadcal.control.contact_force) has exceeded this for
        contact_settle_s (so a late touchdown and the slide of its impact are not taken as leg odometry).
        accel_noise_m_s2, foot_roll_radius_m: the estimator's accelerometer process noise and rolling-foot radius
        (LegImuEstimator)."""
        self.profile = profile
        self.kin = kin or RobotKinematics(profile)
        self.dt = control_dt_s
        self.q_stand = np.tile(profile.gains.stand_q_rad, 4)
        self.use_wheels = use_wheels and bool(profile.wheels)
        self.n_wheels = len(profile.wheels)
        self.mpc = ConvexMpc(mpc_config(profile, self.kin, self.q_stand, self.use_wheels))
        self.mpc_every = mpc_ticks(profile.mpc.rate_hz, control_dt_s) if mpc_every is None else max(1, int(mpc_every))
        self.estimator = LegImuEstimator(self.kin, control_dt_s, accel_noise_m_s2=accel_noise_m_s2,
                                         foot_roll_radius_m=foot_roll_radius_m)
        self.contact_threshold_n = contact_threshold_n
        self.contact_forces = ContactForces(profile, self.kin) if contact_threshold_n is not None else None
        self.contact_settle_s = contact_settle_s
        self._loaded_s = np.zeros(4)
        self.kp = np.asarray(profile.gains.swing_kp_n_per_m, float)
        self.kd = np.asarray(profile.gains.swing_kd_n_s_per_m, float)
        self.spin = np.array([w.spin_inertia_kgm2 for w in profile.wheels])
        self._roll_axis_x = np.array([w.axis_in_base[0] for w in profile.wheels])  # ρ_x = Σ_j W_jx ρ_j
        self.gait_name = "stand"
        self.scheduler = GaitScheduler(profile.gaits["stand"])
        self._hips_yaw_frame = _hips_on_ground_yaw_frame(self.gait)
        self._gait_t0 = 0.0
        self.line: LineSupport | None = None  # narrow gaits on a beam: footholds and CoM on its line
        self.com_correction_base_m = np.zeros(3)  # added to the model's CoM (e.g. an online estimate of its error)
        self._tick = 0
        self._velocity = VelocityCommand()
        self._start_pos_world_m = np.zeros(3)
        self._last_mpc: MpcResult | None = None
        self._yaw_des = 0.0
        self._swing_start = np.zeros((4, 3))
        self._foot_target = np.zeros((4, 3))
        n = profile.mpc.horizon
        self._steps_dt = profile.mpc.dt_s * np.arange(1, n + 1)[:, None]  # (N, 1): t of x_1 … x_N
        self._warm_up()

    def _warm_up(self) -> None:
        """Load the compiled kernels (`quadcal.jit`) so the first tick costs what every tick costs."""
        legs, three = np.zeros((4, 3)), np.zeros(3)
        _swing_targets(np.ones(4, bool), np.zeros(4), 0.1, 0.1, self.dt, legs, three, legs, np.eye(3), three, three,
                       0.0, 0.0, legs.copy(), legs.copy(), legs.copy())
        leg_torques(np.ones(4, bool), legs, legs, 0.0, np.zeros(4), 1.0, np.eye(3), three, three, three,
                    np.zeros((4, 3, 3)), legs, legs, legs, self.kp, self.kd, legs, np.empty(12), np.empty((4, 3)))

    # --- set-up --------------------------------------------------------------------------------
    def set_start_position(self, base_pos_world_m: np.ndarray) -> None:
        """Where the base stands (world) at the next `reset`."""
        self._start_pos_world_m = np.asarray(base_pos_world_m, float)

    def reset(self, state: SensorState) -> None:
        self.estimator.reset(state, self._start_pos_world_m)
        est = self.estimator.update(state, np.ones(4, dtype=bool))
        self._yaw_des = float(est.rpy_rad[2])
        self._swing_start = est.feet_world_m.copy()
        self._foot_target = est.feet_world_m.copy()
        self._ground_z = float(est.feet_world_m[:, 2].mean())
        self.mpc.reset()

    def set_gait(self, name: str, t_s: float) -> None:
        """Switch gait; the new gait's counter starts now."""
        self.gait_name = name
        self.scheduler = GaitScheduler(self.profile.gaits[name])
        self._hips_yaw_frame = _hips_on_ground_yaw_frame(self.gait)
        self._gait_t0 = t_s

    @property
    def gait(self) -> Gait:
        return self.scheduler.gait

    def set_velocity(self, cmd_vel: VelocityCommand) -> None:
        """The body velocity `compute` tracks from now on."""
        self._velocity = cmd_vel

    # --- one tick -------------------------------------------------------------------------------
    def compute(self, state: SensorState, t_s: float) -> tuple[Command, LocomotionInfo]:
        cmd_vel = self._velocity
        tg = t_s - self._gait_t0
        phase = self.scheduler.at(tg)
        est = self.estimator.update(state, self._odometry_feet(state, phase.stance))
        rot, yaw = est.rot_base_to_world, float(est.rpy_rad[2])
        self._yaw_des += cmd_vel.wz_rad_s * self.dt
        c, s = math.cos(yaw), math.sin(yaw)
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # R_z(ψ): yaw frame → world
        v_des_world = np.array([c * cmd_vel.vx_m_s - s * cmd_vel.vy_m_s, s * cmd_vel.vx_m_s + c * cmd_vel.vy_m_s, 0.0])
        com_base = est.com_base_m + self.com_correction_base_m
        com_rel_world = rot @ com_base
        com_world = est.pos_world_m + com_rel_world
        com_vel_world = est.vel_world_m_s + cross(est.ang_vel_world_rad_s, com_rel_world)
        hips_world, target = np.empty((4, 3)), np.empty((4, 3))
        self._ground_z = _swing_targets(phase.stance, phase.swing_progress, phase.swing_duration_s,
                                        phase.stance_duration_s, self.dt, est.feet_world_m, est.pos_world_m,
                                        self._hips_yaw_frame, rz, com_vel_world, v_des_world, self._ground_z,
                                        self.gait.touchdown_depth_m, self._swing_start, hips_world, target)
        rho = self.spin * state.wheel_speed_rad_s if self.use_wheels else np.zeros(0)
        line = self.line
        if line is not None:
            target[:, 1] = line_foothold_y(target[:, 1], hips_world[:, 1], line.y_world_m, line.half_width_m,
                                           line.k_momentum_m_per_nms, self._roll_momentum(rho))
            if line.min_gap_m > 0.0:
                along = np.array([1.0 if c >= 0.0 else -1.0, 0.0, 0.0])  # the line (world x), facing the heading
                target = keep_feet_apart(target, est.feet_world_m, phase.stance, along, line.min_gap_m)
        swing = ~phase.stance
        self._foot_target[swing] = target[swing]
        last = self._last_mpc
        solve_now = last is None or self._tick % self.mpc_every == 0
        mpc_res = (self._mpc_step(est, phase.stance, tg, com_world, com_vel_world, v_des_world, cmd_vel, rho,
                                  float(com_base[2])) if last is None or solve_now else last)
        tau, foot_des = np.empty(12), np.empty((4, 3))
        leg_torques(phase.stance, self._swing_start, self._foot_target, self.gait.swing_height_m,
                    phase.swing_progress, phase.swing_duration_s, rot, est.pos_world_m, est.vel_world_m_s,
                    est.ang_vel_base_rad_s, est.leg_jacobians_base, est.feet_base_m, est.feet_vel_base_m_s,
                    est.feet_world_m, self.kp, self.kd, mpc_res.forces_world_n, tau, foot_des)
        if not self.n_wheels:
            tau_wheel = np.zeros(0)
        elif self.use_wheels:
            tau_wheel = mpc_res.wheel_torque_nm.copy()
        else:
            tau_wheel = wheel_hold_torque_nm(state.wheel_speed_rad_s)
        cmd = Command(tau_joint_nm=tau, q_des_rad=state.q_joint_rad.copy(), dq_des_rad_s=np.zeros(12),
                      kp_nm_per_rad=np.zeros(12), kd_nm_s_per_rad=np.repeat(swing * SWING_JOINT_KD_NM_S_PER_RAD, 3),
                      tau_wheel_nm=tau_wheel)
        self._tick += 1
        return cmd, LocomotionInfo(est, mpc_res, phase.stance.copy(), foot_des, com_world, com_vel_world, solve_now)

    def _odometry_feet(self, state: SensorState, stance: np.ndarray) -> np.ndarray:
        """The feet the estimator treats as fixed on the ground: scheduled stance, and (with a contact threshold)
        loaded above it for at least contact_settle_s."""
        if self.contact_threshold_n is None or self.contact_forces is None:
            return stance
        loaded = stance & (self.contact_forces.vertical_n(state) > self.contact_threshold_n)
        self._loaded_s = np.where(loaded, self._loaded_s + self.dt, 0.0)
        return loaded & (self._loaded_s >= self.contact_settle_s)

    def _roll_momentum(self, wheel_momentum_nms: np.ndarray) -> float:
        """ρ_x: wheel momentum about the base x axis (0 without wheels)."""
        if not self.use_wheels:
            return 0.0
        return float(self._roll_axis_x @ wheel_momentum_nms)

    def _mpc_step(self, est: BodyEstimate, stance: np.ndarray, tg: float, com_world: np.ndarray,
                  com_vel_world: np.ndarray, v_des_world: np.ndarray, cmd_vel: VelocityCommand,
                  wheel_momentum_nms: np.ndarray, com_base_z_m: float) -> MpcResult:
        s = self.profile.mpc
        n, steps_dt = s.horizon, self._steps_dt
        schedule = self.scheduler.contact_schedule(tg, n, s.dt_s)
        schedule[0] = stance
        com_path = com_world + steps_dt * v_des_world  # at x_1 … x_N
        ref_com = com_path.copy()
        ref_com[:, 2] = self._ground_z + s.body_height_m + com_base_z_m
        if self.line is not None:
            height = float(com_world[2] - np.mean(est.feet_world_m[:, 2]))
            ref_com[:, 1] = line_com_reference_y(self.line.y_world_m, height, s.k_phi_rad_per_nms,
                                                 self._roll_momentum(wheel_momentum_nms))
        ref_rpy = np.zeros((n, 3))
        ref_rpy[:, 2] = self._yaw_des + steps_dt[:, 0] * cmd_vel.wz_rad_s
        ref_w = np.zeros((n, 3))
        ref_w[:, 2] = cmd_vel.wz_rad_s
        ref_v = np.empty((n, 3))
        ref_v[:] = v_des_world
        # Feet over the horizon: stance feet stay, swing feet land on their targets.
        feet = np.where(stance[:, None], est.feet_world_m, self._foot_target)
        feet_rel = feet[None, :, :] - (com_path - s.dt_s * v_des_world)[:, None, :]  # CoM at x_0 … x_{N−1}
        inp = MpcInput(rpy_rad=est.rpy_rad, com_world_m=com_world, ang_vel_world_rad_s=est.ang_vel_world_rad_s,
                       lin_vel_world_m_s=com_vel_world, wheel_momentum_nms=wheel_momentum_nms,
                       feet_rel_com_world_m=feet_rel, contact_schedule=schedule, ref_rpy_rad=ref_rpy,
                       ref_com_world_m=ref_com, ref_ang_vel_world=ref_w, ref_lin_vel_world=ref_v)
        res = self.mpc.solve(inp)
        self._last_mpc = res
        return res
