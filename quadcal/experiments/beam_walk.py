"""Beam walking (thesis §2.7.3–2.7.4; Lee et al., ICRA 2023): a narrow trot along a 6 cm beam.

All four footholds lie on the beam's centre line at rest, so the support polygon is a line and roll about it is
underactuated by the legs: the roll wheel, through the wheel-assisted convex MPC and the eq. 2.19 momentum
feedback, keeps the robot upright. The feet of one end cannot share a spot (their spheres are FOOT_RADIUS_M, and
leg self-collision is on in the realistic simulator): the narrow trot staggers them along the beam, right feet
ahead of their hips and left feet behind (the gait's foot_stagger_m), and every swing target keeps FOOT_GAP_M
from its end partner along the beam (quadcal.control.line_support). Two additions make the walk hold under
pushes and a wrong CoM in the model:

- footholds step aside within the beam (its width less FOOTHOLD_EDGE_MARGIN_M each side) by the eq. 2.20
  velocity step and by −K_ρ ρ_x, moving the support line to where gravity unloads the roll wheel: a 15 N ×
  0.1 s push at trunk height is ≈ 0.42 N·m·s about the line, more than the wheel's 0.38 N·m·s;
- a lateral CoM-error observer (control/line_com_observer.py) corrects the CoM of the controller's model, and
  the integral of the roll wheel's momentum adds to that correction what the observer leaves;
- the start pose stands the feet's line under the CoM, over the beam's centre line.

The walk's heading is the IMU's, whose yaw drifts with the gyro's bias (a few mrad/s, several cm sideways over
the beam): the bias is measured during the stand before the gait, against the feet (control/yaw_bias.py), and
taken out of the IMU's readings from then on.

`--no-wheels` runs the base MPC with the same gait, observer and footholds as the baseline.

The walk stops where the robot believes the far end is: once the estimated base x passes the beam's length (a
parameter: what the technician measured) − END_MARGIN_M + STOP_BEYOND_M (the beam starts at x = 0) the speed
command goes to zero, and the run ends half a second later; an estimated roll or pitch beyond TIPPED_RAD ends
it 0.1 s later.
The truth only grades the run: it fails when a foot leaves the beam top (its centre drops below the top
surface), the trunk touches anything, or the robot tips over; it completes when the true base passes the far
end − END_MARGIN_M with no failure before. It also measures the closest two foot centres came
(`min_foot_distance_m`) and how long any foot centre was outside the beam's top face in the plane
(`foot_outside_top_s`). The metrics come from the trace alone (`trace_metrics`; logged on TRACE_TOPIC, so
`quadcal log report` computes them again).
Pushes (quadcal.experiments.disturbances): by default random, along body y with a random sign, 0.1 s each,
1–2 s apart from the end of the speed ramp.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadcal.robot import Command, GroundTruth, SceneSpec, SensorState, StartPose
from quadcal.control.line_com_observer import LineComObserver, LineSupportState
from quadcal.control.line_support import LineSupport
from quadcal.control.locomotion import LocomotionController, LocomotionInfo, VelocityCommand
from quadcal.control.yaw_bias import StandYawBias
from quadcal.experiments.base import Experiment, RecomputedMetrics, RunContext, Target
from quadcal.experiments.disturbances import Disturbances
from quadcal.experiments.stats import timing_stats, wheel_speed_max_rpm, wheel_torque_saturation_frac
from quadcal.experiments.trace import Trace
from quadcal.experiments.walking_params import (BEAM_END_MARGIN_M as END_MARGIN_M, BEAM_START_X_M as START_X_M,
                                              TIMELINE, BeamWalkParams)
from quadcal.model.kinematics import RobotKinematics
from quadcal.model.standing import FOOT_RADIUS_M, base_height_m
from quadcal.rotations import quat_wxyz_to_rpy
from quadcal.profile import MassProperties, Profile, ProfileFile

OFF_BEAM_DROP_M = 0.025  # a foot centre this far below its standing height is beside the beam top
TIPPED_RAD = 0.8
CONTACT_THRESHOLD_N = 20.0  # leg odometry only from feet loaded above this …
CONTACT_SETTLE_S = 0.06     # … for this long (the touchdown slide, up to ≈ 40 ms on the beam, is not odometry)
# The estimator (quadcal.control.estimator) rolls its feet (2 cm spheres: a point foot misses 4–5 % of the
# distance, so the walk stopped on the estimate 12 cm past where it meant to, feet over the far end) on the
# radius FOOT_ROLL_RADIUS_M, and takes
# its accelerometer as this noisy: the IMU's tilt error (its filter's lag behind a gyro bias, 10–20 mrad) leaks
# g·δ ≈ 0.1–0.2 m/s² into the horizontal acceleration, which it integrates while no foot counts (a trot's
# touchdown settle). Replayed on two realistic logs the two took the drift over 1.5–2 m from 19–70 mm to 3–16 mm
# along the beam and from 12–26 mm to 7–10 mm across it; on the ideal plant 122 mm to 21 mm and 3 mm to 1 mm.
ESTIMATOR_ACCEL_NOISE_M_S2 = 5.0
# The sphere's centre is FOOT_RADIUS_M above the beam unloaded but sinks 3 mm or so into the pad under a trot's
# stance load: the centre rolls on the distance to the contact. (On the ideal plant's log, 2 cm overcounted 20 mm
# of 2.2 m, 1.7 cm none.)
FOOT_ROLL_RADIUS_M = 0.017
# The walk stops once the estimate is this far past the graded line (far end − END_MARGIN_M): about the middle of
# the room between that line and where the leading foot would reach the far end (the leading foot stands ≈ 0.33 m
# ahead of the base: 0.12 m of room), so an estimate some cm off either way still ends on the beam and past the line
STOP_BEYOND_M = 0.05
FOOTHOLD_EDGE_MARGIN_M = 0.015  # footholds stay this far inside the beam's edges (foot tracking error)
FOOT_DISTANCE_TARGET_M = 0.05  # issue 17: a foot diameter plus 1 cm between any two foot centres …
OUTSIDE_TOP_TARGET_S = 0.05     # … and no foot centre off the beam's top face for longer than this
FOOT_GAP_M = 0.07  # swing targets this far from their end partner: 2 r_foot + 1 cm, + 2 cm for tracking error
FOOT_MOMENTUM_STEP_M_PER_NMS = 0.04  # footholds step 15 mm aside at 0.38 N·m·s of roll-wheel momentum
OBSERVER_BANDWIDTH_RAD_S = 15.0  # lateral CoM-error observer (control/line_com_observer.py)
# Integral action on the roll wheel's momentum into the CoM correction: b += −K_I ρ_x dt. A lateral error the observer
# leaves (on the realistic robot the IMU's tilt error, 10–20 mrad, and the estimate's lateral velocity bias) settles
# eq. 2.19 at ρ_x = Δ / (K_φ h), the wheel half full (0.23–0.25 N·m·s on two seeds) before any push; the integral
# drives that steady momentum to zero. K_I = K_φ h / τ with τ = 2 s, slow beside the gait and the pushes.
MOMENTUM_INTEGRAL_M_PER_NMS_S = 0.015
TRACE_TOPIC = "/beam_walk/trace/tick"


def with_com_error(profile: Profile, error_mm: float) -> Profile:
    """The controller's belief with its CoM shifted by error_mm along base +y (the simulated robot is unchanged)."""
    mp = profile.mass_properties
    x, y, z = mp.com_offset_in_base_m
    shifted = MassProperties(com_offset_in_base_m=(x, y + error_mm * 1e-3, z), inertia_kgm2=mp.inertia_kgm2)
    return dataclasses.replace(profile, mass_properties=shifted)


