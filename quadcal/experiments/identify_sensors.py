"""Sensor identification: the robot held still on a stand (trunk fixed and level, legs hanging in the stand
pose under the profile's joint PD) while every sensor is recorded for `duration_s`; from the record
(quadcal.identification):

- gyro and accelerometer, per axis: white-noise density N (Allan deviation), bias random walk K, flicker floor,
  and the bias at the run's start (the accelerometer's less gravity, (0, 0, g) on a level stand: a stand tilted
  by θ rad reads as g·θ of x/y bias);
- the onboard orientation's yaw drift rate (roll and pitch are held to gravity by the filter);
- per joint: position, velocity and tauEst white noise from first differences, and each reading's grid step.

The profile values (`profile`: simulation.imu and simulation.encoders keys) pool the axes or joints: a noise σ is
the root mean square of theirs (their Allan curves or variances averaged, degrees of freedom added), a bias σ the
root mean square of the three axes' biases (one turn-on: 3 degrees of freedom). The config's noise σ is per sample
at the control period τ₀, σ = N/√τ₀.

Uses only SensorState. Ground truth (a Simulator only, in metrics): the simulated robot model's parameters (the
profile's `simulation:`, as `X_true` beside each estimate `X`) and the run's drawn biases (`sim.draw`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadcal.backends.base import TimedPlant
from quadcal.constants import GRAVITY_M_S2
from quadcal.experiments.base import Experiment, RunContext, check_seed
from quadcal.identification.allan import (AllanCurve, NoiseTerms, fit_noise_terms, mean_curve,
                                          overlapping_allan_variance)
from quadcal.identification.estimate import Estimate, std_estimate
from quadcal.identification.readings import difference_noise_std, drift_rate, reading_quantum, start_bias
from quadcal.profile import ProfileFile
from quadcal.record.targets import Target
from quadcal.robot import JOINT_NAMES, Command, SceneSpec, SensorState, StartPose
from quadcal.schema import check_fields, param

SETTLE_S = 1.0              # the legs come to rest in the stand pose before the record starts
STAND_HEIGHT_M = 0.6        # the simulated stand (models/scene_stand.xml) holds the trunk here
AXES = ("x", "y", "z")
DENSITY_LIMIT = 0.10        # the targets: noise densities within 10 %,
BIAS_SIGMAS = 3.0           # biases within 3 σ,
COVERAGE_LIMIT = 0.90       # the truth inside the 95 % interval for ≥ 90 % of the estimates
Z_95 = 1.959963984540054    # a normal 95 % interval's half-width in σ


@dataclass(frozen=True)
class IdentifySensorsParams:
    duration_s: float = param(110.0, "--duration", "How long the sensors are recorded, on the robot's clock",
                              range=(10.0, 600.0), unit="s")
    seed: int = 0  # --seed is every experiment's option (quadcal.cli.common)

    def __post_init__(self) -> None:
        check_fields(self)
        check_seed(self.seed)


def stand_start(profile_file: ProfileFile) -> StartPose:
    """On the simulated stand: trunk level at STAND_HEIGHT_M, legs in the profile's stand pose."""
    q = tuple(float(v) for v in np.tile(profile_file.profile.gains.stand_q_rad, 4))
    return StartPose(base_pos_world_m=(0.0, 0.0, STAND_HEIGHT_M), q_joint_rad=q)


STAND_SCENE = SceneSpec("scene_stand.xml")


@dataclass
class _Record:
    """The recorded samples, preallocated for the whole window: t (n,), gyro, acc (n, 3), quat (n, 4), q, dq,
    tau (n, 12)."""

    t_s: np.ndarray
    gyro: np.ndarray
    acc: np.ndarray
    quat: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    n: int = 0

    @staticmethod
    def sized(n: int) -> "_Record":
        return _Record(np.empty(n), np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 4)), np.empty((n, 12)),
                       np.empty((n, 12)), np.empty((n, 12)))

    def add(self, s: SensorState) -> None:
        i = self.n
        self.t_s[i] = s.t_s
        self.gyro[i], self.acc[i], self.quat[i] = s.imu_gyro_rad_s, s.imu_acc_m_s2, s.imu_quat_wxyz
        self.q[i], self.dq[i], self.tau[i] = s.q_joint_rad, s.dq_joint_rad_s, s.tau_joint_nm
        self.n += 1


