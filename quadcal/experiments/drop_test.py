"""Drop test (thesis §2.7.2): joints locked in the standing pose, the robot falls from a height with an
attitude offset and turns itself upright in mid-air with the reaction wheels alone.

The controller acts on sensors only, the same on a simulator and a robot: it starts when the
accelerometer shows free fall (|specific force| < 2 m/s²), drives each wheel with the time-optimal bang-bang
law (quadcal.control.attitude_bang_bang) re-planned every tick over the predicted fall time T = sqrt(2 h / g),
and stops at touchdown (a foot's vertical contact force above a quarter of the robot's weight
(quadcal.control.contact_force), or |specific force| above 3 g). The force threshold stands far above the
estimate's noise: from the realistic sensors the joint-torque estimate reads 3.6–4.1 N σ per foot in free fall,
peaks of 17 N, and a 10 N threshold ended falls within 4–100 ms; a landing loads a foot with 130–250 N in its
first tick. In simulation the locked joints are held rigidly, so the joint torques, and with them the
joint-torque estimate of the contact force, hardly see the landing: there the accelerometer decides.

The physical limit per axis, with wheel torque limit τ, momentum limit h (spin inertia × speed limit), the
locked robot's inertia I about the axis and the wheel's spin inertia J, body and wheel at rest at release and T
the measured fall time (release to touchdown). The torque turns the body against I − J (the wheel's own spin
inertia does not turn with it) while the momentum limit bounds the body rate at h/I:
  - free end (the body may still turn at touchdown; what a fall can remove): full torque until the wheel
    saturates, then coast: τT²/(2(I−J)) when h ≥ τT·I/(I−J), else (hT − h²(I−J)/(2τI))/I;
  - rest to rest (`rest_to_rest_limit_rad`, for reference): τT²/(4(I−J)) when h ≥ τT·I/(2(I−J)), else
    (hT − h²(I−J)/(τI))/I.
With J = 0 these are FACTS §2's τT²/(2I), (hT − h²/(2τ))/I and τT²/(4I), (hT − h²/τ)/I.
Both in one form, which also takes the motor's back-EMF envelope (driving torque at most τ(1 − |ω|/ω₀) at the
wheel's speed ω relative to the body, braking torque τ): the relative speed obeys ω̇ = κ u, κ = I/(J(I − J)), the
body turns (J/I)∫ω dt, and ω̄(t), the fastest speed reachable by t (full drive torque, capped at ω_max = h/J:
κτt on a flat torque, ω₀(1 − e^(−κτt/ω₀)) under the envelope), bounds every torque history's ω(t) at every
instant. So the free end is (J/I)∫₀ᵀ ω̄ dt, and rest to rest (J/I)∫₀ᵀ min(ω̄(t), κτ(T − t)) dt, full braking
from where that line crosses ω̄. `bound_no_load_speed_rad_s` says which ω₀ a run's bounds take (none on the
ideal plant); `free_end_limit_flat_torque_rad` is the free end on a flat torque beside it.
fraction_of_limit = (|e₀| − |e_T|) / min(|e₀|, free-end limit), e the attitude error: on a simulator the true
attitude (ground truth grades the run), on a robot the IMU's; `estimated_touchdown_attitude_error_rad` is what
the IMU's onboard filter reported at touchdown, so the two show what the estimate costs. The metrics come from the
trace alone (`trace_metrics`; logged on TRACE_TOPIC, so `quadcal log report` computes them again).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadcal.backends.base import TimedPlant
from quadcal.robot import Command, GroundTruth, SensorState, StartPose
from quadcal.control.attitude_bang_bang import BangBangAttitude
from quadcal.control.contact_force import ContactForces
from quadcal.control.wheel_hold import wheel_hold_torque_nm
from quadcal.errors import InputError
from quadcal.experiments.base import (Experiment, check_seed, logged_sim, RecomputedMetrics, RunContext, Target,
                                      standing_start)
from quadcal.experiments.stats import timing_stats, wheel_speed_max_rpm, wheel_torque_saturation_frac
from quadcal.experiments.trace import Trace
from quadcal.model.kinematics import RobotKinematics
from quadcal.model.standing import DROP_ATTITUDE_RANGE_RAD
from quadcal.rotations import quat_wxyz_to_rpy
from quadcal.profile import Profile, ProfileFile
from quadcal.constants import GRAVITY_M_S2
from quadcal.schema import check_fields, param

FREE_FALL_ACC_M_S2 = 2.0
TOUCHDOWN_WEIGHT_SHARE = 0.25  # a foot's vertical force above this share of the robot's weight ends the fall
TOUCHDOWN_ACC_M_S2 = 3.0 * GRAVITY_M_S2
PHASES = ("wait", "fall", "landed")  # DropTestTrace.phase holds the index
TRACE_TOPIC = "/drop_test/trace/tick"


@dataclass(frozen=True)
class DropTestParams:
    height_m: float = param(0.5, "--height", "Fall height", range=(0.05, 3.0))
    roll_rad: float = param(0.0, "--roll", "Initial roll offset", range=DROP_ATTITUDE_RANGE_RAD)
    pitch_rad: float = param(0.6, "--pitch", "Initial pitch offset", range=DROP_ATTITUDE_RANGE_RAD)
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


def _reachable_speed_integral(torque_nm: float, kappa: float, speed_max_rad_s: float,
                              no_load_speed_rad_s: float | None, time_s: float) -> float:
    """∫₀ᵗ ω̄(s) ds for the greatest relative wheel speed reachable from rest (module notes), ω̄(s) = min(r(s), ω_max):
    r(s) = κτs on a flat torque, ω₀(1 − e^(−s/t_c)) with t_c = ω₀/(κτ) under the back-EMF envelope."""
    if no_load_speed_rad_s is None:
        t_sat = speed_max_rad_s / (kappa * torque_nm)
        if time_s <= t_sat:
            return 0.5 * kappa * torque_nm * time_s * time_s
        return 0.5 * speed_max_rad_s * t_sat + speed_max_rad_s * (time_s - t_sat)
    w0 = no_load_speed_rad_s
    tc = w0 / (kappa * torque_nm)
    t_sat = math.inf if speed_max_rad_s >= w0 else -tc * math.log1p(-speed_max_rad_s / w0)
    t_rise = min(time_s, t_sat)
    rise = w0 * (t_rise + tc * math.expm1(-t_rise / tc))
    return rise + speed_max_rad_s * max(time_s - t_sat, 0.0)


def _reachable_speed(torque_nm: float, kappa: float, speed_max_rad_s: float, no_load_speed_rad_s: float | None,
                     time_s: float) -> float:
    """ω̄(t) of `_reachable_speed_integral`."""
    if no_load_speed_rad_s is None:
        return min(kappa * torque_nm * time_s, speed_max_rad_s)
    w0 = no_load_speed_rad_s
    return min(-w0 * math.expm1(-kappa * torque_nm * time_s / w0), speed_max_rad_s)


def free_end_limit_rad(torque_nm: float, momentum_nms: float, inertia_kgm2: float, spin_inertia_kgm2: float,
                       fall_time_s: float, no_load_speed_rad_s: float | None = None) -> float:
    """Largest rotation in time T from rest, ending at any rate (module notes): torque τ, momentum limit h,
    locked inertia I about the axis, the wheel's spin inertia J, the motor's no-load speed ω₀ (None: a flat τ):
    (J/I) ∫₀ᵀ ω̄ dt."""
    tau, h, inertia, spin, t = torque_nm, momentum_nms, inertia_kgm2, spin_inertia_kgm2, fall_time_s
    if tau <= 0 or h <= 0 or t <= 0:
        return 0.0
    if spin <= 0:  # J → 0: ω̄ J stays finite; the flat-torque closed form of the module notes
        return tau * t * t / (2 * inertia) if h >= tau * t else (h * t - h * h / (2 * tau)) / inertia
    kappa = inertia / (spin * (inertia - spin))
    return spin / inertia * _reachable_speed_integral(tau, kappa, h / spin, no_load_speed_rad_s, t)


def rest_to_rest_limit_rad(torque_nm: float, momentum_nms: float, inertia_kgm2: float, spin_inertia_kgm2: float,
                           fall_time_s: float, no_load_speed_rad_s: float | None = None) -> float:
    """Largest rotation in time T from rest to rest (module notes), same arguments as free_end_limit_rad:
    (J/I) ∫₀ᵀ min(ω̄(t), κτ(T − t)) dt, the braking line crossing ω̄ once at t* (found by bisection)."""
    tau, h, inertia, spin, t = torque_nm, momentum_nms, inertia_kgm2, spin_inertia_kgm2, fall_time_s
    if tau <= 0 or h <= 0 or t <= 0:
        return 0.0
    if spin <= 0:
        return tau * t * t / (4 * inertia) if h >= tau * t / 2 else (h * t - h * h / tau) / inertia
    kappa = inertia / (spin * (inertia - spin))
    w_max, w0 = h / spin, no_load_speed_rad_s
    low, high = 0.0, t
    for _ in range(200):  # ω̄(s) − κτ(T − s) rises through zero on [0, T]
        mid = 0.5 * (low + high)
        if _reachable_speed(tau, kappa, w_max, w0, mid) < kappa * tau * (t - mid):
            low = mid
        else:
            high = mid
        if high - low <= 1e-15 * t:
            break
    t_switch = 0.5 * (low + high)
    braking = 0.5 * kappa * tau * (t - t_switch) ** 2
    return spin / inertia * (_reachable_speed_integral(tau, kappa, w_max, w0, t_switch) + braking)


def bound_no_load_speed_rad_s(sim: str | None, profile: Profile) -> float | None:
    """The wheel motors' no-load speed the bounds take: None (a flat torque) on the ideal simulator, else the
    profile's motor model (`simulation.wheel_motors`: the realistic simulator's truth; on a robot the datasheet's
    value, or what identify-actuators measured). `sim`: the plant's realism setting, None when not a simulator."""
    return None if sim == "ideal" else profile.simulation.wheel_motors.no_load_speed_rad_s