def narrow_stand_q(kin: RobotKinematics, q_stand: np.ndarray, height_m: float, stagger_m: float,
                   lateral_m: float = 0.0, spread_m: float = 0.0) -> np.ndarray:
    """Joint angles with all four feet on the line y = lateral_m of the base frame at the given base height, the
    right feet stagger_m ahead of where q_stand puts them and the left feet as far behind, the front feet
    spread_m further ahead and the rear feet as far further behind."""
    feet = kin.foot_positions_base(q_stand)
    along = (feet[:, 0] + stagger_m * np.array([1.0, -1.0, 1.0, -1.0])  # FR, FL, RR, RL
             + spread_m * np.array([1.0, 1.0, -1.0, -1.0]))
    target = np.column_stack([along, np.full(4, lateral_m), np.full(4, -(height_m - FOOT_RADIUS_M))])
    return kin.leg_ik(target, q_stand)


def balanced_narrow_stand(kin: RobotKinematics, q_stand: np.ndarray, height_m: float, stagger_m: float,
                          spread_m: float) -> tuple[np.ndarray, float]:
    """(joint angles, the CoM's lateral offset y_c in the base frame) of the narrow stand with the feet's line
    under the whole-robot CoM: the feet at base y = y_c (y_c found by fixed-point iteration, the legs' own mass
    moving it by well under a millimetre). Placed with the base at world y = −y_c, the robot starts with its CoM
    over a beam's centre line: a CoM 2 mm beside the line of feet (the A1 with the wheel module) spends a third of
    the roll wheel's momentum in the first 0.1 s of the stand."""
    q = narrow_stand_q(kin, q_stand, height_m, stagger_m, spread_m=spread_m)
    com_y = 0.0
    for _ in range(3):
        com_y = float(kin.leg_state_base(q)[2][1])
        q = narrow_stand_q(kin, q_stand, height_m, stagger_m, com_y, spread_m)
    return q, com_y


