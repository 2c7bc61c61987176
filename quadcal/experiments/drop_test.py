"""Drop test (thesis §2.7.2): joints locked in the standing pose, the robot falls from a height with an
attitude offset and turns itself upright in mid-air with the reaction wheels alone.

The controller acts on sensors only, the same on a simulator and a robot: it starts when the
accelerometer shows free fall (|specific force| < 2 m/s²), drives each wheel with the time-optimal bang-bang
law (quadcal.control.attitude_bang_bang) re-planned every tick over the predicted fall time T = sqrt(2 h / g),
and stops at touchdown (a foot's vertical contact force above 10 N (quadcal.control.contact_force), or
|specific force| above 3 g). In simulation the locked joints are held rigidly, so the joint torques, and with
them the joint-torque estimate of the contact force, hardly see the landing: there the accelerometer decides.

The physical limit per axis, with wheel torque limit τ, momentum limit h (spin inertia × speed limit), the
locked robot's inertia I about the axis and the wheel's spin inertia J, body and wheel at rest at release and T
the measured fall time (release to touchdown). The torque turns the body against I − J (the wheel's own spin
inertia does not turn with it) while the momentum limit bounds the body rate at h/I:
  - free end (the body may still turn at touchdown; what a fall can remove): full torque until the wheel
    saturates, then coast: τT²/(2(I−J)) when h ≥ τT·I/(I−J), else (hT − h²(I−J)/(2τI))/I;
  - rest to rest (`rest_to_rest_limit_rad`, for reference): τT²/(4(I−J)) when h ≥ τT·I/(2(I−J)), else
    (hT − h²(I−J)/(τI))/I.
With J = 0 these are FACTS §2's τT²/(2I), (hT − h²/(2τ))/I and τT²/(4I), (hT − h²/τ)/I.
fraction_of_limit = (|e₀| − |e_T|) / min(|e₀|, free-end limit), e the attitude error: on a simulator the true
attitude (ground truth grades the run), on a robot the IMU's; `estimated_touchdown_attitude_error_rad` is what
the IMU's onboard filter reported at touchdown, so the two show what the estimate costs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadcal.robot import Command, GroundTruth, SensorState, StartPose
from quadcal.control.attitude_bang_bang import BangBangAttitude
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


def free_end_limit_rad(torque_nm: float, momentum_nms: float, inertia_kgm2: float, spin_inertia_kgm2: float,
                       fall_time_s: float) -> float:
    """Largest rotation in time T from rest, ending at any rate (module notes): torque τ, momentum limit h,
    locked inertia I about the axis, the wheel's spin inertia J."""
    tau, h, inertia, t = torque_nm, momentum_nms, inertia_kgm2, fall_time_s
    if tau <= 0 or h <= 0 or t <= 0:
        return 0.0
    turning = inertia - spin_inertia_kgm2  # what the motor torque accelerates
    if h >= tau * t * inertia / turning:
        return tau * t * t / (2 * turning)
    return (h * t - h * h * turning / (2 * tau * inertia)) / inertia


