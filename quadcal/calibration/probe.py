"""What one two-leg probe of the bisection measures, and what it says about the CoM.

The unknown is the trunk-fixed CoM offset δ (base frame): the true CoM is c(q) = c_nom(q) + δ, with c_nom the
model's CoM (no mass_properties correction). Frames: the heading frame has the base's origin and yaw and a
vertical z; R_t = Ry(pitch)·Rx(roll) turns base coordinates into it (IMU roll and pitch).

Tilt (IMU only): with n_b the support line's horizontal normal in the base frame, the +n side has dropped by
−[R n_b]_z; the probe's tilt is its change since the four-foot stance, > 0 when the robot tips toward +n
(thesis Fig. 4.2, "pitch error > 0").

Which way the robot tips is the side of its divergent component of motion (capture point), not of the CoM
alone: on two feet it is an inverted pendulum about the line, d̈ = λ² d with λ² = m g h / I_line, and it tips
toward sign(ξ), ξ = d + ḋ/λ, where d = n·[R_t (c_nom(q) + δ − p_a)]_xy is the CoM's distance beside the line
(p_a a support foot, fixed on the ground) and
    ḋ = n·[R_t (ω × (c − p_a) + J_c q̇ − J_a q̇_a)]_xy
its rate from the gyro and the joint velocities (J_c: CoM Jacobian, J_a: the support foot's Jacobian).
Lifting the feet jolts the body a little, so ξ is taken at the end of the lift. ξ = 0 is a line for δ_xy: to
first order in the tilt, the line through [R_t (p_a − c_nom)]_xy and [R_t (p_b − c_nom)]_xy, moved by
−δ_z [R_t e_z]_xy − (ḋ/λ) n. Intersecting two such lines gives δ_xy (Algorithm 2), corrected for the legs' own
motion, the stance not being exactly level and the jolt of the lift.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.robot import N_JOINTS, SensorState
from quadcal.calibration.lines import Line2D
from quadcal.calibration.stance import StanceKinematics
from quadcal.model.standing import FOOT_RADIUS_M
from quadcal.errors import SolverFailed
from quadcal.model.kinematics import RobotKinematics
from quadcal.rotations import quat_wxyz_to_matrix, quat_wxyz_to_rpy, rpy_to_quat_wxyz
from quadcal.constants import GRAVITY_M_S2



@dataclass(frozen=True)
class ProbeTrace:
    """The tilt toward a probe's line normal (rad, (N,)) against the time since its lift began (s, (N,))."""

    line: str
    iteration: int
    t_s: np.ndarray
    tilt_rad: np.ndarray


@dataclass(frozen=True)
class ProbeState:
    """The sensors at the moment the capture point is judged."""

    q_joint_rad: np.ndarray
    dq_joint_rad_s: np.ndarray
    quat_wxyz: np.ndarray
    gyro_rad_s: np.ndarray

    @staticmethod
    def of(state: SensorState) -> "ProbeState":
        return ProbeState(state.q_joint_rad.copy(), state.dq_joint_rad_s.copy(), state.imu_quat_wxyz.copy(),
                          state.imu_gyro_rad_s.copy())

    @staticmethod
    def mean_of(states: list["ProbeState"], gyro_bias_rad_s: np.ndarray) -> "ProbeState":
        """The mean over a few ticks (the encoders' velocities and the gyro are noisy), gyro bias removed; the
        quaternion is the normalized mean (the ticks are milliseconds apart)."""
        quat = np.mean([s.quat_wxyz for s in states], axis=0)
        return ProbeState(np.mean([s.q_joint_rad for s in states], axis=0),
                          np.mean([s.dq_joint_rad_s for s in states], axis=0), quat / np.linalg.norm(quat),
                          np.mean([s.gyro_rad_s for s in states], axis=0) - gyro_bias_rad_s)


@dataclass(frozen=True)
class GyroAtRest:
    """The noise model of a probe's tilt, from the gyro on four still feet just before the lift.

    Model: each reading is ω + b + σ n (white n, σ per axis); over one probe b is constant (its walk, ~2e-4
    rad/s/√s on the A1's class of IMU, moves it far less than its estimate's error). b̂ is the window's mean, σ
    the pooled sample standard deviation of the x and y axes (any residual body motion only inflates it). The
    tilt integrated from the bias-corrected rate over T s at time step dt then has the standard deviation
        σ_θ = σ √(dt · T + T² / N),
    the white noise's random walk and the bias estimate's error (N readings) carried over T."""

    bias_rad_s: np.ndarray
    noise_std_rad_s: float
    samples: int

    @staticmethod
    def of(gyro_rad_s: np.ndarray) -> "GyroAtRest":
        g = np.asarray(gyro_rad_s, dtype=float)
        if g.shape[0] < 2:
            raise ValueError("GyroAtRest: needs two readings at least")
        return GyroAtRest(g.mean(axis=0), float(np.sqrt(np.mean(g[:, 0:2].var(axis=0, ddof=1)))), g.shape[0])

    def tilt_sigma_rad(self, duration_s: float, dt_s: float) -> float:
        """σ_θ of the class docstring after duration_s."""
        return self.noise_std_rad_s * float(np.sqrt(dt_s * duration_s + duration_s ** 2 / self.samples))


def tilt_rotation(quat_wxyz: np.ndarray) -> np.ndarray:
    """R_t (3, 3): the IMU orientation without its yaw (base → heading frame)."""
    roll, pitch, _ = quat_wxyz_to_rpy(quat_wxyz)
    return quat_wxyz_to_matrix(rpy_to_quat_wxyz(roll, pitch, 0.0))