def min_foot_distance_m(feet_world_m: np.ndarray) -> float | None:
    """The least distance between two foot centres, over (T, 4, 3) samples (None without finite ones)."""
    i, j = np.triu_indices(4, 1)
    d = np.linalg.norm(feet_world_m[:, i] - feet_world_m[:, j], axis=-1)
    return float(np.nanmin(d)) if np.isfinite(d).any() else None


def outside_top_face(feet_world_m: np.ndarray, beam_width_m: float, beam_length_m: float) -> np.ndarray:
    """(T,) whether any foot centre of (T, 4, 3) samples lies, in the plane, outside the beam's top face
    0 ≤ x ≤ length, |y| ≤ width / 2 (False for samples without truth)."""
    x, y = feet_world_m[..., 0], feet_world_m[..., 1]
    outside = (x < 0.0) | (x > beam_length_m) | (np.abs(y) > beam_width_m / 2)
    return outside.any(axis=1)


def foothold_half_width_m(beam_width_m: float) -> float:
    """Half-width of the band around the centre line that footholds may use: the beam less an edge margin."""
    return max(0.0, beam_width_m / 2 - FOOTHOLD_EDGE_MARGIN_M)


@dataclass(kw_only=True)
class BeamWalkTrace(Trace):
    """One row a tick: base x, roll and pitch from the truth where there is one, else the estimate (x) and the
    IMU; the estimated x; the estimate's base position and attitude and the truth's position and yaw (NaN on a
    robot), for the estimate's drift; the roll wheel's momentum ρ_x; the controller's wheel torques (before the
    safety layer) and the wheel speeds; the true foot centres (world; NaN on a robot) and whether a body other
    than a foot touches the world; the observer's lateral CoM bias; the gyro's yaw bias (NaN until
    measured); the MPC's build + solve time (ms; NaN on ticks without a solve) and its QP failures so far."""

    t_s: np.ndarray
    x_m: np.ndarray
    est_x_m: np.ndarray
    est_pos_world_m: np.ndarray
    true_pos_world_m: np.ndarray
    est_rpy_rad: np.ndarray
    true_yaw_rad: np.ndarray
    roll_rad: np.ndarray
    pitch_rad: np.ndarray
    rho_x_nms: np.ndarray
    wheel_torque_nm: np.ndarray
    wheel_speed_rad_s: np.ndarray
    feet_world_m: np.ndarray
    non_foot_contact: np.ndarray
    com_bias_y_m: np.ndarray
    yaw_bias_rad_s: np.ndarray
    mpc_tick_ms: np.ndarray
    qp_failures: np.ndarray
    DTYPES = {"non_foot_contact": bool, "qp_failures": np.int64}
    DESCRIPTIONS = {
        "t_s": "run time (from the first tick), s", "x_m": "base x, m, world (truth, else the estimate)",
        "est_x_m": "estimated base x, m, world", "est_pos_world_m": "estimated base position, m, world",
        "true_pos_world_m": "true base position, m, world (null on a robot)",
        "est_rpy_rad": "the controller's base roll, pitch, yaw (the IMU's, yaw bias taken out once measured), rad",
        "true_yaw_rad": "true base yaw, rad (null on a robot)", "roll_rad": "base roll, rad (truth, else the IMU)",
        "pitch_rad": "base pitch, rad (truth, else the IMU)", "rho_x_nms": "roll wheel momentum, N m s",
        "wheel_torque_nm": "commanded wheel torques before the safety layer, N m; one per profile wheel",
        "wheel_speed_rad_s": "wheel speeds, rad/s; one per profile wheel",
        "feet_world_m": "true foot centres, m, world; feet FR, FL, RR, RL × (x, y, z) (null on a robot)",
        "non_foot_contact": "a body other than a foot touches the world (simulators)",
        "com_bias_y_m": "the observer's lateral CoM bias, m, base y (com_error_estimate_mm is −1000 × it)",
        "yaw_bias_rad_s": "gyro yaw bias measured standing, rad/s (null until measured)",
        "mpc_tick_ms": "MPC build + solve time, ms (null: no solve)", "qp_failures": "MPC QP failures so far"}

    @staticmethod
    def shapes(n_wheels: int) -> dict[str, tuple[int, ...]]:
        return {"t_s": (), "x_m": (), "est_x_m": (), "est_pos_world_m": (3,), "true_pos_world_m": (3,),
                "est_rpy_rad": (3,), "true_yaw_rad": (), "roll_rad": (), "pitch_rad": (), "rho_x_nms": (),
                "wheel_torque_nm": (n_wheels,), "wheel_speed_rad_s": (n_wheels,), "feet_world_m": (4, 3),
                "non_foot_contact": (), "com_bias_y_m": (), "yaw_bias_rad_s": (), "mpc_tick_ms": (),
                "qp_failures": ()}

    @classmethod
    def for_run(cls, duration_s: float, dt_s: float, n_wheels: int) -> "BeamWalkTrace":
        return cls.allocate(int(np.ceil(duration_s / dt_s)) + 2, cls.shapes(n_wheels))