def _wheel_for_axis(profile: Profile, axis: int) -> int | None:
    for i, w in enumerate(profile.wheels):
        if abs(w.axis_in_base[axis]) > 0.99:
            return i
    return None


def locked_inertia_kgm2(profile: Profile) -> np.ndarray:
    """(3, 3) inertia of the robot with its joints locked in the stand pose, base frame, about its CoM."""
    return RobotKinematics(profile).composite_inertia_base(np.tile(profile.gains.stand_q_rad, 4))


@dataclass(kw_only=True)
class DropTestTrace(Trace):
    """One row a tick: the backend time, the phase (index into PHASES), the IMU's roll and pitch (rad) and roll and
    pitch rates (rad/s), the same from the truth (NaN without one), the commanded wheel torques (before the safety
    layer), the wheel speeds, and the attitude controller's wall-clock and thread CPU times (ms; NaN on ticks it
    did not run)."""

    t_s: np.ndarray
    phase: np.ndarray
    imu_roll_pitch_rad: np.ndarray
    imu_rate_rad_s: np.ndarray
    true_roll_pitch_rad: np.ndarray
    true_rate_rad_s: np.ndarray
    wheel_torque_nm: np.ndarray
    wheel_speed_rad_s: np.ndarray
    controller_ms: np.ndarray
    controller_cpu_ms: np.ndarray
    DTYPES = {"phase": np.int64}
    DESCRIPTIONS = {
        "t_s": "backend time, s", "phase": "0 waiting, 1 falling, 2 landed",
        "imu_roll_pitch_rad": "IMU roll, pitch, rad", "imu_rate_rad_s": "IMU roll, pitch rates, rad/s, base frame",
        "true_roll_pitch_rad": "true roll, pitch, rad (null without truth)",
        "true_rate_rad_s": "true roll, pitch rates, rad/s, base frame (null without truth)",
        "wheel_torque_nm": "commanded wheel torques before the safety layer, N m; one per profile wheel",
        "wheel_speed_rad_s": "wheel speeds, rad/s; one per profile wheel",
        "controller_ms": "attitude controller wall-clock time, ms (null: not run)",
        "controller_cpu_ms": "attitude controller thread CPU time, ms (null: not run)"}

    @staticmethod
    def shapes(n_wheels: int) -> dict[str, tuple[int, ...]]:
        return {"t_s": (), "phase": (), "imu_roll_pitch_rad": (2,), "imu_rate_rad_s": (2,),
                "true_roll_pitch_rad": (2,), "true_rate_rad_s": (2,), "wheel_torque_nm": (n_wheels,),
                "wheel_speed_rad_s": (n_wheels,), "controller_ms": (), "controller_cpu_ms": ()}


