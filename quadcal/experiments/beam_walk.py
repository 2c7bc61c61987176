"""Beam walking (thesis §2.7.3–2.7.4; Lee et al., ICRA 2023): a narrow trot along a 6 cm beam.

All four footholds lie on the beam's centre line at rest, so the support polygon is a line and roll about it is
underactuated by the legs: the roll wheel, through the wheel-assisted convex MPC and the eq. 2.19 momentum
feedback, keeps the robot upright. Two additions make that hold under pushes and a wrong CoM in the model:

- footholds step aside within the beam (its width less FOOTHOLD_EDGE_MARGIN_M each side) by the eq. 2.20
  velocity step and by −K_ρ ρ_x, moving the support line to where gravity unloads the roll wheel: a 15 N ×
  0.1 s push at trunk height is ≈ 0.42 N·m·s about the line, more than the wheel's 0.38 N·m·s;
- a lateral CoM-error observer (control/line_com_observer.py) corrects the CoM of the controller's model.

`--no-wheels` runs the base MPC with the same gait, observer and footholds as the baseline.

The run fails when a foot leaves the beam top (its centre drops below the top surface), the trunk
touches anything, or the robot tips over; it completes when the base passes the beam's far end − 0.25 m.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadcal.robot import Command, SceneSpec, SensorState, StartPose
from quadcal.control.line_com_observer import LineComObserver, LineSupportState
from quadcal.control.locomotion import LocomotionController, LocomotionInfo, VelocityCommand
from quadcal.errors import InputError
from quadcal.experiments.base import Experiment, RunContext, Target, check_seed
from quadcal.experiments.stats import timing_stats, wheel_speed_max_rpm, wheel_torque_saturation_frac
from quadcal.model.kinematics import RobotKinematics
from quadcal.model.standing import FOOT_RADIUS_M, base_height_m
from quadcal.rotations import quat_wxyz_to_matrix, quat_wxyz_to_rpy
from quadcal.profile import MassProperties, Profile, ProfileFile
from quadcal.safety import SOFT_START_S

STAND_S = SOFT_START_S  # the gait starts once a hardware run's soft start has the gains up
RAMP_S = 1.0
START_X_M = 0.3
END_MARGIN_M = 0.25
OFF_BEAM_DROP_M = 0.025  # a foot centre this far below its standing height is beside the beam top
TIPPED_RAD = 0.8
PUSH_DURATION_S = 0.1
PUSH_INTERVAL_S = (1.0, 2.0)
CONTACT_THRESHOLD_N = 20.0  # leg odometry only from feet loaded above this …
CONTACT_SETTLE_S = 0.03     # … for this long (the touchdown slide is not odometry)
FOOTHOLD_EDGE_MARGIN_M = 0.015  # footholds stay this far inside the beam's edges (foot tracking error)
FOOT_MOMENTUM_STEP_M_PER_NMS = 0.04  # footholds step 15 mm aside at 0.38 N·m·s of roll-wheel momentum
OBSERVER_BANDWIDTH_RAD_S = 15.0  # lateral CoM-error observer (control/line_com_observer.py)


@dataclass(frozen=True)
class BeamWalkParams:
    speed_m_s: float = 0.2
    duration_s: float | None = None
    wheels: bool = True
    beam_width_m: float = 0.06
    beam_length_m: float = 3.0
    beam_height_m: float = 0.3
    push_newtons: float = 0.0
    com_error_mm: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 < self.speed_m_s <= 1.0:
            raise InputError(f"--speed: expected 0 to 1 m/s, got {self.speed_m_s:g}")
        if not 0.01 <= self.beam_width_m <= 1.0:
            raise InputError(f"--beam-width: expected 0.01 to 1 m, got {self.beam_width_m:g}")
        if not 1.0 <= self.beam_length_m <= 20.0:
            raise InputError(f"--beam-length: expected 1 to 20 m, got {self.beam_length_m:g}")
        if not 0.05 <= self.beam_height_m <= 2.0:
            raise InputError(f"--beam-height: expected 0.05 to 2 m, got {self.beam_height_m:g}")
        if not 0.0 <= self.push_newtons <= 500.0:
            raise InputError(f"--push-newtons: expected 0 to 500 N, got {self.push_newtons:g}")
        if not -50.0 <= self.com_error_mm <= 50.0:
            raise InputError(f"--com-error-mm: expected at most 50 mm, got {self.com_error_mm:g}")
        if self.duration_s is not None and not 1.0 <= self.duration_s <= 600.0:
            raise InputError(f"--duration: expected 1 to 600 s, got {self.duration_s:g}")
        check_seed(self.seed)

    @property
    def run_duration_s(self) -> float:
        """Default: long enough to cross at the commanded speed, plus the start and a margin."""
        if self.duration_s is not None:
            return self.duration_s
        return STAND_S + RAMP_S + (self.beam_length_m - START_X_M - END_MARGIN_M) / self.speed_m_s + 2.0

    def validate(self, profile: Profile) -> None:
        if self.wheels and not profile.has_wheels:
            raise InputError(f"profile '{profile.name}' has no wheel module: use --no-wheels or a1_rw")
        if "narrow-trot" not in profile.gaits:
            raise InputError(f"profile '{profile.name}' has no 'narrow-trot' gait")


def with_com_error(profile: Profile, error_mm: float) -> Profile:
    """The controller's belief with its CoM shifted by error_mm along base +y (the simulated robot is unchanged)."""
    mp = profile.mass_properties
    x, y, z = mp.com_offset_in_base_m
    shifted = MassProperties(com_offset_in_base_m=(x, y + error_mm * 1e-3, z), inertia_kgm2=mp.inertia_kgm2)
    return dataclasses.replace(profile, mass_properties=shifted)