def failure_reason(feet_world_m: np.ndarray, non_foot_contact: bool, roll_rad: float, pitch_rad: float,
                   beam_height_m: float) -> str:
    """Why one true sample fails the walk (module notes), or "" when it does not."""
    if feet_world_m[:, 2].min() < beam_height_m + FOOT_RADIUS_M - OFF_BEAM_DROP_M:
        return "a foot stepped off the beam"
    if non_foot_contact:
        return "a body other than a foot touched the beam or the ground"
    if max(abs(roll_rad), abs(pitch_rad)) > TIPPED_RAD:
        return f"tipped over (roll {roll_rad:.2f}, pitch {pitch_rad:.2f} rad)"
    return ""


def grade_walk(tr: BeamWalkTrace, params: BeamWalkParams) -> tuple[float | None, str, float | None]:
    """(failed at, why, completed at) in run time from the trace's true samples (those with foot centres): the
    first failing sample ends the grading; the walk completes at the first sample before it with the true base
    past the far end − END_MARGIN_M."""
    completed_at = None
    for i in np.flatnonzero(np.isfinite(tr.feet_world_m).all(axis=(1, 2))):
        t = float(tr.t_s[i])
        reason = failure_reason(tr.feet_world_m[i], bool(tr.non_foot_contact[i]), float(tr.roll_rad[i]),
                                float(tr.pitch_rad[i]), params.beam_height_m)
        if reason:
            return t, reason, completed_at
        if completed_at is None and tr.x_m[i] >= params.beam_length_m - END_MARGIN_M:
            completed_at = t
    return None, "", completed_at


def estimate_drift(tr: BeamWalkTrace, sel: np.ndarray) -> dict[str, float | None]:
    """How far the controller's estimate was from the truth over the samples `sel` that have truth: the largest
    |estimate − truth| of the base's x, y and yaw, and of the roll (the IMU's against the true), and the base x
    error at the last of them (what the stop on the estimated far end is off by). None without truth."""
    sel = sel & np.isfinite(tr.true_pos_world_m).all(axis=1)
    if not sel.any():
        return {k: None for k in ("estimate_drift_x_max_m", "estimate_drift_y_max_m", "estimate_drift_x_end_m",
                                  "estimate_yaw_error_max_rad", "estimate_roll_error_max_rad")}
    err = tr.est_pos_world_m[sel] - tr.true_pos_world_m[sel]
    yaw = np.angle(np.exp(1j * (tr.est_rpy_rad[sel, 2] - tr.true_yaw_rad[sel])))
    return {"estimate_drift_x_max_m": float(np.abs(err[:, 0]).max()),
            "estimate_drift_y_max_m": float(np.abs(err[:, 1]).max()),
            "estimate_drift_x_end_m": float(err[-1, 0]),
            "estimate_yaw_error_max_rad": float(np.abs(yaw).max()),
            "estimate_roll_error_max_rad": float(np.abs(tr.est_rpy_rad[sel, 0] - tr.roll_rad[sel]).max())}


