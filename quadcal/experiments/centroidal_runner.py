"""`--backend centroidal`: a CI-MPC experiment's policy driving the centroidal model it was made for.

Why a plant and a small loop rather than a Backend: the Backend protocol carries a robot's sensors and
joint commands (12 joint torques, which the safety layer clamps as N·m), and the centroidal model has
neither joints nor an IMU: its state is the pair (q_{t−1}, q_t) and its input the leg forces u. Dressed
as a robot it would need invented joint angles (leg IK) and torques mapped back to forces. Instead
`CentroidalPlant` offers the simulator half of a backend (name, control_dt_s, truth(), apply_wrench()),
so that the experiment's pushes, observations and metrics are the same code as on MuJoCo, and
`run_centroidal` is the loop of `quadcal.cimpc.dynamics.simulate`,

    u_t = policy(q_{t−1}, q_t, t),   q_{t+1} = s(q_{t−1}, q_t, u_t)   (hard contact),

writing the same run folder as the runner: run.mcap (/cimpc, /centroidal, /events), summary.json,
report.md and plots, and ending the same way on a stop signal (noted, acted on at the start of a step).

An external force F and torque τ (world) on the body over a step enter the dynamics rows of eq. 3.10
as M (q₁ − q₀)/h² + (F, Rᵀ τ): exactly what the step sees with q₀ ← q₀ − h² M⁻¹ (F, Rᵀ τ) in the body rows.
"""

from __future__ import annotations

import json
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Mapping, Protocol

import numpy as np

from quadcal import __version__
from quadcal.robot import GroundTruth
from quadcal.cimpc.model import BODY_POS, BODY_RPY, FEET, N_FEET
from quadcal.cimpc.reference import Reference
from quadcal.errors import InputError
from quadcal.experiments.base import RunContext, Target
from quadcal.model.standing import FOOT_RADIUS_M
from quadcal.experiments.runner import (RunOutcome, json_section, plain, record_outcome, signal_name,
                                        write_summary_and_report)
from quadcal.profile import ProfileFile, profile_ref
from quadcal.provenance import provenance
from quadcal.record.writer import PERMISSIVE_SCHEMA, Recorder
from quadcal.rotations import rpy_matrix_and_derivatives, rpy_to_quat_wxyz
from quadcal.stop_signals import DeferredStop, signal_of

CONTACT_FORCE_N = 1.0
CENTROIDAL_TOPIC = "/centroidal"


class CentroidalExperiment(Protocol):
    """What `run_centroidal` needs of an experiment (RunCimpc offers it)."""

    name: str
    max_duration_s: float
    reference: Reference

    def setup_policy(self, ctx: RunContext) -> None: ...

    def centroidal_step(self, ctx: RunContext, t_s: float, q_prev: np.ndarray, q_now: np.ndarray) -> np.ndarray: ...

    def finished(self, t_s: float) -> bool: ...

    def metrics(self, ctx: RunContext) -> dict[str, Any]: ...

    def targets(self, metrics: dict[str, Any]) -> list[Target]: ...

    def plot(self, ctx: RunContext, out_dir: Path) -> list[Path]: ...


def _euler_rate_matrix(rpy_rad: np.ndarray) -> np.ndarray:
    """E(θ) with ω_body = E θ̇ (Z-Y-X), as in quadcal.cimpc.state."""
    cr, sr, cp, sp = np.cos(rpy_rad[0]), np.sin(rpy_rad[0]), np.cos(rpy_rad[1]), np.sin(rpy_rad[1])
    return np.array([[1.0, 0.0, -sp], [0.0, cr, sr * cp], [0.0, -sr, cr * cp]])


class CentroidalPlant:
    """The centroidal model of a reference, simulated at its step h from (q_prev, q_now)."""

    name = "centroidal"
    n_wheels = 0

    def __init__(self, reference: Reference, q_prev: np.ndarray, q_now: np.ndarray) -> None:
        self.dynamics = reference.dynamics()
        self.params = reference.params
        self.control_dt_s = reference.dt_s
        self.q_prev, self.q_now = np.array(q_prev, dtype=float), np.array(q_now, dtype=float)
        self.t_s = 0.0
        self.contact_forces_world_n = np.zeros((N_FEET, 3))
        self._wrench = np.zeros(6)

    def step(self, u: np.ndarray) -> None:
        """Advance one step h under u (and the applied wrench); raises SolverFailed if the contact step fails."""
        h = self.control_dt_s
        q0 = self.q_prev.copy()
        if self._wrench.any():
            rot, _ = rpy_matrix_and_derivatives(self.q_now[BODY_RPY])
            q0[BODY_POS] -= h**2 * self._wrench[:3] / self.params.body_mass_kg
            inertia = np.asarray(self.params.body_inertia_kgm2)
            q0[BODY_RPY] -= h**2 * np.linalg.solve(inertia, rot.T @ self._wrench[3:])
        solution = self.dynamics.step(q0, self.q_now, u)
        self.q_prev, self.q_now = self.q_now, solution.q2
        self.contact_forces_world_n = solution.foot_contact_forces_world_n
        self.t_s += h

    def truth(self) -> GroundTruth:
        """The model's state in the robot's world (raised by the foot radius); the base is the CoM."""
        q, h = self.q_now, self.control_dt_s
        radius = np.array([0.0, 0.0, FOOT_RADIUS_M])
        rpy_rate = (q[BODY_RPY] - self.q_prev[BODY_RPY]) / h
        com = q[BODY_POS] + radius
        return GroundTruth(
            t_s=self.t_s, base_pos_world_m=com, base_quat_wxyz=rpy_to_quat_wxyz(*q[BODY_RPY]),
            base_lin_vel_world_m_s=(q[BODY_POS] - self.q_prev[BODY_POS]) / h,
            base_ang_vel_base_rad_s=_euler_rate_matrix(q[BODY_RPY]) @ rpy_rate, com_world_m=com,
            foot_contact=np.linalg.norm(self.contact_forces_world_n, axis=1) > CONTACT_FORCE_N,
            non_foot_contact=False, foot_pos_world_m=q[FEET].reshape(N_FEET, 3) + radius)

    def apply_wrench(self, body: str, force_world_n: np.ndarray, torque_world_nm: np.ndarray,
                     point_in_body_m: np.ndarray | None = None) -> None:
        """A wrench on the body (any body name: the model has one) at its CoM, until changed."""
        if point_in_body_m is not None and np.any(point_in_body_m):
            raise InputError("the centroidal model takes wrenches at its CoM only")
        self._wrench = np.concatenate([force_world_n, torque_world_nm]).astype(float)

    def close(self) -> None:
        """Nothing to release."""