def narrow_stand_q(kin: RobotKinematics, q_stand: np.ndarray, height_m: float) -> np.ndarray:
    """Joint angles with all four feet under the base's centre line at the given base height."""
    feet = kin.foot_positions_base(q_stand)
    target = np.column_stack([feet[:, 0], np.zeros(4), np.full(4, -(height_m - FOOT_RADIUS_M))])
    return kin.leg_ik(target, q_stand)


def foothold_half_width_m(beam_width_m: float) -> float:
    """Half-width of the band around the centre line that footholds may use: the beam less an edge margin."""
    return max(0.0, beam_width_m / 2 - FOOTHOLD_EDGE_MARGIN_M)


class BeamWalk(Experiment):
    name = "beam-walk"

    def __init__(self, params: BeamWalkParams):
        self.p = params
        self.max_duration_s = params.run_duration_s
        self.rows: dict[str, list[Any]] = {k: [] for k in ("t", "x", "roll", "rho_x", "tau_w", "speed_w", "feet_y",
                                                         "com_bias_y")}
        self.tick_ms: list[float] = []
        self.failed_at: float | None = None
        self.fail_reason = ""
        self.completed_at: float | None = None
        self._push_on = False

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
        q = narrow_stand_q(kin, np.tile(profile.gains.stand_q_rad, 4), profile.mpc.body_height_m)
        height = self.p.beam_height_m + base_height_m(kin, q)
        return StartPose(base_pos_world_m=(START_X_M, 0.0, height), q_joint_rad=tuple(q))

    def setup(self, ctx: RunContext) -> None:
        profile = ctx.profile
        belief = with_com_error(profile, self.p.com_error_mm) if self.p.com_error_mm else profile
        narrow = dataclasses.replace(belief, mpc=profile.mpc_narrow)  # weights for a line support
        self.ctrl = LocomotionController(narrow, ctx.backend.control_dt_s, use_wheels=self.p.wheels,
                                         contact_threshold_n=CONTACT_THRESHOLD_N, contact_settle_s=CONTACT_SETTLE_S)
        self.ctrl.line_y_world_m = 0.0
        self.ctrl.line_half_width_m = foothold_half_width_m(self.p.beam_width_m)
        self.ctrl.line_k_momentum_m_per_nms = FOOT_MOMENTUM_STEP_M_PER_NMS
        cfg = self.ctrl.mpc.cfg
        self.observer = LineComObserver(cfg.mass_kg, float(cfg.inertia_base_kgm2[0, 0]), 0.0, FOOT_RADIUS_M,
                                        OBSERVER_BANDWIDTH_RAD_S)
        self.spin = np.array([w.spin_inertia_kgm2 for w in profile.wheels])
        self.tau_max = np.array([w.torque_max_nm for w in profile.wheels])
        self.roll_wheel = next((i for i, w in enumerate(profile.wheels) if w.name == "roll"), None)
        self.rng = np.random.default_rng(self.p.seed)
        self._next_push = STAND_S + RAMP_S + self.rng.uniform(*PUSH_INTERVAL_S)
        self._push_end = -1.0
        self._push_sign = 1.0
        self._start_pos_world_m = np.asarray(self.start_pose(ctx.profile_file).base_pos_world_m)  # not in a tick
        self._started = self._gait_on = False
        self._t0 = 0.0

    def step(self, ctx: RunContext, state: SensorState) -> Command:
        if not self._started:
            self.ctrl.set_start_position(self._start_pos_world_m)
            self.ctrl.reset(state)
            self._t0, self._started = state.t_s, True
        t = state.t_s - self._t0
        if not self._gait_on and t >= STAND_S:
            self.ctrl.set_gait("narrow-trot", state.t_s)
            self._gait_on = True
        self._pushes(ctx, t)
        ramp = float(np.clip((t - STAND_S) / RAMP_S, 0.0, 1.0))
        vx = 0.0 if self.completed_at is not None else ramp * self.p.speed_m_s
        self.ctrl.set_velocity(VelocityCommand(vx, 0.0, 0.0))
        cmd, info = self.ctrl.compute(state, state.t_s)
        if info.mpc_solved:
            self.tick_ms.append(info.mpc.build_ms + info.mpc.solve_ms)
        self._observe_com_error(state, info)
        self._observe(ctx, state, t, cmd)
        return cmd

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
        self.ctrl.com_correction_base_m = np.array([0.0, bias_y, 0.0])

    def _roll_momentum_nms(self, state: SensorState) -> float:
        """ρ_x: the roll wheel's momentum (0 without a roll wheel)."""
        if self.roll_wheel is None:
            return 0.0
        return float(self.spin[self.roll_wheel] * state.wheel_speed_rad_s[self.roll_wheel])

    def _pushes(self, ctx: RunContext, t: float) -> None:
        if self.p.push_newtons <= 0:
            return
        if not self._push_on and t >= self._next_push:
            truth = ctx.backend.truth()
            if truth is None:
                raise InputError("--push-newtons needs a simulator backend")
            self._push_sign = self.rng.choice([-1.0, 1.0])
            push_base_n = np.array([0.0, self._push_sign * self.p.push_newtons, 0.0])
            force = quat_wxyz_to_matrix(truth.base_quat_wxyz) @ push_base_n
            ctx.backend.apply_wrench("trunk", force, np.zeros(3))
            self._push_on, self._push_end = True, t + PUSH_DURATION_S
            ctx.event(ctx.backend.read_state().t_s, f"push {self._push_sign * self.p.push_newtons:+.0f} N along body y")
        elif self._push_on and t >= self._push_end:
            ctx.backend.apply_wrench("trunk", np.zeros(3), np.zeros(3))
            self._push_on = False
            self._next_push = t + self.rng.uniform(*PUSH_INTERVAL_S)

    def _observe(self, ctx: RunContext, state: SensorState, t: float, cmd: Command) -> None:
        truth = ctx.backend.truth()
        if truth is None:
            rpy = quat_wxyz_to_rpy(state.imu_quat_wxyz)
            x, feet_y = float(self.ctrl.estimator.x[0]), np.full(4, np.nan)
        else:
            rpy = quat_wxyz_to_rpy(truth.base_quat_wxyz)
            x, feet_y = float(truth.base_pos_world_m[0]), truth.foot_pos_world_m[:, 1].copy()
            self._check(ctx, state, t, truth, rpy)
        rho_x = self._roll_momentum_nms(state)
        r = self.rows
        r["t"].append(t)
        r["x"].append(x)
        r["roll"].append(rpy[0])
        r["rho_x"].append(rho_x)
        r["tau_w"].append(cmd.tau_wheel_nm.copy())
        r["speed_w"].append(state.wheel_speed_rad_s.copy())
        r["feet_y"].append(feet_y)
        r["com_bias_y"].append(self.observer.bias_y_m)

    def _check(self, ctx: RunContext, state: SensorState, t: float, truth: Any, rpy: np.ndarray) -> None:
        if self.failed_at is not None:
            return
        reason = ""
        if truth.foot_pos_world_m[:, 2].min() < self.p.beam_height_m + FOOT_RADIUS_M - OFF_BEAM_DROP_M:
            reason = "a foot stepped off the beam"
        elif truth.non_foot_contact:
            reason = "a body other than a foot touched the beam or the ground"
        elif max(abs(rpy[0]), abs(rpy[1])) > TIPPED_RAD:
            reason = f"tipped over (roll {rpy[0]:.2f}, pitch {rpy[1]:.2f} rad)"
        if reason:
            self.failed_at, self.fail_reason = t, reason
            ctx.event(state.t_s, f"failed: {reason}")
        elif self.completed_at is None and truth.base_pos_world_m[0] >= self.p.beam_length_m - END_MARGIN_M:
            self.completed_at = t
            ctx.event(state.t_s, "reached the far end of the beam")

    def done(self, ctx: RunContext, state: SensorState) -> bool:
        t = state.t_s - self._t0
        return (self.failed_at is not None and t > self.failed_at + 0.1) or \
            (self.completed_at is not None and t > self.completed_at + 0.5)

    def metrics(self, ctx: RunContext) -> dict[str, Any]:
        r = {k: np.asarray(v) for k, v in self.rows.items()}
        t = r["t"]
        walking = t >= STAND_S
        upto = t <= (self.failed_at if self.failed_at is not None else np.inf)
        sel = walking & upto
        out: dict[str, Any] = {
            "completed": self.completed_at is not None and self.failed_at is None,
            "fell": self.failed_at is not None, "fail_reason": self.fail_reason or None,
            "time_s": self.completed_at if self.completed_at is not None else (float(t[-1]) if t.size else 0.0),
            "distance_m": float(r["x"].max() - START_X_M) if t.size else 0.0,
            "max_roll_error_rad": float(np.abs(r["roll"][sel]).max()) if sel.any() else None,
            "rms_roll_error_rad": float(np.sqrt(np.mean(r["roll"][sel] ** 2))) if sel.any() else None,
            "foot_lateral_error_max_m": (float(np.nanmax(np.abs(np.stack(r["feet_y"])[sel])))
                                         if sel.any() and np.isfinite(np.stack(r["feet_y"])).any() else None),
            "com_error_estimate_mm": -1e3 * self.observer.bias_y_m,  # model − true, as --com-error-mm
            "wheels_used": self.p.wheels, "mpc_tick_ms": timing_stats(self.tick_ms),
            "qp_failures": self.ctrl.mpc.failures,
        }
        if ctx.profile.wheels and t.size:
            out["wheel_speed_max_rpm"] = wheel_speed_max_rpm(r["speed_w"])
            out["wheel_torque_saturation_frac"] = wheel_torque_saturation_frac(r["tau_w"], self.tau_max)
        else:
            out["wheel_speed_max_rpm"] = out["wheel_torque_saturation_frac"] = None
        return out

    def targets(self, metrics: dict[str, Any]) -> list[Target]:
        return [Target("completed the beam", metrics["completed"], metrics.get("fail_reason") or
                       f"{metrics['distance_m']:.2f} m in {metrics['time_s']:.1f} s")]

    def plot(self, ctx: RunContext, out_dir: Path) -> list[Path]:
        from quadcal.record.plots import new_figure, save

        r = self.rows
        t = np.asarray(r["t"])
        fig, axes = new_figure(4)
        axes[0].plot(t, r["roll"])
        axes[0].set_ylabel("roll error (rad)")
        axes[1].plot(t, r["rho_x"])
        axes[1].set_ylabel("roll-wheel momentum (N·m·s)")
        axes[2].plot(t, -1e3 * np.asarray(r["com_bias_y"]))
        axes[2].axhline(self.p.com_error_mm, color="0.5", ls="--", lw=0.8)
        axes[2].set_ylabel("CoM error estimate (mm)")
        feet = np.stack(r["feet_y"])
        for k, leg in enumerate(("FR", "FL", "RR", "RL")):
            axes[3].plot(t, feet[:, k] * 1e3, label=leg, lw=0.8)
        half = self.p.beam_width_m / 2 * 1e3
        axes[3].axhspan(-half, half, color="0.85", zorder=0)
        axes[3].set_ylabel("foot y (mm)")
        axes[3].set_xlabel("time (s)")
        axes[3].legend(ncol=4, fontsize=8)
        return [save(fig, out_dir / "beam_walk.png")]