def trace_metrics(tr: BeamWalkTrace, params: BeamWalkParams, profile: Profile, dt_s: float) -> dict[str, Any]:
    """Every metric of a walk from its trace (the run's control period dt_s): the truth's grade (`grade_walk`),
    distances, roll and foot errors while walking and before a failure, foot spacing and time off the beam's top
    face, the CoM-error and yaw-bias estimates at the end, MPC timing and failures, wheel use."""
    failed_at, fail_reason, completed_at = grade_walk(tr, params)
    t = tr.t_s
    walking = TIMELINE.walking(t)
    upto = t <= (failed_at if failed_at is not None else np.inf)
    sel = walking & upto
    feet_y = tr.feet_world_m[:, :, 1]
    yaw_bias = float(tr.yaw_bias_rad_s[-1]) if tr.n else np.nan
    solved = np.isfinite(tr.mpc_tick_ms)
    out: dict[str, Any] = {
        "completed": completed_at is not None and failed_at is None,
        "fell": failed_at is not None, "fail_reason": fail_reason or None,
        "time_s": completed_at if completed_at is not None else (float(t[-1]) if t.size else 0.0),
        "distance_m": float(tr.x_m.max() - START_X_M) if t.size else 0.0,
        "estimated_distance_m": float(tr.est_x_m.max() - START_X_M) if t.size else 0.0,
        "max_roll_error_rad": float(np.abs(tr.roll_rad[sel]).max()) if sel.any() else None,
        "rms_roll_error_rad": float(np.sqrt(np.mean(tr.roll_rad[sel] ** 2))) if sel.any() else None,
        "foot_lateral_error_max_m": (float(np.nanmax(np.abs(feet_y[sel])))
                                     if sel.any() and np.isfinite(feet_y).any() else None),
        "min_foot_distance_m": min_foot_distance_m(tr.feet_world_m[upto]),
        "foot_outside_top_s": (float(outside_top_face(tr.feet_world_m[upto], params.beam_width_m,
                                                      params.beam_length_m).sum() * dt_s)
                               if np.isfinite(tr.feet_world_m).any() else None),
        **estimate_drift(tr, upto),
        "com_error_estimate_mm": -1e3 * float(tr.com_bias_y_m[-1]) if tr.n else None,  # model − true
        "gyro_yaw_bias_mrad_s": None if np.isnan(yaw_bias) else 1e3 * yaw_bias,
        "wheels_used": params.wheels, "mpc_tick_ms": timing_stats(tr.mpc_tick_ms[solved]),
        "qp_failures": int(tr.qp_failures[-1]) if tr.n else 0,
    }
    if profile.wheels and t.size:
        tau_max = np.array([w.torque_max_nm for w in profile.wheels])
        out["wheel_speed_max_rpm"] = wheel_speed_max_rpm(tr.wheel_speed_rad_s)
        out["wheel_torque_saturation_frac"] = wheel_torque_saturation_frac(tr.wheel_torque_nm, tau_max)
    else:
        out["wheel_speed_max_rpm"] = out["wheel_torque_saturation_frac"] = None
    return out


