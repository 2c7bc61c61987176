"""What CI-MPC sees of the full robot: centroidal configurations from the robot's own sensors.

The leg + IMU estimator gives the base pose and velocity (world) and the feet, odometry from the loaded feet:
those whose vertical contact force (quadcal.control.contact_force) exceeds a threshold and, once a plan is in
force, that the plan loads too (its predicted vertical contact force over the threshold). The gate is the
contact-implicit counterpart of a gait schedule: the joint-torque force estimate subtracts the belief model's
joint damping b q̇, so where the robot's damping differs (the MJCF's b = 1 N·m·s/rad against the A1's 0.01 on
the realistic robot) a swinging leg, at q̇ up to 10 rad/s, reads tens of newtons; counted as standing, it
drags the odometry (and the height) with it.

The centroidal body is the whole robot's CoM c = p + R c_b(q_joint) with ċ ≈ v + ω × R c_b (the joint-motion
part of ċ is left out), oriented as the base; its feet are the foot-sphere centres, with
ṗ_i = v + R (ω_b × p_i,b + J_i q̇_i).

Frames: the centroidal world is the robot's world lowered by the foot radius r along z, so that a foot
centre resting on a surface is at signed distance 0 from the reference's contact surfaces:
p_world = p_centroidal + o with o = (0, 0, r + d).

Terrain-referenced height d: leg odometry drifts in z (each touchdown latches a foot where the drifting
estimate puts it), while contact-implicit MPC needs heights relative to its contact surfaces. The loaded
feet that are within 3 cm of a floor-like surface of the reference's
environment (normal within 25° of vertical) measure the drift as their mean signed distance
d = mean_i φ_floor(p_i − r e_z); the estimate is shifted by −d (d held while no foot qualifies). The
planar position is left to the estimator.

The measured pair for the policy is (q_prev, q_now) = (q − h q̇, q) (`quadcal.cimpc.state`).

The legs' own torques for eq. 3.32 come from the belief model (Pinocchio) at the measured joints and
orientation: g(q), the joint rows of the generalized gravity (base held). The joint damping is not cancelled:
cancelling a b the robot does not have is positive velocity feedback (b_belief − b_robot) q̇; with the MJCF's
b = 1 on an A1 of 0.01 it drives swing legs to the motors' no-load speed within 0.1 s. Left in, the robot's
own damping only dissipates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.robot import SensorState
from quadcal.cimpc.force_tracking import foot_velocities_world
from quadcal.cimpc.model import N_FEET
from quadcal.cimpc.state import configuration, previous_configuration
from quadcal.cimpc.surfaces import Environment
from quadcal.control.contact_force import ContactForces
from quadcal.control.estimator import BodyEstimate, LegImuEstimator
from quadcal.model.standing import FOOT_RADIUS_M
from quadcal.model.kinematics import RobotKinematics

LOADED_FOOT_FORCE_N = 5.0
FLOOR_NORMAL_MIN_Z = 0.9
FLOOR_DISTANCE_MAX_M = 0.03


@dataclass(frozen=True)
class CentroidalView:
    """One tick's view: the estimate, feet velocities (4, 3, world), loaded feet (4), the offset
    o (3) with p_world = p_centroidal + o, the policy's pair (q_prev, q_now) (18 each) and the legs'
    own torques g(q) (12)."""

    estimate: BodyEstimate
    feet_vel_world_m_s: np.ndarray
    loaded: np.ndarray
    offset_world_m: np.ndarray
    q_prev: np.ndarray
    q_now: np.ndarray
    leg_gravity_nm: np.ndarray


class CentroidalObserver:
    """Sensors → centroidal configurations, for a reference's environment and time step h; the feet's contact
    forces in newtons from `contact_forces`."""

    def __init__(self, kin: RobotKinematics, control_dt_s: float, env: Environment, step_s: float,
                 contact_forces: ContactForces, foot_radius_m: float = FOOT_RADIUS_M,
                 loaded_force_n: float = LOADED_FOOT_FORCE_N) -> None:
        import pinocchio

        self._pin = pinocchio
        self.kin = kin
        self.estimator = LegImuEstimator(kin, control_dt_s)
        self.step_s = step_s
        self.foot_radius_m = foot_radius_m
        self.loaded_force_n = loaded_force_n
        self.contact_forces = contact_forces
        self._floors = [[c.surface for c in env.contacts
                         if c.foot == i and c.surface.frame()[2, 2] >= FLOOR_NORMAL_MIN_Z] for i in range(N_FEET)]
        self.height_drift_m = 0.0

    def reset(self, state: SensorState, base_pos_world_m: np.ndarray) -> None:
        """Start at a known base position, at rest, every foot latched where it stands."""
        self.estimator.reset(state, base_pos_world_m)
        self.height_drift_m = 0.0

    def _floor_distances(self, feet_centroidal_m: np.ndarray) -> np.ndarray:
        """φ_floor of each foot (4): the nearest floor-like surface's signed distance (inf without one)."""
        return np.array([min((s.distance(p) for s in floors), default=np.inf)
                         for floors, p in zip(self._floors, feet_centroidal_m)])

    def update(self, state: SensorState, planned_loaded: np.ndarray | None = None) -> CentroidalView:
        """This tick's view; `planned_loaded` (4, bool): the feet the plan in force loads (None: no plan yet,
        the force estimate alone decides)."""
        loaded = self.contact_forces.vertical_n(state) > self.loaded_force_n
        if planned_loaded is not None:
            loaded &= planned_loaded
        est = self.estimator.update(state, loaded)
        rot = est.rot_base_to_world
        feet_vel = foot_velocities_world(rot, est.vel_world_m_s, est.ang_vel_base_rad_s, est.feet_base_m,
                                         est.feet_vel_base_m_s)
        radius = np.array([0.0, 0.0, self.foot_radius_m])
        phi = self._floor_distances(est.feet_world_m - radius)
        on_floor = loaded & (np.abs(phi) <= FLOOR_DISTANCE_MAX_M)
        if on_floor.any():
            self.height_drift_m = float(phi[on_floor].mean())
        offset = radius + np.array([0.0, 0.0, self.height_drift_m])
        com_arm_world_m = rot @ est.com_base_m
        com_vel = est.vel_world_m_s + np.cross(est.ang_vel_world_rad_s, com_arm_world_m)
        q_now = configuration(est.pos_world_m + com_arm_world_m - offset, state.imu_quat_wxyz,
                              est.feet_world_m - offset)
        q_prev = previous_configuration(q_now, com_vel, est.ang_vel_base_rad_s, feet_vel, self.step_s)
        return CentroidalView(est, feet_vel, loaded, offset, q_prev, q_now, self._leg_gravity(state))

    def _leg_gravity(self, state: SensorState) -> np.ndarray:
        """g(q) (12): the generalized gravity's leg rows at the measured joints and orientation."""
        kin = self.kin
        q = kin.q_pin(np.zeros(3), state.imu_quat_wxyz, state.q_joint_rad)
        return self._pin.computeGeneralizedGravity(kin.model, kin.data, q)[6:6 + 3 * N_FEET]