def rest_to_rest_limit_rad(torque_nm: float, momentum_nms: float, inertia_kgm2: float, spin_inertia_kgm2: float,
                           fall_time_s: float) -> float:
    """Largest rotation in time T from rest to rest (module notes), same arguments as free_end_limit_rad."""
    tau, h, inertia, t = torque_nm, momentum_nms, inertia_kgm2, fall_time_s
    if tau <= 0 or h <= 0 or t <= 0:
        return 0.0
    turning = inertia - spin_inertia_kgm2
    if h >= tau * t * inertia / (2 * turning):
        return tau * t * t / (4 * turning)
    return (h * t - h * h * turning / (tau * inertia)) / inertia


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
        self.e0: np.ndarray | None = None  # roll, pitch at release / touchdown, and the rate at touchdown:
        self.e_touchdown: np.ndarray | None = None  # the IMU's (what the controller saw)
        self.rate_touchdown: np.ndarray | None = None
        self.true_e0: np.ndarray | None = None  # the truth's (simulator only)
        self.true_e_touchdown: np.ndarray | None = None
        self.true_rate_touchdown: np.ndarray | None = None
        self._phase_seen = "wait"  # the phase `observe` last saw, to catch the ticks it changes on
        self.log: dict[str, list[Any]] = {k: [] for k in ("t", "roll", "pitch", "tau", "speed", "phase")}
        self.controller_ms: list[float] = []  # per fall tick, wall clock and thread CPU time
        self.controller_cpu_ms: list[float] = []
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
        self.attitude: BangBangAttitude | None = None
        if self.p.wheels:
            self.attitude = BangBangAttitude(self.inertia, np.array([w.axis_in_base for w in wheels]), self.spin,
                                             self.tau_max, self.h_max, self.hold, self.fall_time_pred_s,
                                             ctx.backend.control_dt_s)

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
                cmd, info = self.attitude.compute(state, t)
                self.controller_ms.append(info.compute_ms)
                self.controller_cpu_ms.append(info.compute_cpu_ms)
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

    def observe(self, ctx: RunContext, state: SensorState, cmd: Command, truth: GroundTruth | None) -> None:
        """The true attitude on the ticks the controller saw release and touchdown (grading only)."""
        if truth is None or self.phase == self._phase_seen:
            return
        self._phase_seen = self.phase
        rpy = quat_wxyz_to_rpy(truth.base_quat_wxyz)[0:2].copy()
        if self.phase == "fall":
            self.true_e0 = rpy
        elif self.phase == "landed":
            self.true_e_touchdown = rpy
            self.true_rate_touchdown = truth.base_ang_vel_base_rad_s[0:2].copy()

    def metrics(self, ctx: RunContext) -> dict[str, Any]:
        profile = ctx.profile
        fall_time = None if self.t_touchdown is None or self.t_release is None else self.t_touchdown - self.t_release
        graded_by_truth = self.true_e0 is not None
        e0 = self.true_e0 if graded_by_truth else self.e0
        e_td = self.true_e_touchdown if graded_by_truth else self.e_touchdown
        rate_td = self.true_rate_touchdown if graded_by_truth else self.rate_touchdown
        out: dict[str, Any] = {
            "wheels_used": self.p.wheels, "fall_time_s": fall_time,
            "attitude_source": "truth" if graded_by_truth else "imu",
            "initial_attitude_rad": None if e0 is None else {"roll": e0[0], "pitch": e0[1]},
            "touchdown_attitude_error_rad": None, "estimated_touchdown_attitude_error_rad": None,
            "touchdown_rate_rad_s": None, "free_end_limit_rad": None, "rest_to_rest_limit_rad": None,
            "fraction_of_limit": None,
        }
        est = self.e_touchdown
        if e_td is not None and e0 is not None and est is not None and rate_td is not None and fall_time is not None:
            out["touchdown_attitude_error_rad"] = {"roll": e_td[0], "pitch": e_td[1],
                                                   "norm": float(np.linalg.norm(e_td))}
            out["estimated_touchdown_attitude_error_rad"] = {"roll": est[0], "pitch": est[1]}
            out["touchdown_rate_rad_s"] = {"roll": rate_td[0], "pitch": rate_td[1]}
            free_end, rest_to_rest, fractions = {}, {}, {}
            for axis, name in ((0, "roll"), (1, "pitch")):
                k = _wheel_for_axis(profile, axis)
                args = None if k is None else (self.tau_max[k], self.h_max[k], float(self.inertia[axis, axis]),
                                               self.spin[k], fall_time)
                free_end[name] = 0.0 if args is None else free_end_limit_rad(*args)
                rest_to_rest[name] = 0.0 if args is None else rest_to_rest_limit_rad(*args)
                start = abs(e0[axis])
                denom = min(start, free_end[name])
                fractions[name] = None if start < 1e-3 or denom <= 0 else (start - abs(e_td[axis])) / denom
            out["free_end_limit_rad"] = free_end
            out["rest_to_rest_limit_rad"] = rest_to_rest
            out["fraction_of_limit"] = fractions
        control = [i for i, ph in enumerate(self.log["phase"]) if ph == "fall"]
        if self.spin.size:
            out["wheel_speed_max_rpm"] = wheel_speed_max_rpm(self.log["speed"])
            out["wheel_torque_saturation_frac"] = wheel_torque_saturation_frac(
                [self.log["tau"][i] for i in control], self.tau_max)
        else:
            out["wheel_speed_max_rpm"] = None
            out["wheel_torque_saturation_frac"] = None
        out["attitude_controller_ms"] = timing_stats(self.controller_ms)
        out["attitude_controller_cpu_ms"] = timing_stats(self.controller_cpu_ms)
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
                out.append(Target(f"{axis} fraction of the free-end limit ≥ 0.9", f >= 0.9, f"{f:.3f}"))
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