class BeamWalk(Experiment):
    name = "beam-walk"

    def __init__(self, params: BeamWalkParams):
        self.p = params
        self.max_duration_s = params.run_duration_s
        self.trace = BeamWalkTrace.for_run(params.run_duration_s, params.run_duration_s, 0)  # sized in setup
        self._tick_ms = np.nan  # this tick's MPC build + solve, for the trace
        self._est_rpy_rad = np.zeros(3)  # this tick's estimated attitude, for the trace
        self.failed_at: float | None = None  # graded from the truth (events; the metrics grade the trace)
        self.completed_at: float | None = None
        self.stopped_at: float | None = None  # the estimate reached the far end: the walk stops
        self.tipped_at: float | None = None  # the estimate tipped over: the run ends
        self._t = 0.0

    def disturbances(self) -> Disturbances:
        return Disturbances(self.p.push, self.p.seed, random_from_s=TIMELINE.walk_start_s)

    def scene(self) -> SceneSpec:
        p = self.p
        half_h = p.beam_height_m / 2
        return SceneSpec("scene_beam.xml", (
            ("beam", "size", f"{p.beam_length_m / 2} {p.beam_width_m / 2} {half_h}"),
            ("beam", "pos", f"{p.beam_length_m / 2} 0 {half_h}"),
            ("platform", "size", f"0.25 0.25 {half_h}"),
            ("platform", "pos", f"-0.25 0 {half_h}")))

    def start_pose(self, profile_file: ProfileFile) -> StartPose:
        profile = profile_file.profile
        kin = RobotKinematics(profile)
        gait = profile.gaits["narrow-trot"]
        q, com_y = balanced_narrow_stand(kin, np.tile(profile.gains.stand_q_rad, 4), profile.mpc.body_height_m,
                                         gait.foot_stagger_m, gait.foot_spread_m)
        height = self.p.beam_height_m + base_height_m(kin, q)
        return StartPose(base_pos_world_m=(START_X_M, -com_y, height), q_joint_rad=tuple(q))

    def setup(self, ctx: RunContext) -> None:
        profile = ctx.profile
        belief = with_com_error(profile, self.p.com_error_mm) if self.p.com_error_mm else profile
        narrow = dataclasses.replace(belief, mpc=profile.mpc_narrow)  # weights for a line support
        self.ctrl = LocomotionController(narrow, ctx.backend.control_dt_s, use_wheels=self.p.wheels,
                                         contact_threshold_n=CONTACT_THRESHOLD_N, contact_settle_s=CONTACT_SETTLE_S,
                                         accel_noise_m_s2=ESTIMATOR_ACCEL_NOISE_M_S2,
                                         foot_roll_radius_m=FOOT_ROLL_RADIUS_M)
        self.ctrl.line = LineSupport(0.0, foothold_half_width_m(self.p.beam_width_m), FOOT_MOMENTUM_STEP_M_PER_NMS,
                                     FOOT_GAP_M)
        cfg = self.ctrl.mpc.cfg
        self.observer = LineComObserver(cfg.mass_kg, float(cfg.inertia_base_kgm2[0, 0]), 0.0, FOOT_RADIUS_M,
                                        OBSERVER_BANDWIDTH_RAD_S)
        self.spin = np.array([w.spin_inertia_kgm2 for w in profile.wheels])
        self.roll_wheel = next((i for i, w in enumerate(profile.wheels) if w.name == "roll"), None)
        self.trace = BeamWalkTrace.for_run(self.max_duration_s, ctx.backend.control_dt_s, len(profile.wheels))
        self.yaw_bias = StandYawBias(self.ctrl.kin, ctx.backend.control_dt_s)
        self._start_pos_world_m = np.asarray(self.start_pose(ctx.profile_file).base_pos_world_m)  # not in a tick
        self._started = self._gait_on = False
        self._t0 = 0.0
        self._momentum_bias_y_m = 0.0  # the integral of the wheel's momentum, in the CoM correction

    def step(self, ctx: RunContext, state: SensorState) -> Command:
        if not self._started:
            self.ctrl.set_start_position(self._start_pos_world_m)
            self.ctrl.reset(state)
            self._t0, self._started = state.t_s, True
        t = self._t = state.t_s - self._t0
        if not self._gait_on and TIMELINE.gait_started(t):
            bias = self.yaw_bias.finish()
            ctx.event(state.t_s, f"gyro yaw bias {1e3 * bias:.2f} mrad/s (measured standing), taken out of the IMU")
            self.ctrl.set_gait("narrow-trot", state.t_s)
            self._gait_on = True
        if self._gait_on:
            state = self.yaw_bias.corrected(state)
        else:
            self.yaw_bias.stand(state)
        vx = 0.0 if self.stopped_at is not None else TIMELINE.ramp(t) * self.p.speed_m_s
        self.ctrl.set_velocity(VelocityCommand(vx, 0.0, 0.0))
        cmd, info = self.ctrl.compute(state, state.t_s)
        self._tick_ms = info.mpc.build_ms + info.mpc.solve_ms if info.mpc_solved else np.nan
        self._est_rpy_rad = info.estimate.rpy_rad
        self._observe_com_error(state, info)
        self._judge_from_estimate(ctx, state, t)
        self._wheel_cmd_nm = cmd.tau_wheel_nm.copy()
        return cmd

    def _judge_from_estimate(self, ctx: RunContext, state: SensorState, t: float) -> None:
        """What ends the walk on the robot: the estimated base at the far end, or an estimated tip-over."""
        est = self.ctrl.estimator
        if self.stopped_at is None and float(est.x[0]) >= self.p.beam_length_m - END_MARGIN_M + STOP_BEYOND_M:
            self.stopped_at = t
            ctx.event(state.t_s, "the estimate reached the far end of the beam: walk stopped")
        rpy = quat_wxyz_to_rpy(state.imu_quat_wxyz)
        if self.tipped_at is None and max(abs(rpy[0]), abs(rpy[1])) > TIPPED_RAD:
            self.tipped_at = t
            ctx.event(state.t_s, f"tipped over (IMU roll {rpy[0]:.2f}, pitch {rpy[1]:.2f} rad)")

    def _observe_com_error(self, state: SensorState, info: LocomotionInfo) -> None:
        """Update the lateral CoM-error estimate and hand it to the controller's model for the next tick."""
        stance = info.stance
        model_com = info.com_world_m - info.estimate.rot_base_to_world @ self.ctrl.com_correction_base_m
        s = LineSupportState(model_com_world_m=model_com, com_vel_world_m_s=info.com_vel_world_m_s,
                             ang_vel_world_rad_s=info.estimate.ang_vel_world_rad_s,
                             roll_momentum_nms=self._roll_momentum_nms(state),
                             stance_feet_world_m=info.estimate.feet_world_m[stance],
                             stance_fz_n=info.mpc.forces_world_n[stance, 2])
        bias_y = self.observer.update(s, self.ctrl.dt)
        self._momentum_bias_y_m -= MOMENTUM_INTEGRAL_M_PER_NMS_S * s.roll_momentum_nms * self.ctrl.dt
        self.ctrl.com_correction_base_m = np.array([0.0, bias_y + self._momentum_bias_y_m, 0.0])

    def _roll_momentum_nms(self, state: SensorState) -> float:
        """ρ_x: the roll wheel's momentum (0 without a roll wheel)."""
        if self.roll_wheel is None:
            return 0.0
        return float(self.spin[self.roll_wheel] * state.wheel_speed_rad_s[self.roll_wheel])

    def observe(self, ctx: RunContext, state: SensorState, cmd: Command, truth: GroundTruth | None) -> None:
        """One trace row (logged on TRACE_TOPIC); the truth (where there is one) grades the walk (events here,
        metrics from the trace)."""
        t = self._t
        est_pos = self.ctrl.estimator.x[0:3]
        est_x = float(est_pos[0])
        if truth is None:
            rpy = quat_wxyz_to_rpy(state.imu_quat_wxyz)
            x, feet, touched = est_x, np.full((4, 3), np.nan), False
            true_pos, true_yaw = np.full(3, np.nan), np.nan
        else:
            rpy = quat_wxyz_to_rpy(truth.base_quat_wxyz)
            x, feet, touched = float(truth.base_pos_world_m[0]), truth.foot_pos_world_m, truth.non_foot_contact
            true_pos, true_yaw = truth.base_pos_world_m, rpy[2]
            self._check(ctx, state, t, truth, rpy)
        bias = self.yaw_bias.bias_rad_s
        self.trace.append(t_s=t, x_m=x, est_x_m=est_x, est_pos_world_m=est_pos, true_pos_world_m=true_pos,
                          est_rpy_rad=self._est_rpy_rad, true_yaw_rad=true_yaw, roll_rad=rpy[0], pitch_rad=rpy[1],
                          rho_x_nms=self._roll_momentum_nms(state), wheel_torque_nm=self._wheel_cmd_nm,
                          wheel_speed_rad_s=state.wheel_speed_rad_s, feet_world_m=feet, non_foot_contact=touched,
                          com_bias_y_m=self.observer.bias_y_m,
                          yaw_bias_rad_s=np.nan if bias is None else bias,
                          mpc_tick_ms=self._tick_ms, qp_failures=self.ctrl.mpc.failures)
        ctx.record_trace(TRACE_TOPIC, state.t_s, self.trace)

    def _check(self, ctx: RunContext, state: SensorState, t: float, truth: GroundTruth, rpy: np.ndarray) -> None:
        if self.failed_at is not None:
            return
        reason = failure_reason(truth.foot_pos_world_m, truth.non_foot_contact, rpy[0], rpy[1],
                                self.p.beam_height_m)
        if reason:
            self.failed_at = t
            ctx.event(state.t_s, f"failed: {reason}")
        elif self.completed_at is None and truth.base_pos_world_m[0] >= self.p.beam_length_m - END_MARGIN_M:
            self.completed_at = t
            ctx.event(state.t_s, "reached the far end of the beam")

    def done(self, ctx: RunContext, state: SensorState) -> bool:
        """Judged from the estimate, as on the robot: 0.5 s after the walk stopped, 0.1 s after a tip-over."""
        t = state.t_s - self._t0
        return (self.tipped_at is not None and t > self.tipped_at + 0.1) or \
            (self.stopped_at is not None and t > self.stopped_at + 0.5)

    def metrics(self, ctx: RunContext) -> dict[str, Any]:
        return {**trace_metrics(self.trace.view(), self.p, ctx.profile, ctx.backend.control_dt_s),
                "contact_force_source": self.ctrl.contact_forces.source.value if self.ctrl.contact_forces else None}

    @classmethod
    def metrics_from_log(cls, log_path: Path, params: BeamWalkParams, profile: Profile) -> RecomputedMetrics:
        """The trace's metrics from the log's trace topic; where the contact forces came from is a fact of the
        controller's set-up."""
        trace = BeamWalkTrace.from_log(log_path, TRACE_TOPIC, BeamWalkTrace.shapes(len(profile.wheels)))
        return RecomputedMetrics(trace_metrics(trace, params, profile, profile.control.control_dt_s),
                                 {"contact_force_source": "a fact of the controller's set-up, not of its trace"})

    def targets(self, metrics: dict[str, Any]) -> list[Target]:
        out = [Target("completed the beam", metrics["completed"], metrics.get("fail_reason") or
                      f"{metrics['distance_m']:.2f} m in {metrics['time_s']:.1f} s")]
        gap, outside = metrics.get("min_foot_distance_m"), metrics.get("foot_outside_top_s")
        if gap is not None:
            out.append(Target(f"foot centres ≥ {FOOT_DISTANCE_TARGET_M * 100:g} cm apart",
                              gap >= FOOT_DISTANCE_TARGET_M, f"closest {gap * 100:.1f} cm"))
        if outside is not None:
            out.append(Target(f"foot centres off the top face ≤ {OUTSIDE_TOP_TARGET_S * 1e3:g} ms",
                              outside <= OUTSIDE_TOP_TARGET_S, f"{outside * 1e3:.0f} ms"))
        return out

    def plot(self, ctx: RunContext, out_dir: Path) -> list[Path]:
        from quadcal.record.plots import new_figure, save

        tr = self.trace.view()
        t = tr.t_s
        fig, axes = new_figure(4)
        axes[0].plot(t, tr.roll_rad)
        axes[0].set_ylabel("roll error (rad)")
        axes[1].plot(t, tr.rho_x_nms)
        axes[1].set_ylabel("roll-wheel momentum (N·m·s)")
        axes[2].plot(t, -1e3 * tr.com_bias_y_m)
        axes[2].axhline(self.p.com_error_mm, color="0.5", ls="--", lw=0.8)
        axes[2].set_ylabel("CoM error estimate (mm)")
        feet = tr.feet_world_m[:, :, 1]
        for k, leg in enumerate(("FR", "FL", "RR", "RL")):
            axes[3].plot(t, feet[:, k] * 1e3, label=leg, lw=0.8)
        half = self.p.beam_width_m / 2 * 1e3
        axes[3].axhspan(-half, half, color="0.85", zorder=0)
        axes[3].set_ylabel("foot y (mm)")
        axes[3].set_xlabel("time (s)")
        axes[3].legend(ncol=4, fontsize=8)
        return [save(fig, out_dir / "beam_walk.png")]