def drop_toward_rad(quat_wxyz: np.ndarray, normal_base: np.ndarray) -> float:
    """How far the +n side of the body has dropped: −[R n_b]_z ≈ the tilt angle toward n (rad)."""
    n_b = np.array([normal_base[0], normal_base[1], 0.0])
    return float(-(quat_wxyz_to_matrix(quat_wxyz) @ n_b)[2])


def drop_rate_rad_s(quat_wxyz: np.ndarray, gyro_base_rad_s: np.ndarray, normal_base: np.ndarray) -> float:
    """θ̇ = d/dt(−[R n_b]_z) = −[R (ω × n_b)]_z, from the gyro (base frame)."""
    n_b = np.array([normal_base[0], normal_base[1], 0.0])
    return float(-(quat_wxyz_to_matrix(quat_wxyz) @ np.cross(gyro_base_rad_s, n_b))[2])


def support_line_base(p_feet_base_m: np.ndarray, support: tuple[int, int]) -> Line2D:
    """The support line through two feet, in base x-y."""
    return Line2D.through(p_feet_base_m[support[0]], p_feet_base_m[support[1]])


def pendulum_rate(kin: RobotKinematics, q_joint_rad: np.ndarray, feet_base_m: np.ndarray,
                  support: tuple[int, int], com_base_m: np.ndarray) -> float:
    """λ = sqrt(m g h / I_line), I_line = e I_c e + m h², h the CoM height above the support contacts."""
    a, b = feet_base_m[support[0]], feet_base_m[support[1]]
    height = float(com_base_m[2] - 0.5 * (a[2] + b[2]) + FOOT_RADIUS_M)
    e = (b - a) / np.linalg.norm(b - a)
    i_line = float(e @ kin.composite_inertia_base(q_joint_rad) @ e) + kin.mass_kg * height ** 2
    return float(np.sqrt(kin.mass_kg * GRAVITY_M_S2 * height / i_line))


def com_velocity_from_foot(kin: RobotKinematics, state: ProbeState, foot: int) -> np.ndarray:
    """CoM velocity relative to a planted foot, base frame: ω × (c − p_a) + J_c q̇ − J_a q̇_a."""
    import pinocchio as pin

    q = pin.neutral(kin.model)
    q[7:7 + N_JOINTS] = state.q_joint_rad
    j_com = pin.jacobianCenterOfMass(kin.model, kin.data, q)[:, 6:6 + N_JOINTS]
    j_foot = kin.leg_jacobians_base(state.q_joint_rad)[foot]
    legs = slice(3 * foot, 3 * foot + 3)
    c = kin.com_base(state.q_joint_rad)
    p_a = kin.foot_positions_base(state.q_joint_rad)[foot]
    return (np.cross(state.gyro_rad_s, c - p_a) + j_com @ state.dq_joint_rad_s
            - j_foot @ state.dq_joint_rad_s[legs])


def capture_line(kin: RobotKinematics, state: ProbeState, support: tuple[int, int],
                 com_offset_z_m: float = 0.0) -> Line2D:
    """The line of CoM offsets δ_xy with ξ = 0 for this probe state (see module doc)."""
    feet = kin.foot_positions_base(state.q_joint_rad)
    com = kin.com_base(state.q_joint_rad)
    r_t = tilt_rotation(state.quat_wxyz)
    line = Line2D.through(r_t @ (feet[support[0]] - com), r_t @ (feet[support[1]] - com))
    rate = float(line.normal @ (r_t @ com_velocity_from_foot(kin, state, support[0]))[0:2])
    lam = pendulum_rate(kin, state.q_joint_rad, feet, support, com)
    return line.shifted(-com_offset_z_m * r_t[0:2, 2] - (rate / lam) * line.normal)


def com_beside_line(kin: RobotKinematics, q_joint_rad: np.ndarray, com_offset_m: np.ndarray,
                    support: tuple[int, int]) -> tuple[float, float, np.ndarray]:
    """(d, h, n) with the body level: the believed CoM c_nom(q) + δ at d = n·(c − p_a) beside the support line
    and h above its contacts, n the line's normal (base x-y)."""
    feet = kin.foot_positions_base(q_joint_rad)
    a, b = feet[support[0]], feet[support[1]]
    n = support_line_base(feet, support).normal
    c = kin.com_base(q_joint_rad) + com_offset_m
    return float(n @ (c - a)[0:2]), float(c[2] - 0.5 * (a[2] + b[2]) + FOOT_RADIUS_M), n


def balance_offset(stance: StanceKinematics, com_offset_m: np.ndarray, support: tuple[int, int],
                   lifted: tuple[int, int], lift_height_m: float) -> tuple[float, np.ndarray, np.ndarray]:
    """(x_m, four-foot q, lifted q): the support-line offset that puts the believed CoM over the line with the
    other pair lifted and the body level, by secant iterations on d(x_m) = 0 (the model's balance point)."""
    def distance(x_m: float) -> tuple[float, np.ndarray, np.ndarray]:
        feet = stance.feet_for_body_pose(np.array([-x_m, 0.0, 0.0]))
        q_four = stance.solve(feet)
        q_lift = stance.solve(stance.lifted(feet, lifted, lift_height_m), q_four)
        return com_beside_line(stance.kin, q_lift, com_offset_m, support)[0], q_four, q_lift

    x0, x1 = 0.0, 0.01
    d0 = distance(x0)[0]
    for _ in range(10):
        d1, q_four, q_lift = distance(x1)
        if abs(d1) < 1e-7:
            return x1, q_four, q_lift
        if d1 == d0:
            break
        x0, x1, d0 = x1, x1 - d1 * (x1 - x0) / (d1 - d0), d1
    raise SolverFailed("no stance puts the believed CoM over the support line")
