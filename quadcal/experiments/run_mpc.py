"""Trot under the convex MPC, with or without the reaction wheels, and take a push (thesis §2.7.1).

Timeline (quadcal.experiments.timeline): standing for the hardware soft start, then the gait, the commanded speed
ramped in over 1 s. The push (quadcal.experiments.disturbances; by default F along body y for 0.05 s at 3.6 s) is
the simulator's. A fall seen in the estimate ends the run half a second later. Metrics come from the trace:
ground truth when the backend has it (MuJoCo), else the estimator; `estimated_distance_m` and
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
from quadcal.control.locomotion import LocomotionController, LocomotionInfo, VelocityCommand
from quadcal.experiments.base import Experiment, RunContext, Target, standing_start
from quadcal.experiments.disturbances import Disturbances
from quadcal.experiments.falls import FallDetector
from quadcal.experiments.stats import timing_stats, wheel_speed_max_rpm, wheel_torque_saturation_frac
from quadcal.experiments.trace import Trace
from quadcal.experiments.walking_params import TIMELINE, RunMpcParams
from quadcal.rotations import quat_wxyz_to_rpy
from quadcal.profile import FallThresholds, ProfileFile
from quadcal.units import RAD_S_TO_RPM

RECOVERED_RAD = 0.05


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
    estimate; the estimate's velocity and yaw; the controller's wheel torques (before the safety layer) and the
    wheel speeds; the MPC's planned vertical foot forces."""

    t_s: np.ndarray
    roll_rad: np.ndarray
    pitch_rad: np.ndarray
    yaw_rad: np.ndarray
    vel_world_m_s: np.ndarray
    est_vel_world_m_s: np.ndarray
    est_yaw_rad: np.ndarray
    height_m: np.ndarray
    wheel_torque_nm: np.ndarray
    wheel_speed_rad_s: np.ndarray
    planned_fz_n: np.ndarray
    mpc_fallback: np.ndarray
    DTYPES = {"mpc_fallback": bool}

    @classmethod
    def for_run(cls, duration_s: float, dt_s: float, n_wheels: int) -> "RunMpcTrace":
        return cls.allocate(int(np.ceil(duration_s / dt_s)) + 2, {
            "t_s": (), "roll_rad": (), "pitch_rad": (), "yaw_rad": (), "vel_world_m_s": (3,),
            "est_vel_world_m_s": (3,), "est_yaw_rad": (), "height_m": (), "wheel_torque_nm": (n_wheels,),
            "wheel_speed_rad_s": (n_wheels,), "planned_fz_n": (4,), "mpc_fallback": ()})