def yaw_rad(quat_wxyz: np.ndarray) -> np.ndarray:
    """Unwrapped yaw (ZYX Euler) of quaternions (n, 4)."""
    w, x, y, z = quat_wxyz.T
    return np.unwrap(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


@dataclass(frozen=True)
class ImuAxis:
    """One axis's fit: Allan curve and terms, and the bias at the run's start."""

    curve: AllanCurve
    terms: NoiseTerms
    bias: Estimate


class IdentifySensors(Experiment):
    name = "identify-sensors"

    def __init__(self, params: IdentifySensorsParams):
        self.p = params
        # The run ends itself (done()); the limit only guards against a bug.
        self.max_duration_s = SETTLE_S + params.duration_s + 5.0
        self.failure: str | None = None
        self.gyro: list[ImuAxis] = []
        self.acc: list[ImuAxis] = []

    def start_pose(self, profile_file: ProfileFile) -> StartPose:
        return stand_start(profile_file)

    def scene(self) -> SceneSpec | None:
        return STAND_SCENE

    def setup(self, ctx: RunContext) -> None:
        self.wall0 = time.perf_counter()
        g = ctx.profile.gains
        self.hold = Command.joint_pd(np.tile(g.stand_q_rad, 4), g.joint_kp_nm_per_rad, g.joint_kd_nm_s_per_rad,
                                     ctx.backend.n_wheels)
        self.dt_s = ctx.backend.control_dt_s
        self.rec = _Record.sized(int(math.ceil(self.p.duration_s / self.dt_s)) + 1)
        self.t_first_s: float | None = None

    def step(self, ctx: RunContext, state: SensorState) -> Command:
        if self.t_first_s is None:
            self.t_first_s = state.t_s
        if state.t_s - self.t_first_s >= SETTLE_S and self.rec.n < self.rec.t_s.size:
            self.rec.add(state)
        return self.hold

    def done(self, ctx: RunContext, state: SensorState) -> bool:
        return self.rec.n == self.rec.t_s.size

    # --- results -----------------------------------------------------------------------------------
    def _axes(self, rate: np.ndarray, start_offset_s: float) -> list[ImuAxis]:
        out = []
        for i in range(3):
            curve = overlapping_allan_variance(rate[:, i], self.dt_s)
            terms = fit_noise_terms(curve)
            # the walk's upper bound: an undetected walk (K = 0) must not shrink the bias's interval
            bias = start_bias(rate[:, i], self.dt_s, terms.white_density.value, terms.bias_walk.hi, start_offset_s)
            out.append(ImuAxis(curve, terms, bias))
        return out

    def metrics(self, ctx: RunContext) -> dict[str, Any]:
        rec, n = self.rec, self.rec.n
        out: dict[str, Any] = {"wall_time_s": time.perf_counter() - self.wall0, "samples": n,
                               "recorded_s": n * self.dt_s, "control_dt_s": self.dt_s}
        if n < self.rec.t_s.size:
            out["failure"] = (f"the record was cut short: {n * self.dt_s:.1f} s of {self.p.duration_s:g} s")
            return out
        out["failure"] = None
        offset_s = float(rec.t_s[0] - (self.t_first_s or 0.0))
        gravity = np.array([0.0, 0.0, GRAVITY_M_S2])
        self.gyro = self._axes(rec.gyro[:n], offset_s)
        self.acc = self._axes(rec.acc[:n] - gravity, offset_s)
        root_dt = math.sqrt(self.dt_s)
        for name, axes, unit in (("gyro", self.gyro, "rad_s"), ("acc", self.acc, "m_s2")):
            out[f"{name}_noise_density_{unit}_per_sqrt_hz"] = _per_axis([a.terms.white_density for a in axes])
            out[f"{name}_noise_std_{unit}"] = _per_axis([a.terms.white_density.scaled(1 / root_dt) for a in axes])
            out[f"{name}_bias_walk_{unit}_per_sqrt_s"] = _per_axis([a.terms.bias_walk for a in axes])
            out[f"{name}_bias_{unit}"] = _per_axis([a.bias for a in axes])
            out[f"{name}_bias_instability_{unit}"] = dict(zip(AXES, [a.terms.bias_instability for a in axes]))
        gyro_z = self.gyro[2].terms
        out["yaw_drift_rad_s"] = drift_rate(yaw_rad(rec.quat[:n]), self.dt_s, gyro_z.white_density.value,
                                            gyro_z.bias_walk.hi).as_dict()
        joints: dict[str, dict[str, Any]] = {"q": {}, "dq": {}, "tau": {}}
        pooled: dict[str, list[Estimate]] = {"dq": [], "tau": []}
        for kind, data in (("q", rec.q[:n]), ("dq", rec.dq[:n]), ("tau", rec.tau[:n])):
            for j, joint in enumerate(JOINT_NAMES):
                quantum = reading_quantum(data[:, j])
                # Sheppard's correction needs noise wider than the grid: not so for a joint at rest in position
                sheppard = 0.0 if kind == "q" or quantum is None else quantum
                est = difference_noise_std(data[:, j], sheppard)
                joints[kind][joint] = {"noise_std": est.as_dict(), "quantum": quantum}
                if kind in pooled:
                    pooled[kind].append(est)
        out["joint_position_noise_rad"] = joints["q"]
        out["joint_velocity_noise_rad_s"] = joints["dq"]
        out["joint_torque_noise_nm"] = joints["tau"]
        out["profile"] = self._profile_values(n, pooled)
        if isinstance(ctx.backend, TimedPlant):
            out.update(self._truth(ctx, ctx.backend))
        return out

    def _profile_values(self, n: int, pooled: dict[str, list[Estimate]]) -> dict[str, dict[str, dict[str, float]]]:
        """The simulation.imu / simulation.encoders keys this run identified, pooled (module docstring)."""
        imu: dict[str, dict[str, float]] = {}
        root_dt = math.sqrt(self.dt_s)
        for name, axes, noise_key, bias_key, walk_key in (
                ("gyro", self.gyro, "gyro_noise_std_rad_s", "gyro_bias_std_rad_s", "gyro_bias_walk_rad_s_per_sqrt_s"),
                ("acc", self.acc, "acc_noise_std_m_s2", "acc_bias_std_m_s2", "acc_bias_walk_m_s2_per_sqrt_s")):
            terms = fit_noise_terms(mean_curve([a.curve for a in axes]), copies=3)
            imu[noise_key] = terms.white_density.scaled(1 / root_dt).as_dict()
            imu[walk_key] = terms.bias_walk.as_dict()
            imu[bias_key] = std_estimate(float(np.mean([a.bias.value ** 2 for a in axes])), 3.0).as_dict()
        dof = 2.0 * (n - 1) / 3.0
        encoders = {key: std_estimate(float(np.mean([e.value ** 2 for e in pooled[kind]])),
                                      dof * len(pooled[kind])).as_dict()
                    for kind, key in (("dq", "velocity_noise_std_rad_s"), ("tau", "torque_noise_std_nm"))}
        return {"imu": imu, "encoders": encoders}

    def _truth(self, ctx: RunContext, plant: TimedPlant) -> dict[str, Any]:
        summary = plant.sim_summary()
        draw: dict[str, Any] = summary.get("draw") or {}  # none: the ideal plant, which adds nothing
        sim = ctx.profile.simulation
        realistic = bool(draw)
        imu, enc = sim.imu, sim.encoders
        zero3 = [0.0, 0.0, 0.0]
        root_dt = math.sqrt(self.dt_s)
        gyro_std = imu.gyro_noise_std_rad_s if realistic else 0.0
        acc_std = imu.acc_noise_std_m_s2 if realistic else 0.0
        t: dict[str, Any] = {}
        for name, unit, std, walk, bias in (
                ("gyro", "rad_s", gyro_std, imu.gyro_bias_walk_rad_s_per_sqrt_s,
                 draw.get("gyro_bias_rad_s", zero3)),
                ("acc", "m_s2", acc_std, imu.acc_bias_walk_m_s2_per_sqrt_s,
                 draw.get("acc_bias_m_s2", zero3))):
            t[f"{name}_noise_density_{unit}_per_sqrt_hz_true"] = dict(zip(AXES, [std * root_dt] * 3))
            t[f"{name}_noise_std_{unit}_true"] = dict(zip(AXES, [std] * 3))
            t[f"{name}_bias_walk_{unit}_per_sqrt_s_true"] = dict(zip(AXES, [walk if realistic else 0.0] * 3))
            t[f"{name}_bias_{unit}_true"] = dict(zip(AXES, bias))
        t["yaw_drift_rad_s_true"] = t["gyro_bias_rad_s_true"]["z"]  # level trunk: yaw rate = gyro z bias
        velocity_std = enc.velocity_noise_std_rad_s if realistic else 0.0
        torque_std = enc.torque_noise_std_nm if realistic else 0.0
        t["joint_velocity_noise_std_rad_s_true"] = velocity_std
        t["joint_torque_noise_std_nm_true"] = torque_std
        t["profile_true"] = {
            "imu": {"gyro_noise_std_rad_s": gyro_std, "acc_noise_std_m_s2": acc_std,
                    "gyro_bias_walk_rad_s_per_sqrt_s": imu.gyro_bias_walk_rad_s_per_sqrt_s if realistic else 0.0,
                    "acc_bias_walk_m_s2_per_sqrt_s": imu.acc_bias_walk_m_s2_per_sqrt_s if realistic else 0.0,
                    "gyro_bias_std_rad_s": imu.gyro_bias_std_rad_s if realistic else 0.0,
                    "acc_bias_std_m_s2": imu.acc_bias_std_m_s2 if realistic else 0.0},
            "encoders": {"velocity_noise_std_rad_s": velocity_std, "torque_noise_std_nm": torque_std}}
        t["graded"] = _graded(self, t)
        return t

    def targets(self, metrics: dict[str, Any]) -> list[Target]:
        failure = metrics.get("failure")
        out = [Target("record completed", failure is None, failure or f"{metrics['recorded_s']:.1f} s recorded")]
        graded = metrics.get("graded")
        if graded is None:
            return out
        worst = graded["worst_density_error_percent"]
        out.append(Target(f"IMU noise densities within {100 * DENSITY_LIMIT:g} % of the simulated IMU's",
                          worst <= 100 * DENSITY_LIMIT, f"worst {worst:.2f} %"))
        sigmas = graded["worst_bias_error_sigmas"]
        out.append(Target(f"IMU biases within {BIAS_SIGMAS:g} σ of their estimates", sigmas <= BIAS_SIGMAS,
                          f"worst {sigmas:.2f} σ"))
        inside, total = graded["truth_inside_interval"], graded["intervals"]
        out.append(Target(f"the truth inside the 95 % interval for ≥ {100 * COVERAGE_LIMIT:g} % of the estimates",
                          inside >= COVERAGE_LIMIT * total, f"{inside} of {total}"))
        return out

    def plot(self, ctx: RunContext, out_dir: Path) -> list[Path]:
        if not self.gyro:
            return []
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
        for ax, fits, unit in ((axes[0], self.gyro, "rad/s"), (axes[1], self.acc, "m/s²")):
            for name, fit, colour in zip(AXES, fits, ("C0", "C1", "C2")):
                tau = fit.curve.tau_s
                ax.loglog(tau, fit.curve.adev, "o", ms=3, color=colour, label=f"{name} measured")
                ax.loglog(tau, np.sqrt(fit.terms.model_avar(tau)), "-", color=colour, lw=1,
                          label=f"{name} fit N={fit.terms.white_density.value:.3g}, K={fit.terms.bias_walk.value:.2g}")
            ax.set_xlabel("τ (s)")
            ax.set_ylabel(f"Allan deviation ({unit})")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
        axes[0].set_title("gyro")
        axes[1].set_title("accelerometer")
        fig.tight_layout()
        path = out_dir / "identify_sensors_allan.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return [path]


def _per_axis(estimates: list[Estimate]) -> dict[str, dict[str, float]]:
    return dict(zip(AXES, [e.as_dict() for e in estimates]))


def _graded(exp: IdentifySensors, t: dict[str, Any]) -> dict[str, Any]:
    """How the run's IMU and joint-noise estimates compare with the simulated robot's values."""
    errors, sigmas, inside = [], [], []
    for name, axes, unit in (("gyro", exp.gyro, "rad_s"), ("acc", exp.acc, "m_s2")):
        density_true = t[f"{name}_noise_density_{unit}_per_sqrt_hz_true"]
        bias_true = t[f"{name}_bias_{unit}_true"]
        for axis, fit in zip(AXES, axes):
            truth = density_true[axis]
            n_est = fit.terms.white_density
            errors.append(100.0 * abs(n_est.value / truth - 1.0) if truth > 0 else 100.0 * (n_est.value > 0))
            sigma = (fit.bias.hi - fit.bias.lo) / (2.0 * Z_95)
            miss = abs(fit.bias.value - bias_true[axis])
            sigmas.append(miss / sigma if sigma > 0 else (0.0 if miss == 0 else math.inf))
            inside += [n_est.contains(truth), fit.bias.contains(bias_true[axis])]
    return {"worst_density_error_percent": float(max(errors)), "worst_bias_error_sigmas": float(max(sigmas)),
            "truth_inside_interval": int(sum(inside)), "intervals": len(inside)}
