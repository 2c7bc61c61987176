"""Drop test (thesis §2.7.2): joints locked in the standing pose, the robot falls from a height with an
attitude offset and turns itself upright in mid-air with the reaction wheels alone.

The controller acts on sensors only, the same on a simulator and a robot: it starts when the
accelerometer shows free fall (|specific force| < 2 m/s²), plans wheel torques with the gyrostat
attitude MPC over the predicted fall time T = sqrt(2 h / g), and stops at touchdown (a foot's vertical
contact force above 10 N (quadcal.control.contact_force), or |specific force| above 3 g). In simulation the
locked joints are held by rigid constraints whose torques no sensor reports, so there the joint-torque estimate
sees the landing only through the impact's acceleration of the legs, not as the ground's force.

The physical limit of mid-air reorientation with wheel torque limit τ, wheel momentum limit h and body
inertia I, starting and ending at rest within T: τT²/(4I) when h ≥ τT/2 (bang-bang), else (hT − h²/τ)/I
(torque, coast at the momentum limit, torque back). fraction_of_limit = (|e₀| − |e_T|) / min(|e₀|, limit).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadcal.robot import Command, SensorState, StartPose
from quadcal.control.attitude_mpc import AttitudeController, AttitudeMpc, AttitudeMpcConfig
from quadcal.control.contact_force import ContactForces
from quadcal.control.wheel_hold import wheel_hold_torque_nm
from quadcal.errors import InputError
from quadcal.experiments.base import Experiment, check_seed, RunContext, Target, standing_start
from quadcal.experiments.stats import timing_stats, wheel_speed_max_rpm, wheel_torque_saturation_frac
from quadcal.model.kinematics import RobotKinematics
from quadcal.rotations import quat_wxyz_to_rpy
from quadcal.profile import Profile, ProfileFile
from quadcal.constants import GRAVITY_M_S2
from quadcal.schema import check_fields, param

FREE_FALL_ACC_M_S2 = 2.0
TOUCHDOWN_FOOT_FORCE_N = 10.0
TOUCHDOWN_ACC_M_S2 = 3.0 * GRAVITY_M_S2


@dataclass(frozen=True)
class DropTestParams:
    height_m: float = param(0.5, "--height", "Fall height", range=(0.05, 3.0))
    roll_rad: float = param(0.0, "--roll", "Initial roll offset", range=(-1.2, 1.2))
    pitch_rad: float = param(0.6, "--pitch", "Initial pitch offset", range=(-1.2, 1.2))
    wheels: bool = param(True, "--no-wheels", "Hold the wheels still: the baseline")
    horizon: int = param(20, "--horizon", "Attitude-MPC steps to touchdown", range=(2, 100), unit="steps")
    settle_s: float = param(0.2, None, "Time on the ground after touchdown", range=(0.0, 5.0))
    seed: int = 0  # --seed is every experiment's option (quadcal.cli.common)

    def __post_init__(self) -> None:
        check_fields(self)
        check_seed(self.seed)

    def validate(self, profile: Profile) -> None:
        """Checks that need the profile."""
        if self.wheels and not profile.has_wheels:
            raise InputError(f"profile '{profile.name}' has no wheel module: use --no-wheels or a profile "
                             "with wheels (a1_rw)")


def physical_limit_rad(torque_nm: float, momentum_nms: float, inertia_kgm2: float, fall_time_s: float) -> float:
    """Largest rest-to-rest rotation in time T with torque limit τ and momentum limit h."""
    tau, h, inertia, t = torque_nm, momentum_nms, inertia_kgm2, fall_time_s
    if tau <= 0 or h <= 0 or t <= 0:
        return 0.0
    if h >= tau * t / 2:
        return tau * t * t / (4 * inertia)
    return (h * t - h * h / tau) / inertia


def _wheel_for_axis(profile: Profile, axis: int) -> int | None:
    for i, w in enumerate(profile.wheels):
        if abs(w.axis_in_base[axis]) > 0.99:
            return i
    return None


class DropTest(Experiment):
    name = "drop-test"

    def __init__(self, params: DropTestParams):
        self.p = params
        self.phase = "wait"
        self.t_release: float | None = None
        self.t_touchdown: float | None = None
        self.e0: np.ndarray | None = None
        self.e_touchdown: np.ndarray | None = None
        self.rate_touchdown: np.ndarray | None = None
        self.log: dict[str, list[Any]] = {k: [] for k in ("t", "roll", "pitch", "tau", "speed", "phase")}
        self.solve_ms: list[float] = []
        self.fall_time_pred_s = float(np.sqrt(2 * params.height_m / GRAVITY_M_S2))
        self.max_duration_s = 3.0 * self.fall_time_pred_s + params.settle_s + 1.0

    def start_pose(self, profile_file: ProfileFile) -> StartPose:
        """The stand pose, `height` above standing on the ground, with the initial attitude offset."""
        start = standing_start(profile_file, clearance_m=self.p.height_m)
        return dataclasses.replace(start, base_rpy_rad=(self.p.roll_rad, self.p.pitch_rad, 0.0))

    def setup(self, ctx: RunContext) -> None:
        profile = ctx.profile
        self.q_stand = np.tile(profile.gains.stand_q_rad, 4)
        kin = RobotKinematics(profile)
        self.contact_forces = ContactForces(profile, kin)
        self.inertia = kin.composite_inertia_base(self.q_stand)
        wheels = profile.wheels
        self.spin = np.array([w.spin_inertia_kgm2 for w in wheels])
        self.tau_max = np.array([w.torque_max_nm for w in wheels])
        self.h_max = np.array([w.momentum_max_nms for w in wheels])
        ctx.lock_joints(self.q_stand)
        self.hold = Command.joint_pd(self.q_stand, profile.gains.lock_kp_nm_per_rad,
                                     profile.gains.lock_kd_nm_s_per_rad, len(wheels))
        self.attitude: AttitudeController | None = None
        if self.p.wheels:
            mpc = AttitudeMpc(AttitudeMpcConfig(
                inertia_base_kgm2=self.inertia, wheel_axes_in_base=np.array([w.axis_in_base for w in wheels]),
                wheel_spin_inertia_kgm2=self.spin, torque_max_nm=self.tau_max, momentum_max_nms=self.h_max,
                horizon=self.p.horizon))
            self.attitude = AttitudeController(mpc, self.hold, self.fall_time_pred_s)

    def step(self, ctx: RunContext, state: SensorState) -> Command:
        rpy = quat_wxyz_to_rpy(state.imu_quat_wxyz)
        acc = float(np.linalg.norm(state.imu_acc_m_s2))
        t = state.t_s
        if self.phase == "wait" and acc < FREE_FALL_ACC_M_S2:
            self.phase, self.t_release, self.e0 = "fall", t, rpy[0:2].copy()
            ctx.event(t, f"free fall detected: roll {rpy[0]:.3f} rad, pitch {rpy[1]:.3f} rad")
            if self.attitude is not None:
                self.attitude.reset(state)
        elif self.phase == "fall" and (acc > TOUCHDOWN_ACC_M_S2
                                       or self.contact_forces.vertical_n(state).max() > TOUCHDOWN_FOOT_FORCE_N):
            self.phase, self.t_touchdown, self.e_touchdown = "landed", t, rpy[0:2].copy()
            self.rate_touchdown = state.imu_gyro_rad_s[0:2].copy()
            ctx.event(t, f"touchdown: roll {rpy[0]:.3f} rad, pitch {rpy[1]:.3f} rad")
        cmd = Command(self.hold.tau_joint_nm.copy(), self.hold.q_des_rad, self.hold.dq_des_rad_s,
                      self.hold.kp_nm_per_rad, self.hold.kd_nm_s_per_rad, np.zeros(len(self.spin)))
        if self.phase == "fall":
            if self.attitude is not None:
                cmd, res = self.attitude.compute(state, t)
                self.solve_ms.append(res.solve_ms)
            else:
                cmd.tau_wheel_nm = wheel_hold_torque_nm(state.wheel_speed_rad_s)
        elif self.spin.size:
            cmd.tau_wheel_nm = wheel_hold_torque_nm(state.wheel_speed_rad_s) * (self.phase == "landed")
        self.log["t"].append(t)
        self.log["roll"].append(rpy[0])
        self.log["pitch"].append(rpy[1])
        self.log["tau"].append(cmd.tau_wheel_nm.copy())
        self.log["speed"].append(state.wheel_speed_rad_s.copy())
        self.log["phase"].append(self.phase)
        return cmd

    def done(self, ctx: RunContext, state: SensorState) -> bool:
        return self.t_touchdown is not None and state.t_s >= self.t_touchdown + self.p.settle_s

    def metrics(self, ctx: RunContext) -> dict[str, Any]:
        profile = ctx.profile
        fall_time = None if self.t_touchdown is None or self.t_release is None else self.t_touchdown - self.t_release
        out: dict[str, Any] = {
            "wheels_used": self.p.wheels, "fall_time_s": fall_time,
            "initial_attitude_rad": None if self.e0 is None else {"roll": self.e0[0], "pitch": self.e0[1]},
            "touchdown_attitude_error_rad": None, "physical_limit_rad": None, "fraction_of_limit": None,
        }
        if self.e_touchdown is not None and self.e0 is not None and fall_time is not None:
            e = self.e_touchdown
            out["touchdown_attitude_error_rad"] = {"roll": e[0], "pitch": e[1], "norm": float(np.linalg.norm(e))}
            out["touchdown_rate_rad_s"] = {"roll": self.rate_touchdown[0], "pitch": self.rate_touchdown[1]}
            limits, fractions = {}, {}
            for axis, name in ((0, "roll"), (1, "pitch")):
                k = _wheel_for_axis(profile, axis)
                lim = 0.0 if k is None else physical_limit_rad(
                    self.tau_max[k], self.h_max[k], float(self.inertia[axis, axis]), fall_time)
                limits[name] = lim
                e0 = abs(self.e0[axis])
                denom = min(e0, lim)
                fractions[name] = None if e0 < 1e-3 or denom <= 0 else (e0 - abs(e[axis])) / denom
            out["physical_limit_rad"] = limits
            out["fraction_of_limit"] = fractions
        control = [i for i, ph in enumerate(self.log["phase"]) if ph == "fall"]
        if self.spin.size:
            out["wheel_speed_max_rpm"] = wheel_speed_max_rpm(self.log["speed"])
            out["wheel_torque_saturation_frac"] = wheel_torque_saturation_frac(
                [self.log["tau"][i] for i in control], self.tau_max)
        else:
            out["wheel_speed_max_rpm"] = None
            out["wheel_torque_saturation_frac"] = None
        out["mpc_solve_ms"] = timing_stats(self.solve_ms)
        out["qp_failures"] = 0 if self.attitude is None else self.attitude.mpc.failures
        out["locked_inertia_kgm2"] = {"roll": float(self.inertia[0, 0]), "pitch": float(self.inertia[1, 1])}
        out["contact_force_source"] = self.contact_forces.source.value
        return out

    def targets(self, metrics: dict[str, Any]) -> list[Target]:
        fractions = metrics.get("fraction_of_limit") or {}
        out = []
        if metrics.get("fall_time_s") is None:
            return [Target("touchdown detected", False, "no free fall or no touchdown seen")]
        for axis in ("roll", "pitch"):
            f = fractions.get(axis)
            if f is None:
                continue
            if self.p.wheels:
                out.append(Target(f"{axis} fraction of limit ≥ 0.9", f >= 0.9, f"{f:.3f}"))
            else:
                out.append(Target(f"{axis} baseline keeps its error (|fraction| < 0.1)", abs(f) < 0.1, f"{f:.3f}"))
        return out

    def plot(self, ctx: RunContext, out_dir: Path) -> list[Path]:
        from quadcal.record.plots import new_figure, save

        t = np.array(self.log["t"])
        fig, (ax1, ax2) = new_figure(2)
        ax1.plot(t, self.log["roll"], label="roll error")
        ax1.plot(t, self.log["pitch"], label="pitch error")
        for t_mark, label in ((self.t_release, "release"), (self.t_touchdown, "touchdown")):
            if t_mark is not None:
                ax1.axvline(t_mark, color="k", lw=0.8, ls="--")
                ax1.text(t_mark, ax1.get_ylim()[1], label, fontsize=8, va="top")
        ax1.set_ylabel("attitude error (rad)")
        ax1.legend()
        taus = np.array(self.log["tau"])
        for k, w in enumerate(ctx.profile.wheels):
            ax2.plot(t, taus[:, k], label=f"{w.name} wheel")
        ax2.set_ylabel("wheel torque (N·m)")
        ax2.set_xlabel("time (s)")
        if ctx.profile.wheels:
            ax2.legend()
        return [save(fig, out_dir / "drop_test.png")]