class RunMpc(Experiment):
    name = "run-mpc"

    def __init__(self, params: RunMpcParams):
        self.p = params
        self.max_duration_s = params.duration_s
        self.trace = RunMpcTrace.for_run(params.duration_s, params.duration_s, 0)  # sized in setup
        self.build_ms: list[float] = []
        self.solve_ms: list[float] = []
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
        every = 1 if self.p.mpc_rate_hz is None else max(1, int(round(1.0 / (self.p.mpc_rate_hz * dt))))
        self.ctrl = LocomotionController(profile, dt, use_wheels=self.p.wheels, mpc_every=every)
        self.tau_max = np.array([w.torque_max_nm for w in profile.wheels])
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
            self.build_ms.append(info.mpc.build_ms)
            self.solve_ms.append(info.mpc.solve_ms)
            ctx.record("/mpc", state.t_s, {"status": info.mpc.status, "build_ms": info.mpc.build_ms,
                                           "solve_ms": info.mpc.solve_ms, "fallback": info.mpc.used_fallback,
                                           "forces_world_n": info.mpc.forces_world_n.ravel(),
                                           "wheel_torque_nm": info.mpc.wheel_torque_nm})
        self._info, self._wheel_cmd_nm = info, cmd.tau_wheel_nm.copy()
        return cmd

    def observe(self, ctx: RunContext, state: SensorState, cmd: Command, truth: GroundTruth | None) -> None:
        """One trace row; falls in the estimate (they end the run) and in the truth (they grade it)."""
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
            if self.falls.update(t, height, rpy[0], rpy[1], truth.non_foot_contact) is not None:
                ctx.event(state.t_s, f"fell: {self.falls.reason}")
        else:
            rpy, vel, height = est.rpy_rad, est.vel_world_m_s, est_height
        mpc = info.mpc
        self.trace.append(t_s=t, roll_rad=rpy[0], pitch_rad=rpy[1], yaw_rad=rpy[2], vel_world_m_s=vel,
                          est_vel_world_m_s=est.vel_world_m_s, est_yaw_rad=est.rpy_rad[2], height_m=height,
                          wheel_torque_nm=self._wheel_cmd_nm, wheel_speed_rad_s=state.wheel_speed_rad_s,
                          planned_fz_n=mpc.forces_world_n[:, 2] if mpc is not None else 0.0,
                          mpc_fallback=mpc.used_fallback if mpc is not None else False)

    def done(self, ctx: RunContext, state: SensorState) -> bool:
        fell_at = self.falls_estimated.fell_at_s
        return fell_at is not None and (state.t_s - self._t0) > fell_at + 0.5

    def metrics(self, ctx: RunContext) -> dict[str, Any]:
        tr = self.trace.view()
        t = tr.t_s
        walking = TIMELINE.walking(t)
        roll, pitch = tr.roll_rad, tr.pitch_rad
        att = np.hypot(roll, pitch)
        recovery = None
        push = self.p.push
        if push.active and push.every_s is None and t.size:
            end = push.at_s + push.duration_s  # type: ignore[operator]
            after = t >= end
            if after.any() and not self.falls.fell:
                outside = np.flatnonzero(after & (att > RECOVERED_RAD))
                recovery = 0.0 if outside.size == 0 else (float(t[outside[-1]] - end) + ctx.backend.control_dt_s
                                                          if outside[-1] < len(t) - 1 else None)
        ramped = TIMELINE.ramped(t)
        dt = ctx.backend.control_dt_s
        speed_err, distance = _tracking(tr.vel_world_m_s, tr.yaw_rad, ramped, self.p.velocity, dt)
        est_speed_err, est_distance = _tracking(tr.est_vel_world_m_s, tr.est_yaw_rad, ramped, self.p.velocity, dt)
        out: dict[str, Any] = {
            "fell": self.falls.fell, "fell_at_s": self.falls.fell_at_s, "fell_reason": self.falls.reason or None,
            "safety_stop": ctx.safety_stop is not None,
            "survived": not self.falls.fell and ctx.safety_stop is None,
            "wheels_used": self.p.wheels,
            "peak_roll_error_rad": float(np.abs(roll[walking]).max()) if walking.any() else None,
            "peak_pitch_error_rad": float(np.abs(pitch[walking]).max()) if walking.any() else None,
            "rms_attitude_error_rad": float(np.sqrt(np.mean(att[walking] ** 2))) if walking.any() else None,
            "recovery_time_s": recovery,
            "mean_speed_error_mps": speed_err, "distance_m": distance,
            "estimated_mean_speed_error_mps": est_speed_err, "estimated_distance_m": est_distance,
            "mpc_build_ms": timing_stats(self.build_ms), "mpc_solve_ms": timing_stats(self.solve_ms),
            "mpc_tick_ms": timing_stats(np.add(self.build_ms, self.solve_ms).tolist()),
            "qp_failures": self.ctrl.mpc.failures,
        }
        if ctx.profile.wheels and t.size:
            out["wheel_torque_saturation_frac"] = wheel_torque_saturation_frac(tr.wheel_torque_nm, self.tau_max)
            out["wheel_speed_max_rpm"] = wheel_speed_max_rpm(tr.wheel_speed_rad_s)
        else:
            out["wheel_torque_saturation_frac"] = None
            out["wheel_speed_max_rpm"] = None
        return out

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
        if self.solve_ms:
            fig2, (ax,) = new_figure(1)
            ax.hist(np.add(self.build_ms, self.solve_ms), bins=60)
            ax.set_xlabel("MPC tick: build + solve (ms)")
            ax.set_ylabel("ticks")
            paths.append(save(fig2, out_dir / "mpc_tick_hist.png"))
        return paths
