"""Trot under the convex MPC, with or without the reaction wheels, and take a push (thesis §2.7.1).

Timeline (quadcal.experiments.timeline): standing for the hardware soft start, then the gait, the commanded speed
ramped in over 1 s. The push (quadcal.experiments.disturbances; by default F along body y for 0.05 s at 3.6 s) is
the simulator's. A fall seen in the estimate ends the run half a second later. Metrics come from the trace alone
(`trace_metrics`; logged on TRACE_TOPIC, so `quadcal log report` computes them again): ground truth when the
backend has it (MuJoCo), else the estimator; `estimated_distance_m` and
`estimated_mean_speed_error_mps` come from the estimator on every backend (what a run on the robot can compare).
`fell` (the trunk or another non-foot part touched the ground, the trunk too low, or the attitude past the
profile's threshold) and `safety_stop` (the safety layer ended the run) are separate; `survived` is neither.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadcal.backends.base import Simulator
from quadcal.robot import Command, GroundTruth, SensorState, StartPose
from quadcal.control.locomotion import LocomotionController, LocomotionInfo, VelocityCommand, mpc_ticks
from quadcal.experiments.base import Experiment, RecomputedMetrics, RunContext, Target, standing_start
from quadcal.experiments.disturbances import Disturbances
from quadcal.experiments.falls import FallDetector
from quadcal.experiments.stats import timing_stats, wheel_speed_max_rpm, wheel_torque_saturation_frac
from quadcal.experiments.trace import Trace
from quadcal.experiments.walking_params import TIMELINE, RunMpcParams
from quadcal.rotations import quat_wxyz_to_rpy
from quadcal.profile import FallThresholds, Profile, ProfileFile
from quadcal.units import RAD_S_TO_RPM

RECOVERED_RAD = 0.05
TRACE_TOPIC = "/run_mpc/trace/tick"


def _tracking(vel_world_m_s: np.ndarray, yaw_rad: np.ndarray, ramped: np.ndarray,
              speed: tuple[float, float, float], dt_s: float) -> tuple[float | None, float]:
    """Mean |v - v_cmd| over the ticks after the speed ramp, and the distance ∫ v_forward dt over the run, with
    v = (v_forward, v_left) the planar velocity in the heading frame, R_z(yaw)ᵀ v_world (one row per tick)."""
    if not len(vel_world_m_s):
        return None, 0.0
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    v_forward = c * vel_world_m_s[:, 0] + s * vel_world_m_s[:, 1]
    v_left = -s * vel_world_m_s[:, 0] + c * vel_world_m_s[:, 1]
    err = np.hypot(v_forward[ramped] - speed[0], v_left[ramped] - speed[1])
    return (float(err.mean()) if err.size else None), float(np.sum(v_forward) * dt_s)


@dataclass(kw_only=True)
class RunMpcTrace(Trace):
    """One row a tick: attitude, velocity (world) and height from the truth where there is one, else the
    estimate, and whether a body other than a foot touches the world (simulators); the estimate's velocity and
    yaw; the controller's wheel torques (before the safety layer) and the wheel speeds; the MPC's planned vertical
    foot forces, whether it fell back, its build and solve times (ms; NaN on ticks without a solve) and its QP
    failures so far."""

    t_s: np.ndarray
    roll_rad: np.ndarray
    pitch_rad: np.ndarray
    yaw_rad: np.ndarray
    vel_world_m_s: np.ndarray
    est_vel_world_m_s: np.ndarray
    est_yaw_rad: np.ndarray
    height_m: np.ndarray
    non_foot_contact: np.ndarray
    wheel_torque_nm: np.ndarray
    wheel_speed_rad_s: np.ndarray
    planned_fz_n: np.ndarray
    mpc_fallback: np.ndarray
    mpc_build_ms: np.ndarray
    mpc_solve_ms: np.ndarray
    qp_failures: np.ndarray
    DTYPES = {"mpc_fallback": bool, "non_foot_contact": bool, "qp_failures": np.int64}
    DESCRIPTIONS = {
        "t_s": "run time (from the first tick), s", "roll_rad": "base roll, rad (truth, else the estimate)",
        "pitch_rad": "base pitch, rad (truth, else the estimate)",
        "yaw_rad": "base yaw, rad (truth, else the estimate)",
        "vel_world_m_s": "base velocity, m/s, world (x, y, z) (truth, else the estimate)",
        "est_vel_world_m_s": "estimated base velocity, m/s, world (x, y, z)", "est_yaw_rad": "estimated yaw, rad",
        "height_m": "base height, m (truth, else the estimate)",
        "non_foot_contact": "a body other than a foot touches the world (simulators)",
        "wheel_torque_nm": "commanded wheel torques before the safety layer, N m; one per profile wheel",
        "wheel_speed_rad_s": "wheel speeds, rad/s; one per profile wheel",
        "planned_fz_n": "MPC's planned vertical foot forces, N; feet FR, FL, RR, RL",
        "mpc_fallback": "the MPC fell back to its previous plan", "mpc_build_ms": "MPC build time, ms (null: no solve)",
        "mpc_solve_ms": "MPC solve time, ms (null: no solve)", "qp_failures": "MPC QP failures so far"}

    @staticmethod
    def shapes(n_wheels: int) -> dict[str, tuple[int, ...]]:
        return {"t_s": (), "roll_rad": (), "pitch_rad": (), "yaw_rad": (), "vel_world_m_s": (3,),
                "est_vel_world_m_s": (3,), "est_yaw_rad": (), "height_m": (), "non_foot_contact": (),
                "wheel_torque_nm": (n_wheels,), "wheel_speed_rad_s": (n_wheels,), "planned_fz_n": (4,),
                "mpc_fallback": (), "mpc_build_ms": (), "mpc_solve_ms": (), "qp_failures": ()}

    @classmethod
    def for_run(cls, duration_s: float, dt_s: float, n_wheels: int) -> "RunMpcTrace":
        return cls.allocate(int(np.ceil(duration_s / dt_s)) + 2, cls.shapes(n_wheels))


def recovery_time_s(t_s: np.ndarray, attitude_rad: np.ndarray, push_end_s: float, dt_s: float) -> float | None:
    """Time from the push's end to the end of the last tick with attitude error above RECOVERED_RAD (0: none
    after the end; None: still above it on the last tick or no tick after the end)."""
    after = t_s >= push_end_s
    if not after.any():
        return None
    outside = np.flatnonzero(after & (attitude_rad > RECOVERED_RAD))
    if outside.size == 0:
        return 0.0
    return float(t_s[outside[-1]] - push_end_s) + dt_s if outside[-1] < len(t_s) - 1 else None


def trace_metrics(tr: RunMpcTrace, params: RunMpcParams, profile: Profile, dt_s: float,
                  safety_stop: bool) -> dict[str, Any]:
    """Every metric of a run from its trace (the run's control period dt_s, and whether the safety layer
    stopped it): the fall (the profile's thresholds over the trace, quadcal.experiments.falls), attitude errors
    while walking, recovery after a single push, speed tracking and distance (truth and estimate), MPC timing and
    failures, wheel use."""
    falls = FallDetector(profile.falls)
    for t_s, height, roll_rad, pitch_rad, touched in zip(tr.t_s, tr.height_m, tr.roll_rad, tr.pitch_rad,
                                                          tr.non_foot_contact):
        if falls.update(float(t_s), float(height), float(roll_rad), float(pitch_rad), bool(touched)) is not None:
            break
    t = tr.t_s
    walking = TIMELINE.walking(t)
    roll, pitch = tr.roll_rad, tr.pitch_rad
    att = np.hypot(roll, pitch)
    push = params.push
    recovery = None
    if push.active and push.every_s is None and push.at_s is not None and t.size and not falls.fell:
        recovery = recovery_time_s(t, att, push.at_s + push.duration_s, dt_s)
    ramped = TIMELINE.ramped(t)
    speed_err, distance = _tracking(tr.vel_world_m_s, tr.yaw_rad, ramped, params.velocity, dt_s)
    est_speed_err, est_distance = _tracking(tr.est_vel_world_m_s, tr.est_yaw_rad, ramped, params.velocity, dt_s)
    solved = np.isfinite(tr.mpc_solve_ms)
    build_ms, solve_ms = tr.mpc_build_ms[solved], tr.mpc_solve_ms[solved]
    out: dict[str, Any] = {
        "fell": falls.fell, "fell_at_s": falls.fell_at_s, "fell_reason": falls.reason or None,
        "safety_stop": safety_stop, "survived": not falls.fell and not safety_stop,
        "wheels_used": params.wheels,
        "peak_roll_error_rad": float(np.abs(roll[walking]).max()) if walking.any() else None,
        "peak_pitch_error_rad": float(np.abs(pitch[walking]).max()) if walking.any() else None,
        "rms_attitude_error_rad": float(np.sqrt(np.mean(att[walking] ** 2))) if walking.any() else None,
        "recovery_time_s": recovery,
        "mean_speed_error_mps": speed_err, "distance_m": distance,
        "estimated_mean_speed_error_mps": est_speed_err, "estimated_distance_m": est_distance,
        "mpc_build_ms": timing_stats(build_ms), "mpc_solve_ms": timing_stats(solve_ms),
        "mpc_tick_ms": timing_stats(build_ms + solve_ms),
        "qp_failures": int(tr.qp_failures[-1]) if tr.n else 0,
    }
    if profile.wheels and t.size:
        tau_max = np.array([w.torque_max_nm for w in profile.wheels])
        out["wheel_torque_saturation_frac"] = wheel_torque_saturation_frac(tr.wheel_torque_nm, tau_max)
        out["wheel_speed_max_rpm"] = wheel_speed_max_rpm(tr.wheel_speed_rad_s)
    else:
        out["wheel_torque_saturation_frac"] = None
        out["wheel_speed_max_rpm"] = None
    return out


class RunMpc(Experiment):
    name = "run-mpc"

    def __init__(self, params: RunMpcParams):
        self.p = params
        self.max_duration_s = params.duration_s
        self.trace = RunMpcTrace.for_run(params.duration_s, params.duration_s, 0)  # sized in setup
        self.falls_estimated = FallDetector(FallThresholds())  # ends the run (the profile's, from setup)
        self.falls = FallDetector(FallThresholds())  # grades it (truth where there is one)
        self._info: LocomotionInfo | None = None

    def disturbances(self) -> Disturbances:
        return Disturbances(self.p.push, self.p.seed)

    def start_pose(self, profile_file: ProfileFile) -> StartPose:
        return standing_start(profile_file)

    def setup(self, ctx: RunContext) -> None:
        profile = ctx.profile
        dt = ctx.backend.control_dt_s
        every = None if self.p.mpc_rate_hz is None else mpc_ticks(self.p.mpc_rate_hz, dt)
        self.ctrl = LocomotionController(profile, dt, use_wheels=self.p.wheels, mpc_every=every)
        self.trace = RunMpcTrace.for_run(self.p.duration_s, dt, len(profile.wheels))
        self.falls_estimated = FallDetector(profile.falls)
        # On a robot the estimate grades the run too.
        self.falls = FallDetector(profile.falls) if isinstance(ctx.backend, Simulator) else self.falls_estimated
        # The start pose needs the kinematics model: load it here, not in the first tick (a hardware
        # watchdog counts that tick's time).
        self._start_pos_world_m = np.asarray(self.start_pose(ctx.profile_file).base_pos_world_m)
        self._started = False
        self._gait_on = False
        self._t0 = 0.0

    def _velocity(self, t: float) -> VelocityCommand:
        """The commanded speed, ramped up after the stand."""
        ramp = TIMELINE.ramp(t)
        vx, vy, wz = self.p.velocity
        return VelocityCommand(ramp * vx, ramp * vy, ramp * wz)

    def step(self, ctx: RunContext, state: SensorState) -> Command:
        if not self._started:
            self.ctrl.set_start_position(self._start_pos_world_m)
            self.ctrl.reset(state)
            self._t0 = state.t_s
            self._started = True
        t = state.t_s - self._t0
        if not self._gait_on and TIMELINE.gait_started(t):
            self.ctrl.set_gait(self.p.gait, state.t_s)
            self._gait_on = True
            ctx.event(state.t_s, f"gait {self.p.gait} started")
        self.ctrl.set_velocity(self._velocity(t))
        cmd, info = self.ctrl.compute(state, state.t_s)
        if info.mpc_solved:
            ctx.record("/mpc", state.t_s, {"status": info.mpc.status, "build_ms": info.mpc.build_ms,
                                           "solve_ms": info.mpc.solve_ms, "fallback": info.mpc.used_fallback,
                                           "forces_world_n": info.mpc.forces_world_n.ravel(),
                                           "wheel_torque_nm": info.mpc.wheel_torque_nm})
        self._info, self._wheel_cmd_nm = info, cmd.tau_wheel_nm.copy()
        return cmd

    def observe(self, ctx: RunContext, state: SensorState, cmd: Command, truth: GroundTruth | None) -> None:
        """One trace row (logged on TRACE_TOPIC); falls in the estimate (they end the run) and in the truth
        (events; the metrics find them in the trace)."""
        info = self._info
        assert info is not None
        t = state.t_s - self._t0
        est = info.estimate
        est_height = float(est.pos_world_m[2])
        if self.falls_estimated.update(t, est_height, est.rpy_rad[0], est.rpy_rad[1]) is not None:
            ctx.event(state.t_s, f"fell (estimate): {self.falls_estimated.reason}")
        if truth is not None:
            rpy = quat_wxyz_to_rpy(truth.base_quat_wxyz)
            vel, height = truth.base_lin_vel_world_m_s, float(truth.base_pos_world_m[2])
            touched = truth.non_foot_contact
            if self.falls.update(t, height, rpy[0], rpy[1], touched) is not None:
                ctx.event(state.t_s, f"fell: {self.falls.reason}")
        else:
            rpy, vel, height, touched = est.rpy_rad, est.vel_world_m_s, est_height, False
        mpc = info.mpc
        self.trace.append(t_s=t, roll_rad=rpy[0], pitch_rad=rpy[1], yaw_rad=rpy[2], vel_world_m_s=vel,
                          est_vel_world_m_s=est.vel_world_m_s, est_yaw_rad=est.rpy_rad[2], height_m=height,
                          non_foot_contact=touched, wheel_torque_nm=self._wheel_cmd_nm,
                          wheel_speed_rad_s=state.wheel_speed_rad_s,
                          planned_fz_n=mpc.forces_world_n[:, 2] if mpc is not None else 0.0,
                          mpc_fallback=mpc.used_fallback if mpc is not None else False,
                          mpc_build_ms=mpc.build_ms if info.mpc_solved else np.nan,
                          mpc_solve_ms=mpc.solve_ms if info.mpc_solved else np.nan,
                          qp_failures=self.ctrl.mpc.failures)
        ctx.record_trace(TRACE_TOPIC, state.t_s, self.trace)

    def done(self, ctx: RunContext, state: SensorState) -> bool:
        fell_at = self.falls_estimated.fell_at_s
        return fell_at is not None and (state.t_s - self._t0) > fell_at + 0.5

    def metrics(self, ctx: RunContext) -> dict[str, Any]:
        return trace_metrics(self.trace.view(), self.p, ctx.profile, ctx.backend.control_dt_s,
                             ctx.safety_stop is not None)

    @classmethod
    def metrics_from_log(cls, log_path: Path, params: RunMpcParams, profile: Profile) -> RecomputedMetrics:
        """The trace's metrics from the log's trace topic; whether the safety layer stopped the run from the log's
        outcome."""
        from quadcal.record.summarize import summarize

        trace = RunMpcTrace.from_log(log_path, TRACE_TOPIC, RunMpcTrace.shapes(len(profile.wheels)))
        stopped = summarize(log_path).outcome.get("safety_stop") is not None
        return RecomputedMetrics(trace_metrics(trace, params, profile, profile.control.control_dt_s, stopped))

    def targets(self, metrics: dict[str, Any]) -> list[Target]:
        out = [Target("did not fall", not metrics["fell"], metrics.get("fell_reason") or ""),
               Target("no safety stop", not metrics["safety_stop"], "")]
        if self.p.push.active and self.p.push.every_s is None:
            rec = metrics.get("recovery_time_s")
            out.append(Target("recovered to within 0.05 rad", rec is not None,
                              "never" if rec is None else f"{rec:.2f} s after the push"))
        return out

    def plot(self, ctx: RunContext, out_dir: Path) -> list[Path]:
        from quadcal.record.plots import new_figure, save

        tr = self.trace.view()
        t = tr.t_s
        fig, axes = new_figure(4)
        axes[0].plot(t, tr.roll_rad, label="roll")
        axes[0].plot(t, tr.pitch_rad, label="pitch")
        axes[0].set_ylabel("attitude error (rad)")
        axes[0].legend()
        if ctx.profile.wheels:
            tau, spd = tr.wheel_torque_nm, tr.wheel_speed_rad_s * RAD_S_TO_RPM
            for k, w in enumerate(ctx.profile.wheels):
                axes[1].plot(t, tau[:, k], label=f"{w.name}")
                axes[2].plot(t, spd[:, k], label=f"{w.name}")
            axes[1].legend()
        axes[1].set_ylabel("wheel torque (N·m)")
        axes[2].set_ylabel("wheel speed (RPM)")
        fz = tr.planned_fz_n
        for k, leg in enumerate(("FR", "FL", "RR", "RL")):
            axes[3].plot(t, fz[:, k], label=leg, lw=0.8)
        axes[3].set_ylabel("planned f_z (N)")
        axes[3].set_xlabel("time (s)")
        axes[3].legend(ncol=4, fontsize=8)
        paths = [save(fig, out_dir / "run_mpc.png")]
        solved = np.isfinite(tr.mpc_solve_ms)
        if solved.any():
            fig2, (ax,) = new_figure(1)
            ax.hist(tr.mpc_build_ms[solved] + tr.mpc_solve_ms[solved], bins=60)
            ax.set_xlabel("MPC tick: build + solve (ms)")
            ax.set_ylabel("ticks")
            paths.append(save(fig2, out_dir / "mpc_tick_hist.png"))
        return paths
