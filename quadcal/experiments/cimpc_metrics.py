"""What a CI-MPC run keeps for its metrics and plots (two typed traces), and the metrics, computed from the traces
alone so that a log's trace topics give them again (`quadcal log report`).

Configurations are centroidal (the robot's world lowered by the foot radius, see cimpc_observer): q (18) =
[CoM (m), roll/pitch/yaw (rad), feet FR, FL, RR, RL (m)]. At every policy tick k the actual configuration
(ground truth on a simulator, the estimate on a robot) is compared with the reference knot it stands
for, q̄_{k+1}; tracking errors are RMS over those ticks of ‖Δ CoM‖, ‖Δ rpy‖ and, over ticks and feet,
‖Δ p_foot‖. Between ticks every control period keeps the feet, their contacts and (robots) foot forces.

Task metrics use the reference's surfaces at the end of the run: a front foot is on the box when it
touches something with its centre within 1 cm of the box top and past the box edge; a foot is on the
wall when it touches something within 1 cm of the wall plane and at least 5 cm above the ground.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from quadcal.cimpc.model import BODY_POS, BODY_RPY, FEET, FOOT_NAMES, N_FEET
from quadcal.cimpc.policy import PolicyOutput
from quadcal.cimpc.surfaces import Environment, Plane, TanhStep
from quadcal.experiments.falls import FallDetector
from quadcal.experiments.stats import timing_stats
from quadcal.experiments.trace import Trace
from quadcal.profile import FallThresholds

ON_SURFACE_TOLERANCE_M = 0.01
WALL_FOOT_MIN_HEIGHT_M = 0.05
SOLVE_TARGET_MEDIAN_MS = 2.0


def box_of(env: Environment) -> TanhStep | None:
    """The environment's smooth box step, if it has one."""
    return next((c.surface for c in env.contacts if isinstance(c.surface, TanhStep)), None)


def wall_x_of(env: Environment) -> float | None:
    """x of the environment's wall plane n·p ≥ offset with n = −e_x (x ≤ −offset), if it has one."""
    for c in env.contacts:
        s = c.surface
        if isinstance(s, Plane) and np.allclose(np.asarray(s.normal) / np.linalg.norm(s.normal), (-1.0, 0.0, 0.0)):
            return -s.offset_m
    return None


STATUSES = ("solved", "truncated", "fallback")  # PolicyOutput.status, stored by index
TICKS_TOPIC = "/cimpc/trace/tick"
SAMPLES_TOPIC = "/cimpc/trace/sample"
N_Q = 18


@dataclass(kw_only=True)
class CimpcTicks(Trace):
    """One row per policy tick: the actual configuration (truth on a simulator, else the estimate) against the
    reference knot it stands for, q̄_{k+1}; the solve (wall and the solving thread's CPU time, ms), its status
    (index into STATUSES), iterations, the policy's interior-point failures so far, and planned and reference
    vertical foot forces (N)."""

    t_s: np.ndarray
    q_actual: np.ndarray
    q_reference: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    solve_ms: np.ndarray
    solve_cpu_ms: np.ndarray
    ip_failures: np.ndarray
    planned_fz_n: np.ndarray
    reference_fz_n: np.ndarray
    DTYPES = {"status": np.int64, "iterations": np.int64, "ip_failures": np.int64}
    SHAPES: ClassVar[dict[str, tuple[int, ...]]] = {
        "t_s": (), "q_actual": (N_Q,), "q_reference": (N_Q,), "status": (), "iterations": (), "solve_ms": (),
        "solve_cpu_ms": (), "ip_failures": (), "planned_fz_n": (N_FEET,), "reference_fz_n": (N_FEET,)}

    def add(self, t_s: float, out: PolicyOutput, cpu_ms: float, ip_failures: int, q_actual: np.ndarray,
            q_reference: np.ndarray, reference_forces_n: np.ndarray) -> None:
        self.append(t_s=t_s, q_actual=q_actual, q_reference=q_reference, status=STATUSES.index(out.status),
                    iterations=out.iterations, solve_ms=1e3 * out.solve_time_s, solve_cpu_ms=cpu_ms,
                    ip_failures=ip_failures, planned_fz_n=out.contact_force_world_n[:, 2],
                    reference_fz_n=reference_forces_n[:, 2])