def run_centroidal(experiment: CentroidalExperiment, profile_file: ProfileFile, params: Any, out_dir: Path, *,
                   command_line: str, extra_attachments: tuple[tuple[str, bytes, str], ...] = (),
                   extra_metadata: Mapping[str, Mapping[str, str]] | None = None) -> RunOutcome:
    """Run the experiment's policy on the centroidal model from the reference's first pair (q̄_0, q̄_1)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    profile = profile_file.profile
    ref = experiment.reference
    plant = CentroidalPlant(ref, ref.q[0], ref.q[1])
    run_meta = {"command": experiment.name, "command_line": command_line, "version": __version__,
                "backend": plant.name, "profile": profile.name, "profile_ref": profile_ref(profile_file.path),
                "started_utc": datetime.now(timezone.utc).isoformat(), "seed": getattr(params, "seed", None),
                "provenance": provenance()}
    metadata = {"run": json_section(run_meta), "params": json_section(plain(params)),
                "profile": {"resolved": json.dumps(profile_file.resolved_dict())}, **(extra_metadata or {})}
    attachments = ((profile_file.path.name, profile_file.text.encode(), "application/yaml"),) + extra_attachments
    ctx = RunContext(profile_file=profile_file, backend=plant, params=params)  # type: ignore[arg-type]
    interrupted = False
    stop_signal: int | None = None
    steps = 0
    wall0 = time.perf_counter()
    with DeferredStop() as signals:
        with Recorder(out_dir / "run.mcap", metadata=metadata, attachments=attachments) as recorder:
            topics: set[str] = set()

            def record(topic: str, t_s: float, msg: dict[str, Any]) -> None:
                if topic not in topics:
                    recorder.add_channel(topic, f"quadcal{topic.replace('/', '.')}", PERMISSIVE_SCHEMA)
                    topics.add(topic)
                recorder.write(topic, int(round(t_s * 1e9)), msg)

            def flush_events(level: int = 2) -> None:
                for t_s, message in ctx.events:
                    recorder.log_event(int(round(t_s * 1e9)), message, level=level)
                ctx.events.clear()

            ctx.recorder_hook = record
            try:
                experiment.setup_policy(ctx)
                while plant.t_s < experiment.max_duration_s - 1e-9 and not experiment.finished(plant.t_s):
                    signals.check()
                    u = experiment.centroidal_step(ctx, plant.t_s, plant.q_prev, plant.q_now)
                    plant.step(u)
                    steps += 1
                    record(CENTROIDAL_TOPIC, plant.t_s, {
                        "q": plant.q_now, "u_n": u, "contact_force_world_n": plant.contact_forces_world_n.ravel()})
                    flush_events()
            except KeyboardInterrupt as exc:
                interrupted, stop_signal = True, signal_of(exc)
                ctx.event(plant.t_s, f"interrupted ({signal_name(stop_signal)})")
                flush_events(level=3)
            except BaseException as exc:
                ctx.event(plant.t_s, f"run aborted by {type(exc).__name__}: {exc}")
                flush_events(level=5)
                raise
            wall_s = time.perf_counter() - wall0
            metrics = experiment.metrics(ctx)
            summary = {
                "command": experiment.name, "profile": profile.name, "backend": plant.name, "params": plain(params),
                "metrics": plain(metrics), "safety_stop": None, "interrupted": interrupted,
                "stop_signal": signal_name(stop_signal), "ticks": steps,
                "duration_s": plant.t_s, "wall_time_s": wall_s,
                "realtime_factor": plant.t_s / wall_s if wall_s > 0 else None,
                "safety_counters": None, "version": __version__, "provenance": provenance(), "log": "run.mcap",
            }
            record_outcome(recorder, summary)
        report_error = write_summary_and_report(out_dir, summary, experiment, ctx)
    return RunOutcome(out_dir, summary, None, interrupted, report_error,
                      stop_signal=stop_signal if stop_signal is not None else signals.signum)