def _first(mask: np.ndarray) -> int | None:
    hits = np.flatnonzero(mask)
    return int(hits[0]) if hits.size else None


def trace_metrics(tr: DropTestTrace, params: DropTestParams, profile: Profile, inertia_kgm2: np.ndarray,
                  no_load_speed_rad_s: float | None) -> dict[str, Any]:
    """Every metric of a drop from its trace (module notes), with the locked robot's inertia and the bounds'
    motor no-load speed (`bound_no_load_speed_rad_s`): release and touchdown are the first ticks of the phases
    "fall" and "landed"; the attitude errors at them come from the truth when the release tick has one, else
    from the IMU."""
    release, touchdown = _first(tr.phase == PHASES.index("fall")), _first(tr.phase == PHASES.index("landed"))
    fall_time = None if release is None or touchdown is None else float(tr.t_s[touchdown] - tr.t_s[release])
    graded_by_truth = release is not None and bool(np.isfinite(tr.true_roll_pitch_rad[release]).all())
    attitude, rate = ((tr.true_roll_pitch_rad, tr.true_rate_rad_s) if graded_by_truth
                      else (tr.imu_roll_pitch_rad, tr.imu_rate_rad_s))
    e0 = None if release is None else attitude[release]
    out: dict[str, Any] = {
        "wheels_used": params.wheels, "fall_time_s": fall_time,
        "attitude_source": "truth" if graded_by_truth else "imu",
        "initial_attitude_rad": None if e0 is None else {"roll": e0[0], "pitch": e0[1]},
        "touchdown_attitude_error_rad": None, "estimated_touchdown_attitude_error_rad": None,
        "touchdown_rate_rad_s": None, "free_end_limit_rad": None, "rest_to_rest_limit_rad": None,
        "free_end_limit_flat_torque_rad": None, "fraction_of_limit": None,
        "bound_no_load_speed_rad_s": no_load_speed_rad_s,
    }
    wheels = profile.wheels
    tau_max = np.array([w.torque_max_nm for w in wheels])
    if e0 is not None and touchdown is not None and fall_time is not None:
        e_td, rate_td, est = attitude[touchdown], rate[touchdown], tr.imu_roll_pitch_rad[touchdown]
        out["touchdown_attitude_error_rad"] = {"roll": e_td[0], "pitch": e_td[1],
                                               "norm": float(np.linalg.norm(e_td))}
        out["estimated_touchdown_attitude_error_rad"] = {"roll": est[0], "pitch": est[1]}
        out["touchdown_rate_rad_s"] = {"roll": rate_td[0], "pitch": rate_td[1]}
        free_end, rest_to_rest, flat, fractions = {}, {}, {}, {}
        for axis, name in ((0, "roll"), (1, "pitch")):
            k = _wheel_for_axis(profile, axis)
            args = None if k is None else (tau_max[k], wheels[k].momentum_max_nms, float(inertia_kgm2[axis, axis]),
                                           wheels[k].spin_inertia_kgm2, fall_time)
            free_end[name] = 0.0 if args is None else free_end_limit_rad(*args, no_load_speed_rad_s)
            rest_to_rest[name] = 0.0 if args is None else rest_to_rest_limit_rad(*args, no_load_speed_rad_s)
            flat[name] = 0.0 if args is None else free_end_limit_rad(*args)
            start = abs(e0[axis])
            denom = min(start, free_end[name])
            fractions[name] = None if start < 1e-3 or denom <= 0 else (start - abs(e_td[axis])) / denom
        out["free_end_limit_rad"] = free_end
        out["rest_to_rest_limit_rad"] = rest_to_rest
        out["free_end_limit_flat_torque_rad"] = flat
        out["fraction_of_limit"] = fractions
    if wheels:
        out["wheel_speed_max_rpm"] = wheel_speed_max_rpm(tr.wheel_speed_rad_s)
        out["wheel_torque_saturation_frac"] = wheel_torque_saturation_frac(
            tr.wheel_torque_nm[tr.phase == PHASES.index("fall")], tau_max)
    else:
        out["wheel_speed_max_rpm"] = None
        out["wheel_torque_saturation_frac"] = None
    ran = np.isfinite(tr.controller_ms)
    out["attitude_controller_ms"] = timing_stats(tr.controller_ms[ran])
    out["attitude_controller_cpu_ms"] = timing_stats(tr.controller_cpu_ms[ran])
    out["locked_inertia_kgm2"] = {"roll": float(inertia_kgm2[0, 0]), "pitch": float(inertia_kgm2[1, 1])}
    return out