@dataclass(kw_only=True)
class CimpcSamples(Trace):
    """One row per control period: the actual configuration and the reference between its knots, foot contacts,
    whether a body other than a foot touches the world (simulators), and the measured vertical foot forces (N;
    NaN: none, the centroidal model)."""

    t_s: np.ndarray
    q_actual: np.ndarray
    q_reference: np.ndarray
    contact: np.ndarray
    non_foot_contact: np.ndarray
    measured_force_n: np.ndarray
    DTYPES = {"contact": bool, "non_foot_contact": bool}
    SHAPES: ClassVar[dict[str, tuple[int, ...]]] = {
        "t_s": (), "q_actual": (N_Q,), "q_reference": (N_Q,), "contact": (N_FEET,), "non_foot_contact": (),
        "measured_force_n": (N_FEET,)}

    @property
    def feet_m(self) -> np.ndarray:
        return self.q_actual[:, FEET].reshape(-1, N_FEET, 3)

    @property
    def reference_feet_m(self) -> np.ndarray:
        return self.q_reference[:, FEET].reshape(-1, N_FEET, 3)


def tracking_errors(ticks: CimpcTicks) -> dict[str, float | None]:
    """RMS body position (m), orientation (rad) and foot position (m) errors vs the reference."""
    if not ticks.n:
        return {"body_position_m": None, "orientation_rad": None, "feet_m": None}
    err = ticks.q_actual - ticks.q_reference
    feet = err[:, FEET].reshape(-1, N_FEET, 3)

    def rms(e: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum(e**2, axis=-1))))

    return {"body_position_m": rms(err[:, BODY_POS]), "orientation_rad": rms(err[:, BODY_RPY]), "feet_m": rms(feet)}


def solver_metrics(ticks: CimpcTicks, budget_ms: float) -> dict[str, Any]:
    """Solve times (ms: wall clock, and the solving thread's CPU time, which a busy machine does not inflate),
    policy evaluations per solve, statuses and solves over the budget (wall clock)."""
    statuses = [STATUSES[i] for i in ticks.status]
    return {"solve_ms": timing_stats(ticks.solve_ms.tolist()),
            "solve_cpu_ms": timing_stats(ticks.solve_cpu_ms.tolist()),
            "newton_iters_mean": float(np.mean(ticks.iterations)) if ticks.n else None,
            "statuses": {s: statuses.count(s) for s in sorted(set(statuses))},
            "budget_overruns": int(np.sum(ticks.solve_ms > budget_ms))}


def task_metrics(ticks: CimpcTicks, samples: CimpcSamples, env: Environment) -> dict[str, Any]:
    """Box: front feet on the box top and the CoM's forward travel; wall: feet on the wall and the CoM's planar
    shift. Empty for other environments."""
    if not ticks.n or not samples.n:
        return {}
    start, end = ticks.q_actual[0], ticks.q_actual[-1]
    feet, touching = samples.feet_m[-1], samples.contact[-1]
    out: dict[str, Any] = {}
    box = box_of(env)
    if box is not None:
        on_top = np.abs(feet[:, 2] - box.height_m) <= ON_SURFACE_TOLERANCE_M
        on = touching & on_top & (feet[:, 0] > box.edge_x_m)
        out["front_feet_on_box"] = [FOOT_NAMES[i] for i in (0, 1) if on[i]]
        out["com_forward_m"] = float(end[0] - start[0])
    wall_x = wall_x_of(env)
    if wall_x is not None:
        at_wall = np.abs(feet[:, 0] - wall_x) <= ON_SURFACE_TOLERANCE_M
        on = touching & at_wall & (feet[:, 2] >= WALL_FOOT_MIN_HEIGHT_M)
        out["feet_on_wall"] = [FOOT_NAMES[i] for i in range(N_FEET) if on[i]]
        out["com_shift_m"] = float(np.linalg.norm(end[:2] - start[:2]))
        out["com_shift_xy_m"] = (end[:2] - start[:2]).tolist()
    return out


