"""Inertia identification by sinusoidal excitation (thesis §4.3, eq. 4.2–4.5), one body axis at a time.

On four feet, the body is rotated about base axis j by θ_j(t) = A·r(t)·sin(2πF t) (legs: the feet stay planted
and the joints follow by IK; r ramps the amplitude in over the first period), or the reaction wheels are
driven with known torques τ_w(t) = A_τ·r(t)·cos(2πF t) while the legs hold the stance (`--actuator wheels`,
axes with a wheel; z always uses the legs). Only SensorState is recorded: encoders, joint torques, IMU,
wheel speeds, with the commanded wheel torques.

Afterwards (quadcal.calibration.stance_wrench), the ground forces come from the joint torques, f = J⁻ᵀ([M a + h]
− τ), their torque about the profile's CoM is τ_c = Σ (p_i − c) × f_i, the wheels' reaction −Σ τ_w,i a_i is
added, and the legs' own angular momentum A_g,legs q̇ is separated. Then eq. 4.5 gives, per axis and method
("fft" and "time_domain", quadcal.calibration.inertia_fit), I_j and C_j of the body with the wheels free about
their spin axes; the wheels' spin inertias (profile) are added back, so I_j is the composite inertia of the whole
robot about its CoM with the joints locked, which is what the ground truth is.

Ground truth (MuJoCo only, in metrics): composite inertia about the CoM of the simulated robot (MJCF +
simulation.payloads), joints locked at the mean joint angles of the excitation, base axes (diagonal).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadcal.backends.base import Simulator
from quadcal.robot import Command, SensorState, StartPose
from quadcal.calibration import joint_belief
from quadcal.calibration.inertia_fit import METHODS, Segment, fit_axis, inertia_interval95
from quadcal.calibration.joint_belief import ComTorqueSamples
from quadcal.calibration.motion import JointMove
from quadcal.calibration.plan import Plan, PlanStep
from quadcal.calibration.sinusoid import sinusoid_at
from quadcal.calibration.stance import StanceKinematics
from quadcal.calibration.stance_control import StanceController
from quadcal.calibration.stance_wrench import StanceWrench
from quadcal.calibration.truth import MassTruth, mass_truth
from quadcal.errors import InputError
from quadcal.experiments.base import RecomputedMetrics, RunContext, Target, check_seed, logged_truth, standing_start
from quadcal.experiments.calibration_traces import END_TOPIC, SAMPLE_TOPIC, EndRows, ExcitationRows
from quadcal.experiments.scripted import ScriptedExperiment
from quadcal.model.kinematics import RobotKinematics
from quadcal.profile import Profile, ProfileFile
from quadcal.schema import check_fields, param

AXES = ("x", "y", "z")
STAND_S = 1.0
WEIGH_S = 0.3
RETURN_S = 0.4
SETTLE_CYCLES = 1.0        # after the ramp-in, periods left out of the fit
RAMP_CYCLES = 1.0
DECIMATE = 5               # fit at 200 Hz: plenty for a few Hz, five times less work
WHEEL_SPEED_MARGIN = 0.8   # wheel torque amplitude keeps the wheel below this fraction of its speed limit
ESTIMATE_METHOD = "time_domain"  # the estimate (its interval is this fit's) written to the profile
GROUND_TRUTH = ("MuJoCo model (MJCF + simulation.payloads): composite inertia of the whole robot about its CoM, "
                "joints locked at the mean excitation stance, base axes")


@dataclass(frozen=True)
class ExciteInertiaParams:
    axes: tuple[str, ...] = param(AXES, "--axis", "Body axis to excite; repeatable", choices=AXES)
    amplitude_deg: float = param(5.0, "--amplitude-deg", "Body rotation amplitude on the legs", range=(0.5, 8.0))
    frequencies_hz: tuple[float, ...] = param((4.0,), "--frequency-hz", "Excitation frequency; repeatable, each one "
                                              "a segment per axis (default 4 Hz: the feet's twisting friction, which "
                                              "joint torques cannot see, matters less against a larger inertial "
                                              "torque)", range=(0.2, 5.0))
    cycles: int = param(8, "--cycles", "Periods per segment (the first two settle)", range=(3, 50))
    actuator: str = param("legs", "--actuator", "Rotate the body with the legs, or drive the reaction wheels with "
                          "known torques (x, y)", choices=("legs", "wheels"))
    wheel_torque_nm: float = param(2.0, "--wheel-torque-nm", "Wheel torque amplitude for --actuator wheels",
                                   range=(0.0, 20.0), open_low=True)
    sim_payload: tuple[float, float, float, float] | None = None  # --sim-payload (quadcal.cli.calibrate_com)
    seed: int = 0  # --seed is every experiment's option (quadcal.cli.common)

    def __post_init__(self) -> None:
        check_fields(self)
        if not self.axes:
            raise InputError("--axis: expected at least one of x, y, z, got none")
        check_seed(self.seed)

    def validate(self, profile: Profile) -> None:
        """Checks that need the profile."""
        if self.actuator == "wheels":
            if not profile.wheels:
                raise InputError(f"--actuator wheels: profile '{profile.name}' has no wheel module")
            for axis in self.axes:
                wheel = _wheel_for(profile, axis)
                if wheel is None:
                    continue
                w = profile.wheels[wheel]
                for f in self.frequencies_hz:
                    limit = WHEEL_SPEED_MARGIN * w.speed_max_rad_s * w.spin_inertia_kgm2 * 2 * np.pi * f
                    top = min(limit, w.torque_max_nm)
                    if not self.wheel_torque_nm <= top:
                        raise InputError(f"--wheel-torque-nm: {self.wheel_torque_nm:g} N·m at {f:g} Hz would spin the "
                                         f"{w.name} wheel past {WHEEL_SPEED_MARGIN:.0%} of its speed limit; "
                                         f"use at most {top:.2f} N·m or a higher frequency")


def _wheel_for(profile: Profile, axis: str) -> int | None:
    j = AXES.index(axis)
    return next((i for i, w in enumerate(profile.wheels) if abs(w.axis_in_base[j]) > 0.99), None)


@dataclass
class Recording:
    """One excitation window (axis, frequency, actuator): per decimated tick, what the robot measured and the
    wheel torques it was commanded."""

    axis: str
    freq_hz: float
    actuator: str
    states: list[SensorState] = dataclasses.field(default_factory=list)
    tau_wheel_nm: list[np.ndarray] = dataclasses.field(default_factory=list)

    def add(self, state: SensorState, tau_wheel_nm: np.ndarray) -> None:
        self.states.append(state)
        self.tau_wheel_nm.append(tau_wheel_nm.copy())

    def q_joint_rad(self) -> np.ndarray:
        """(N, 12)"""
        return np.array([s.q_joint_rad for s in self.states])


class ExciteInertia(ScriptedExperiment):
    name = "excite-inertia"

    def __init__(self, params: ExciteInertiaParams):
        super().__init__()
        self.p = params
        segments = len(params.axes) * sum(params.cycles / f + RETURN_S for f in params.frequencies_hz)
        self.max_duration_s = 1.5 * (STAND_S + segments) + 10.0
        self.recordings: list[Recording] = []
        self.fits: dict[str, dict[str, Any]] = {}
        self.sample_rows = ExcitationRows.allocate(1, ExcitationRows.shapes(0))  # sized in build
        self.end_rows = EndRows.allocate(1, EndRows.SHAPES)

    def start_pose(self, profile_file: ProfileFile) -> StartPose:
        return standing_start(profile_file, clearance_m=0.002)

    def setup(self, ctx: RunContext) -> None:
        self.build(ctx.profile)

    def build(self, profile: Profile) -> None:
        """What the procedure and the metrics need of the profile (a recomputation from a log builds it too)."""
        self.wall0 = time.perf_counter()
        self.kin = RobotKinematics(profile)  # the belief, with the profile's (calibrated) CoM
        self.stance = StanceKinematics(self.kin, profile)
        self.control = StanceController(profile, self.kin)
        self.q_des = self.stance.q_stand_rad.copy()
        self.wheel_axes = np.array([w.axis_in_base for w in profile.wheels]).reshape(-1, 3)
        self.wheel_spin_kgm2 = np.array([w.spin_inertia_kgm2 for w in profile.wheels])
        self.sample_rows = ExcitationRows.allocate(1000, ExcitationRows.shapes(len(profile.wheels)))

    def _windows(self, profile: Profile) -> list[tuple[Recording, int | None]]:
        """Each excitation window, in the procedure's order: its (empty) Recording and the wheel it drives (None:
        the legs)."""
        out = []
        for axis in self.p.axes:
            wheel = _wheel_for(profile, axis) if self.p.actuator == "wheels" else None
            out += [(Recording(axis, freq, "wheels" if wheel is not None else "legs"), wheel)
                    for freq in self.p.frequencies_hz]
        return out

    # --- the procedure -----------------------------------------------------------------------------
    def procedure(self, ctx: RunContext) -> Iterator[Command]:
        t_end = self.state.t_s + STAND_S
        weights = []
        while self.state.t_s < t_end:
            if self.state.t_s > t_end - WEIGH_S:
                weights.append(self.control.weight_sample_n(self.state))
            yield self.pd(self.q_des)
        self.control.set_weight(self.state, float(np.mean(weights)))
        for rec, wheel in self._windows(ctx.profile):
            self.recordings.append(rec)
            ctx.event(self.state.t_s, f"excite {rec.axis} at {rec.freq_hz:g} Hz with the {rec.actuator}")
            yield from self._excite(ctx, rec, wheel)
            move = JointMove(self.q_des.copy(), self.stance.q_stand_rad, self.state.t_s, RETURN_S)
            while self.state.t_s < move.t_end_s:
                self.q_des, dq = move.at(self.state.t_s)
                yield self.pd(self.q_des, dq)

    def finish(self, ctx: RunContext) -> None:
        self.end_rows.append(t_s=self.state.t_s)
        ctx.record_trace(END_TOPIC, self.state.t_s, self.end_rows)

    def _excite(self, ctx: RunContext, rec: Recording, wheel: int | None) -> Iterator[Command]:
        j = AXES.index(rec.axis)
        w = 2 * np.pi * rec.freq_hz
        period = 1.0 / rec.freq_hz
        t0 = self.state.t_s
        t_fit = t0 + (RAMP_CYCLES + SETTLE_CYCLES) * period
        t_end = t0 + self.p.cycles * period
        amp = np.radians(self.p.amplitude_deg)
        tick = 0
        while self.state.t_s < t_end:
            s = self.state
            tau = s.t_s - t0
            ramp = min(tau / (RAMP_CYCLES * period), 1.0)
            ramp = 3 * ramp ** 2 - 2 * ramp ** 3
            if wheel is None:
                theta, theta_dot = amp * ramp * np.sin(w * tau), amp * ramp * w * np.cos(w * tau)
                rpy = np.zeros(3)
                rpy[j] = theta
                feet = self.stance.feet_for_body_pose(np.zeros(3), rpy)
                self.q_des = self.stance.solve(feet, self.q_des)
                # ṗ' = −θ̇ e_j × p' for a rotation about the fixed body axis e_j
                e = np.eye(3)[j]
                jac = self.kin.leg_jacobians_base(self.q_des)
                dq = np.concatenate([np.linalg.solve(jac[i], -theta_dot * np.cross(e, feet[i])) for i in range(4)])
                cmd = self.pd(self.q_des, dq)
            else:
                cmd = self.pd(self.q_des)
                cmd.tau_wheel_nm[wheel] = self.p.wheel_torque_nm * ramp * np.cos(w * tau)
            if s.t_s >= t_fit and tick % DECIMATE == 0:
                rec.add(s, cmd.tau_wheel_nm)
                self.sample_rows.add(len(self.recordings) - 1, s, cmd.tau_wheel_nm)
                ctx.record_trace(SAMPLE_TOPIC, s.t_s, self.sample_rows)
            tick += 1
            yield cmd

    # --- identification ----------------------------------------------------------------------------
    def _body_signals(self, rec: Recording) -> tuple[np.ndarray, np.ndarray, ComTorqueSamples, np.ndarray]:
        """(t, ω (N,3), the torque about the CoM as a function of the joint belief, other angular momentum (N,3))
        of one recording."""
        states = rec.states
        t = np.array([s.t_s for s in states])
        q = rec.q_joint_rad()
        dq = np.array([s.dq_joint_rad_s for s in states])
        tau = np.array([s.tau_joint_nm for s in states])
        quat = np.array([s.imu_quat_wxyz for s in states])
        gyro = np.array([s.imu_gyro_rad_s for s in states])
        acc = np.array([s.imu_acc_m_s2 for s in states])
        tau_w = np.array(rec.tau_wheel_nm)
        omega_dot = np.column_stack([sinusoid_at(t, gyro[:, k], rec.freq_hz).derivative(t) for k in range(3)])
        ddq = np.column_stack([sinusoid_at(t, dq[:, k], rec.freq_hz).derivative(t) for k in range(12)])
        wrench = self.wrench
        rows, maps, momentum = np.zeros((t.size, 12)), np.zeros((t.size, 3, 12)), np.zeros((t.size, 3))
        for n in range(t.size):
            rows[n] = wrench.joint_rows_nm(q[n], dq[n], acc[n], gyro[n], omega_dot[n], ddq[n])
            maps[n] = wrench.com_torque_map(q[n], quat[n], self.kin.com_base(q[n]))
            momentum[n] = wrench.leg_momentum(q[n], dq[n])
        wheels = -tau_w @ self.wheel_axes if self.wheel_axes.size else np.zeros((t.size, 3))
        return t, gyro, ComTorqueSamples(maps, rows, dq, tau, wheels), momentum

    def _identify(self) -> None:
        self.wrench = StanceWrench(self.kin)
        signals = {id(r): self._body_signals(r) for r in self.recordings}
        model_damping = float(np.max(self.wrench.damping_nms_per_rad))
        belief = joint_belief.nominal(model_damping)
        beliefs = joint_belief.draws(np.random.default_rng([self.p.seed, 3]), model_damping)
        torque = {key: samples.torque_nm(belief) for key, (_, _, samples, _) in signals.items()}
        drawn = [{key: samples.torque_nm(b) for key, (_, _, samples, _) in signals.items()} for b in beliefs]
        spin = self.wheel_spin_kgm2 @ self.wheel_axes ** 2 if self.wheel_spin_kgm2.size else np.zeros(3)
        self.joint_belief = belief
        for axis in self.p.axes:
            j = AXES.index(axis)
            recs = [r for r in self.recordings if r.axis == axis]
            segments = [Segment(signals[id(r)][0], signals[id(r)][1][:, j], torque[id(r)][:, j], r.freq_hz,
                                signals[id(r)][3][:, j]) for r in recs]
            self.fits[axis] = {"segments": segments, "actuator": recs[0].actuator}
            for method in METHODS:
                fit = fit_axis(segments, method)
                self.fits[axis][method] = dataclasses.replace(fit, inertia_kgm2=fit.inertia_kgm2 + float(spin[j]))
            interval = inertia_interval95(segments, np.random.default_rng([self.p.seed, j]),
                                          [[d[id(r)][:, j] for r in recs] for d in drawn])
            self.fits[axis]["interval95"] = (interval.low + float(spin[j]), interval.high + float(spin[j]))
            self.fits[axis]["interval_parts"] = {"noise_half": interval.noise_half,
                                                 "model_half": interval.model_half}

    # --- results -----------------------------------------------------------------------------------
    def metrics(self, ctx: RunContext) -> dict[str, Any]:
        return self.trace_metrics(ctx.profile, isinstance(ctx.backend, Simulator))

    @classmethod
    def metrics_from_log(cls, log_path: Path, params: ExciteInertiaParams, profile: Profile) -> RecomputedMetrics:
        """The excitation windows rebuilt from the log's trace topics, then their identification and metrics; the
        wall time is not in the traces."""
        exp = cls(params)
        exp.build(profile)
        rows = ExcitationRows.from_log(log_path, SAMPLE_TOPIC, ExcitationRows.shapes(len(profile.wheels)))
        started = int(rows.window.max()) + 1 if rows.n else 0
        for rec, _ in exp._windows(profile)[:started]:
            for state, tau_wheel_nm in rows.samples(len(exp.recordings)):
                rec.add(state, tau_wheel_nm)
            exp.recordings.append(rec)
        exp.finished = EndRows.from_log(log_path, END_TOPIC, EndRows.SHAPES).n > 0
        return RecomputedMetrics.without(exp.trace_metrics(profile, logged_truth(log_path)),
                                 {"wall_time_s": "a fact of the machine, not of the traces"})

    def trace_metrics(self, profile: Profile, simulated: bool) -> dict[str, Any]:
        """The identification's metrics from the excitation windows (what the traces hold), the profile, and
        whether the run was simulated (ground truth)."""
        failure = None if self.finished else "the procedure did not finish (run cut short)"
        out: dict[str, Any] = {"failure": failure, "wall_time_s": time.perf_counter() - self.wall0,
                               "ground_truth": None}
        if failure is None:
            self._identify()
        axes = [a for a in self.p.axes if a in self.fits]
        believed = np.diag(self.kin.composite_inertia_base(self.stance.q_stand_rad))
        out["inertia_believed_kgm2"] = dict(zip(AXES, believed.tolist()))
        out["actuator_by_axis"] = {a: self.fits[a]["actuator"] for a in axes}
        out["inertia_estimate_kgm2"] = {a: self.fits[a][ESTIMATE_METHOD].inertia_kgm2 for a in axes}
        out["inertia_interval95_kgm2"] = {a: list(self.fits[a]["interval95"]) for a in axes}
        out["inertia_interval95_parts_kgm2"] = {a: self.fits[a]["interval_parts"] for a in axes}
        if axes:
            out["joint_belief"] = {"viscous_nm_s_per_rad": self.joint_belief.viscous_nm_s_per_rad,
                                   "coulomb_nm": self.joint_belief.coulomb_nm,
                                   "torque_scale_std": joint_belief.TORQUE_SCALE_STD}
        out["estimate_method"] = ESTIMATE_METHOD
        out["inertia_estimate_by_method_kgm2"] = {m: {a: self.fits[a][m].inertia_kgm2 for a in axes}
                                                  for m in METHODS}
        out["damping"] = {m: {a: self.fits[a][m].damping_nms_per_rad for a in axes} for m in METHODS}
        out["fit_r2"] = {m: {a: self.fits[a][m].r2 for a in axes} for m in METHODS}
        out["frequency_hz"] = {m: {a: list(self.fits[a][m].freqs_hz) for a in axes} for m in METHODS}
        truth = self._truth(profile, simulated)
        if truth is not None:
            true_diag = np.diag(truth.inertia_about_com_kgm2)
            out["ground_truth"] = GROUND_TRUTH
            out["inertia_true_kgm2"] = {a: float(true_diag[AXES.index(a)]) for a in axes}
            out["inertia_error_pct"] = {m: {a: 100.0 * (self.fits[a][m].inertia_kgm2 / true_diag[AXES.index(a)] - 1.0)
                                            for a in axes} for m in METHODS}
            believed, true = out["inertia_believed_kgm2"], out["inertia_true_kgm2"]
            out["inertia_believed_error_pct"] = {a: 100.0 * (believed[a] / true[a] - 1.0) for a in axes}
            out["inertia_true_in_interval"] = {a: bool(self.fits[a]["interval95"][0] <= out["inertia_true_kgm2"][a]
                                                       <= self.fits[a]["interval95"][1]) for a in axes}
            estimate = out["inertia_estimate_kgm2"]
            out["inertia_error_frac"] = {a: estimate[a] / true[a] - 1.0 for a in axes}
            out["believed_error_frac"] = {a: believed[a] / true[a] - 1.0 for a in axes}
            # by how much the estimate beats the profile: |believed error| − |estimate error| (fractions of truth)
            out["inertia_gain_over_belief_frac"] = {a: abs(out["believed_error_frac"][a])
                                                    - abs(out["inertia_error_frac"][a]) for a in axes}
        return out

    def _truth(self, profile: Profile, simulated: bool) -> MassTruth | None:
        if not simulated or not self.recordings or not self.recordings[0].states:
            return None
        q_mean = np.mean(np.vstack([r.q_joint_rad() for r in self.recordings]), axis=0)
        return mass_truth(profile, q_mean)

    def targets(self, metrics: dict[str, Any]) -> list[Target]:
        out = [Target("excitation completed", metrics["failure"] is None, metrics["failure"] or "all axes")]
        errors = metrics.get("inertia_error_pct")
        if errors:
            for method in METHODS:
                for axis, err in errors[method].items():
                    out.append(Target(f"I_{axis} error ≤ 5 % ({method})", abs(err) <= 5.0,
                                      f"{err:+.1f} % vs ground truth: {GROUND_TRUTH}"))
            for axis, believed in metrics.get("inertia_believed_error_pct", {}).items():
                err = errors[ESTIMATE_METHOD][axis]
                out.append(Target(f"I_{axis} closer to the truth than the profile's", abs(err) < abs(believed),
                                  f"estimate {err:+.1f} %, profile {believed:+.1f} % "
                                  f"(by {abs(believed) - abs(err):+.1f} points)"))
        return out

    def plot(self, ctx: RunContext, out_dir: Path) -> list[Path]:
        from quadcal.calibration.plots import excitation_plot

        if not self.fits:
            return []
        return [excitation_plot(self.fits, out_dir / "excite_inertia_fit.png")]


def plan(params: ExciteInertiaParams, profile: Profile) -> Plan:
    """The run's steps from the same constants as ExciteInertia.procedure (quadcal.calibration.plan)."""
    params.validate(profile)
    steps = [PlanStep(f"stand on four feet in the standing pose; the weight from the joint torques over the last "
                      f"{WEIGH_S:g} s", STAND_S)]
    for axis in params.axes:
        wheel = _wheel_for(profile, axis) if params.actuator == "wheels" else None
        for freq in params.frequencies_hz:
            fitted = f"periods {RAMP_CYCLES + SETTLE_CYCLES + 1:g}–{params.cycles} fitted, the first ramp in and settle"
            if wheel is None:
                motion = (f"rock the body about base {axis} by ±{params.amplitude_deg:g}° at {freq:g} Hz with the legs "
                          f"(feet planted)")
            else:
                motion = (f"drive the {profile.wheels[wheel].name} wheel with ±{params.wheel_torque_nm:g} N·m at "
                          f"{freq:g} Hz (legs hold the stance)")
            steps.append(PlanStep(f"excite {axis} at {freq:g} Hz: {motion}, {params.cycles} periods; {fitted}",
                                  params.cycles / freq))
            steps.append(PlanStep("back to the standing pose", RETURN_S))
    return Plan("excite-inertia", tuple(steps), (
        "each excitation shows on the progress line as \"excite AXIS at F Hz with the legs|wheels\"",
        "the fit runs after the last step (a few seconds); then the calibrated profile is written"))