class DropTest(Experiment):
    name = "drop-test"

    def __init__(self, params: DropTestParams):
        self.p = params
        self.phase = "wait"
        self.t_release: float | None = None
        self.t_touchdown: float | None = None
        self.trace = DropTestTrace.allocate(1, DropTestTrace.shapes(0))  # sized in setup
        self._row: dict[str, Any] = {}  # this tick's row as `step` saw it; `observe` adds the truth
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
        self.touchdown_force_n = TOUCHDOWN_WEIGHT_SHARE * kin.mass_kg * GRAVITY_M_S2
        self.inertia = locked_inertia_kgm2(profile)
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
        self.trace = DropTestTrace.allocate(int(np.ceil(self.max_duration_s / ctx.backend.control_dt_s)) + 2,
                                            DropTestTrace.shapes(len(wheels)))

    def step(self, ctx: RunContext, state: SensorState) -> Command:
        rpy = quat_wxyz_to_rpy(state.imu_quat_wxyz)
        acc = float(np.linalg.norm(state.imu_acc_m_s2))
        t = state.t_s
        if self.phase == "wait" and acc < FREE_FALL_ACC_M_S2:
            self.phase, self.t_release = "fall", t
            ctx.event(t, f"free fall detected: roll {rpy[0]:.3f} rad, pitch {rpy[1]:.3f} rad")
            if self.attitude is not None:
                self.attitude.reset(state)
        elif self.phase == "fall" and (acc > TOUCHDOWN_ACC_M_S2
                                       or self.contact_forces.vertical_n(state).max() > self.touchdown_force_n):
            self.phase, self.t_touchdown = "landed", t
            ctx.event(t, f"touchdown: roll {rpy[0]:.3f} rad, pitch {rpy[1]:.3f} rad")
        cmd = Command(self.hold.tau_joint_nm.copy(), self.hold.q_des_rad, self.hold.dq_des_rad_s,
                      self.hold.kp_nm_per_rad, self.hold.kd_nm_s_per_rad, np.zeros(len(self.spin)))
        controller_ms = controller_cpu_ms = np.nan
        if self.phase == "fall":
            if self.attitude is not None:
                cmd, info = self.attitude.compute(state, t)
                controller_ms, controller_cpu_ms = info.compute_ms, info.compute_cpu_ms
            else:
                cmd.tau_wheel_nm = wheel_hold_torque_nm(state.wheel_speed_rad_s)
        elif self.spin.size:
            cmd.tau_wheel_nm = wheel_hold_torque_nm(state.wheel_speed_rad_s) * (self.phase == "landed")
        self._row = {"t_s": t, "phase": PHASES.index(self.phase), "imu_roll_pitch_rad": rpy[0:2],
                     "imu_rate_rad_s": state.imu_gyro_rad_s[0:2], "wheel_torque_nm": cmd.tau_wheel_nm.copy(),
                     "wheel_speed_rad_s": state.wheel_speed_rad_s, "controller_ms": controller_ms,
                     "controller_cpu_ms": controller_cpu_ms}
        return cmd

    def observe(self, ctx: RunContext, state: SensorState, cmd: Command, truth: GroundTruth | None) -> None:
        """The tick's trace row with the true attitude and rate (grading only), logged on TRACE_TOPIC."""
        if truth is None:
            true_rp, true_rate = np.full(2, np.nan), np.full(2, np.nan)
        else:
            true_rp, true_rate = quat_wxyz_to_rpy(truth.base_quat_wxyz)[0:2], truth.base_ang_vel_base_rad_s[0:2]
        self.trace.append(**self._row, true_roll_pitch_rad=true_rp, true_rate_rad_s=true_rate)
        ctx.record_trace(TRACE_TOPIC, state.t_s, self.trace)

    def metrics(self, ctx: RunContext) -> dict[str, Any]:
        sim = ctx.backend.sim_summary()["sim"] if isinstance(ctx.backend, TimedPlant) else None
        no_load = bound_no_load_speed_rad_s(sim, ctx.profile)
        return {**trace_metrics(self.trace.view(), self.p, ctx.profile, self.inertia, no_load),
                "contact_force_source": self.contact_forces.source.value}

    @classmethod
    def metrics_from_log(cls, log_path: Path, params: DropTestParams, profile: Profile) -> RecomputedMetrics:
        """The trace's metrics from the log's trace topic; where the contact forces came from is a fact of the
        controller's set-up."""
        trace = DropTestTrace.from_log(log_path, TRACE_TOPIC, DropTestTrace.shapes(len(profile.wheels)))
        no_load = bound_no_load_speed_rad_s(logged_sim(log_path), profile)
        return RecomputedMetrics(trace_metrics(trace, params, profile, locked_inertia_kgm2(profile), no_load),
                                 {"contact_force_source": "a fact of the controller's set-up, not of its trace"})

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

        tr = self.trace.view()
        t = tr.t_s
        fig, (ax1, ax2) = new_figure(2)
        ax1.plot(t, tr.imu_roll_pitch_rad[:, 0], label="roll error")
        ax1.plot(t, tr.imu_roll_pitch_rad[:, 1], label="pitch error")
        for t_mark, label in ((self.t_release, "release"), (self.t_touchdown, "touchdown")):
            if t_mark is not None:
                ax1.axvline(t_mark, color="k", lw=0.8, ls="--")
                ax1.text(t_mark, ax1.get_ylim()[1], label, fontsize=8, va="top")
        ax1.set_ylabel("attitude error (rad)")
        ax1.legend()
        taus = tr.wheel_torque_nm
        for k, w in enumerate(ctx.profile.wheels):
            ax2.plot(t, taus[:, k], label=f"{w.name} wheel")
        ax2.set_ylabel("wheel torque (N·m)")
        ax2.set_xlabel("time (s)")
        if ctx.profile.wheels:
            ax2.legend()
        return [save(fig, out_dir / "drop_test.png")]