def run_metrics(ticks: CimpcTicks, samples: CimpcSamples, env: Environment, falls: FallThresholds,
                budget_ms: float) -> dict[str, Any]:
    """Every metric the traces determine: the fall (the profile's thresholds over the samples' actual
    configuration), the first touch by a body other than a foot, distance, tracking, solver and task metrics."""
    detector = FallDetector(falls)
    for t, q in zip(samples.t_s, samples.q_actual):
        if detector.update(float(t), float(q[2]), float(q[3]), float(q[4])) is not None:
            break
    touched = np.flatnonzero(samples.non_foot_contact)
    q = ticks.q_actual
    return {"fell": detector.fell, "fell_at_s": detector.fell_at_s, "fell_reason": detector.reason or None,
            "non_foot_contact_at_s": float(samples.t_s[touched[0]]) if touched.size else None,
            "distance_m": float(q[-1, 0] - q[0, 0]) if ticks.n else 0.0,
            "tracking_error": tracking_errors(ticks), **solver_metrics(ticks, budget_ms),
            "ip_failures": int(ticks.ip_failures[-1]) if ticks.n else 0, "policy_ticks": ticks.n,
            **task_metrics(ticks, samples, env)}


def plots(ticks: CimpcTicks, samples: CimpcSamples, out_dir: Path, budget_ms: float,
          measured_force_source: str) -> list[Path]:
    """Foot heights (thesis Fig. 3.3), vertical contact forces (Fig. 3.4) and solve times."""
    from quadcal.record.plots import new_figure, save

    paths = []
    if samples.n:
        t = samples.t_s
        feet, ref = samples.feet_m, samples.reference_feet_m
        fig, (ax,) = new_figure(1)
        for i, name in enumerate(FOOT_NAMES):
            line, = ax.plot(t, feet[:, i, 2] * 1e2, lw=1.0, label=name)
            ax.plot(t, ref[:, i, 2] * 1e2, lw=0.8, ls="--", color=line.get_color())
        ax.set_ylabel("foot height (cm); dashed: reference")
        ax.set_xlabel("time (s)")
        ax.legend(ncol=4, fontsize=8)
        paths.append(save(fig, out_dir / "foot_heights.png"))
    if ticks.n:
        t = ticks.t_s
        measured = samples.measured_force_n
        fig, axes = new_figure(N_FEET, row_height_in=1.8)
        for i, (ax, name) in enumerate(zip(axes, FOOT_NAMES)):
            ax.plot(t, ticks.planned_fz_n[:, i], lw=1.0, label="planned")
            ax.plot(t, ticks.reference_fz_n[:, i], lw=0.8, ls="--", label="reference")
            if np.isfinite(measured[:, i]).any():
                ax.plot(samples.t_s, measured[:, i], lw=0.5, alpha=0.6, label=measured_force_source)
            ax.set_ylabel(f"{name} f_z (N)")
        axes[0].legend(ncol=3, fontsize=8)
        axes[-1].set_xlabel("time (s)")
        paths.append(save(fig, out_dir / "normal_forces.png"))
        fig, (ax,) = new_figure(1)
        ax.plot(t, ticks.solve_ms, ".", ms=3, label="wall clock")
        ax.plot(t, ticks.solve_cpu_ms, ".", ms=2, label="thread CPU")
        ax.axhline(budget_ms, color="r", lw=0.8, ls="--", label=f"budget {budget_ms:g} ms")
        ax.axhline(SOLVE_TARGET_MEDIAN_MS, color="k", lw=0.8, ls=":", label="2 ms (median target)")
        ax.set_yscale("log")
        ax.set_ylabel("policy solve (ms)")
        ax.set_xlabel("time (s)")
        ax.legend(fontsize=8)
        paths.append(save(fig, out_dir / "solve_times.png"))
    return paths
