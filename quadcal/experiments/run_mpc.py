"""Trot under the convex MPC, with or without the reaction wheels, and take an impulse (thesis §2.7.1).

Timeline: standing for the hardware soft start's SOFT_START_S (MPC on four feet; the same on every backend, so
the gait starts on full gains everywhere), then the gait, the commanded speed ramped in over 1 s.
The impulse F along a body axis for d seconds at t_imp is applied by the simulator at a point of the trunk;
it is a disturbance, not a control input, so it uses the simulator's pose. Metrics come from ground truth
when the backend has it (MuJoCo), else from the estimator; `estimated_distance_m` and
`estimated_mean_speed_error_mps` come from the estimator on every backend (what a run on the robot can compare).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadcal.robot import Command, SensorState, StartPose
from quadcal.control.locomotion import LocomotionController, VelocityCommand
from quadcal.errors import InputError
from quadcal.experiments.base import Experiment, RunContext, Target, check_seed, standing_start
from quadcal.experiments.stats import timing_stats, wheel_speed_max_rpm, wheel_torque_saturation_frac
from quadcal.rotations import quat_wxyz_to_matrix, quat_wxyz_to_rpy
from quadcal.profile import Profile, ProfileFile
from quadcal.safety import SOFT_START_S
from quadcal.units import RAD_S_TO_RPM

STAND_S = SOFT_START_S  # the gait starts once a hardware run's soft start has the gains up
RAMP_S = 1.0
FELL_HEIGHT_M = 0.12
FELL_ATTITUDE_RAD = 1.0
RECOVERED_RAD = 0.05
AXES = {"x": 0, "y": 1, "z": 2}
IMPULSE_POINT_MAX_M = 0.5  # the trunk is 0.27 × 0.19 × 0.11 m
MPC_RATE_MAX_HZ = 10_000.0  # the fastest control tick a profile allows (control_dt_s ≥ 1e-4 s)


@dataclass(frozen=True)
class RunMpcParams:
    gait: str = "trot"
    speed: tuple[float, float, float] = (0.3, 0.0, 0.0)
    duration_s: float = 10.0
    wheels: bool = True
    mpc_rate_hz: float | None = None
    impulse_n: float = 0.0
    impulse_axis: str = "y"
    impulse_time_s: float = 3.6
    impulse_duration_s: float = 0.05
    impulse_point_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    seed: int = 0

    def __post_init__(self) -> None:
        if not STAND_S < self.duration_s <= 600:
            raise InputError(f"--duration: expected more than the {STAND_S:g} s stand and at most 600 s, "
                             f"got {self.duration_s:g}")
        if self.impulse_axis not in AXES:
            raise InputError(f"--impulse-axis: expected x, y or z, got '{self.impulse_axis}'")
        if not 0 < self.impulse_duration_s <= 1.0:
            raise InputError(f"--impulse-duration: expected 0 to 1 s, got {self.impulse_duration_s:g}")
        if not -5000 <= self.impulse_n <= 5000:
            raise InputError(f"--impulse: expected at most 5000 N, got {self.impulse_n:g}")
        if self.impulse_n != 0 and not 0 <= self.impulse_time_s <= self.duration_s - self.impulse_duration_s:
            raise InputError(f"--impulse-time: expected the impulse within the run, 0 to "
                             f"{self.duration_s - self.impulse_duration_s:g} s, got {self.impulse_time_s:g}")
        if not all(-IMPULSE_POINT_MAX_M <= v <= IMPULSE_POINT_MAX_M for v in self.impulse_point_m):
            raise InputError(f"--impulse-point: expected each coordinate within ±{IMPULSE_POINT_MAX_M:g} m of the "
                             f"trunk's origin, got {' '.join(f'{v:g}' for v in self.impulse_point_m)}")
        if self.mpc_rate_hz is not None and not 0 < self.mpc_rate_hz <= MPC_RATE_MAX_HZ:
            raise InputError(f"--mpc-rate: expected a positive rate of at most {MPC_RATE_MAX_HZ:g} Hz, "
                             f"got {self.mpc_rate_hz:g}")
        if not all(-2.0 <= v <= 2.0 for v in self.speed):
            raise InputError(f"--speed: expected |v| ≤ 2 m/s (or rad/s), got {' '.join(f'{v:g}' for v in self.speed)}")
        check_seed(self.seed)

    def validate(self, profile: Profile) -> None:
        if self.gait not in profile.gaits:
            raise InputError(f"--gait: '{self.gait}' is not in profile '{profile.name}' "
                             f"(known: {', '.join(sorted(profile.gaits))})")
        if self.wheels and not profile.has_wheels:
            raise InputError(f"profile '{profile.name}' has no wheel module: use --no-wheels or a1_rw")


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


class RunMpc(Experiment):
    name = "run-mpc"

    def __init__(self, params: RunMpcParams):
        self.p = params
        self.max_duration_s = params.duration_s
        self.rows: dict[str, list[Any]] = {k: [] for k in (
            "t", "roll", "pitch", "yaw", "vel", "est_vel", "est_yaw", "height", "tau_w", "speed_w", "fz",
            "status")}
        self.build_ms: list[float] = []
        self.solve_ms: list[float] = []
        self.fell_at: float | None = None
        self.fell_reason = ""
        self._impulse_on = False

    def start_pose(self, profile_file: ProfileFile) -> StartPose:
        return standing_start(profile_file)

    def setup(self, ctx: RunContext) -> None:
        profile = ctx.profile
        dt = ctx.backend.control_dt_s
        every = 1 if self.p.mpc_rate_hz is None else max(1, int(round(1.0 / (self.p.mpc_rate_hz * dt))))
        self.ctrl = LocomotionController(profile, dt, use_wheels=self.p.wheels, mpc_every=every)
        self.tau_max = np.array([w.torque_max_nm for w in profile.wheels])
        # The start pose needs the kinematics model: load it here, not in the first tick (a hardware
        # watchdog counts that tick's time).
        self._start_pos_world_m = np.asarray(self.start_pose(ctx.profile_file).base_pos_world_m)
        self._started = False
        self._gait_on = False
        self._t0 = 0.0

    def _velocity(self, t: float) -> VelocityCommand:
        """The commanded speed, ramped up over RAMP_S after the stand."""
        ramp = min(max((t - STAND_S) / RAMP_S, 0.0), 1.0)
        vx, vy, wz = self.p.speed
        return VelocityCommand(ramp * vx, ramp * vy, ramp * wz)

    def step(self, ctx: RunContext, state: SensorState) -> Command:
        if not self._started:
            self.ctrl.set_start_position(self._start_pos_world_m)
            self.ctrl.reset(state)
            self._t0 = state.t_s
            self._started = True
        t = state.t_s - self._t0
        if not self._gait_on and t >= STAND_S:
            self.ctrl.set_gait(self.p.gait, state.t_s)
            self._gait_on = True
            ctx.event(state.t_s, f"gait {self.p.gait} started")
        self._disturb(ctx, t)
        self.ctrl.set_velocity(self._velocity(t))
        cmd, info = self.ctrl.compute(state, state.t_s)
        if info.mpc_solved:
            self.build_ms.append(info.mpc.build_ms)
            self.solve_ms.append(info.mpc.solve_ms)
            ctx.record("/mpc", state.t_s, {"status": info.mpc.status, "build_ms": info.mpc.build_ms,
                                           "solve_ms": info.mpc.solve_ms, "fallback": info.mpc.used_fallback,
                                           "forces_world_n": info.mpc.forces_world_n.ravel(),
                                           "wheel_torque_nm": info.mpc.wheel_torque_nm})
        self._log(ctx, state, t, cmd, info)
        return cmd

    def _disturb(self, ctx: RunContext, t: float) -> None:
        p = self.p
        active = p.impulse_n != 0 and p.impulse_time_s <= t < p.impulse_time_s + p.impulse_duration_s
        if active == self._impulse_on:
            return
        truth = ctx.backend.truth()
        if truth is None:
            raise InputError("--impulse needs a simulator backend (a real robot is pushed by hand)")
        axis = np.zeros(3)
        axis[AXES[p.impulse_axis]] = 1.0
        force = quat_wxyz_to_matrix(truth.base_quat_wxyz) @ axis * p.impulse_n if active else np.zeros(3)
        ctx.backend.apply_wrench("trunk", force, np.zeros(3), np.asarray(p.impulse_point_m))
        self._impulse_on = active
        if active:
            ctx.event(ctx.backend.read_state().t_s,
                      f"impulse {p.impulse_n:g} N along body {p.impulse_axis} for {p.impulse_duration_s:g} s")

    def _log(self, ctx: RunContext, state: SensorState, t: float, cmd: Command, info: Any) -> None:
        truth = ctx.backend.truth()
        if truth is not None:
            rpy = quat_wxyz_to_rpy(truth.base_quat_wxyz)
            vel, height = truth.base_lin_vel_world_m_s, float(truth.base_pos_world_m[2])
            if self.fell_at is None:
                if height < FELL_HEIGHT_M or max(abs(rpy[0]), abs(rpy[1])) > FELL_ATTITUDE_RAD:
                    self.fell_at, self.fell_reason = t, f"height {height:.3f} m, roll {rpy[0]:.2f}, pitch {rpy[1]:.2f}"
                elif truth.non_foot_contact:
                    self.fell_at, self.fell_reason = t, "a body other than a foot touched the ground"
                if self.fell_at is not None:
                    ctx.event(state.t_s, f"fell: {self.fell_reason}")
        else:
            rpy, vel, height = info.estimate.rpy_rad, info.estimate.vel_world_m_s, float(info.estimate.pos_world_m[2])
        r = self.rows
        r["t"].append(t)
        r["roll"].append(rpy[0])
        r["pitch"].append(rpy[1])
        r["yaw"].append(rpy[2])
        r["vel"].append(vel.copy())
        r["est_vel"].append(info.estimate.vel_world_m_s.copy())
        r["est_yaw"].append(info.estimate.rpy_rad[2])
        r["height"].append(height)
        r["tau_w"].append(cmd.tau_wheel_nm.copy())
        r["speed_w"].append(state.wheel_speed_rad_s.copy())
        r["fz"].append(info.mpc.forces_world_n[:, 2].copy() if info.mpc is not None else np.zeros(4))
        r["status"].append(info.mpc.used_fallback if info.mpc is not None else False)

    def done(self, ctx: RunContext, state: SensorState) -> bool:
        return self.fell_at is not None and (state.t_s - self._t0) > self.fell_at + 0.5

    def metrics(self, ctx: RunContext) -> dict[str, Any]:
        r = {k: np.asarray(v) for k, v in self.rows.items()}
        t = r["t"]
        walking = t >= STAND_S
        roll, pitch = r["roll"], r["pitch"]
        att = np.hypot(roll, pitch)
        recovery = None
        if self.p.impulse_n and t.size:
            end = self.p.impulse_time_s + self.p.impulse_duration_s
            after = t >= end
            if after.any() and self.fell_at is None:
                outside = np.flatnonzero(after & (att > RECOVERED_RAD))
                recovery = 0.0 if outside.size == 0 else (float(t[outside[-1]] - end) + ctx.backend.control_dt_s
                                                          if outside[-1] < len(t) - 1 else None)
        ramped = t >= STAND_S + RAMP_S
        dt = ctx.backend.control_dt_s
        speed_err, distance = _tracking(r["vel"], r["yaw"], ramped, self.p.speed, dt)
        est_speed_err, est_distance = _tracking(r["est_vel"], r["est_yaw"], ramped, self.p.speed, dt)
        out: dict[str, Any] = {
            "fell": self.fell_at is not None, "fell_at_s": self.fell_at, "fell_reason": self.fell_reason or None,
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
            out["wheel_torque_saturation_frac"] = wheel_torque_saturation_frac(r["tau_w"], self.tau_max)
            out["wheel_speed_max_rpm"] = wheel_speed_max_rpm(r["speed_w"])
        else:
            out["wheel_torque_saturation_frac"] = None
            out["wheel_speed_max_rpm"] = None
        return out

    def targets(self, metrics: dict[str, Any]) -> list[Target]:
        out = [Target("did not fall", not metrics["fell"], metrics.get("fell_reason") or "")]
        if self.p.impulse_n:
            rec = metrics.get("recovery_time_s")
            out.append(Target("recovered to within 0.05 rad", rec is not None,
                              "never" if rec is None else f"{rec:.2f} s after the impulse"))
        return out

    def plot(self, ctx: RunContext, out_dir: Path) -> list[Path]:
        from quadcal.record.plots import new_figure, save

        r = self.rows
        t = np.asarray(r["t"])
        fig, axes = new_figure(4)
        axes[0].plot(t, r["roll"], label="roll")
        axes[0].plot(t, r["pitch"], label="pitch")
        axes[0].set_ylabel("attitude error (rad)")
        axes[0].legend()
        if ctx.profile.wheels:
            tau, spd = np.stack(r["tau_w"]), np.stack(r["speed_w"]) * RAD_S_TO_RPM
            for k, w in enumerate(ctx.profile.wheels):
                axes[1].plot(t, tau[:, k], label=f"{w.name}")
                axes[2].plot(t, spd[:, k], label=f"{w.name}")
            axes[1].legend()
        axes[1].set_ylabel("wheel torque (N·m)")
        axes[2].set_ylabel("wheel speed (RPM)")
        fz = np.stack(r["fz"])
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
