"""What a CI-MPC run keeps for its metrics and plots, and the metrics themselves.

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

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadcal.cimpc.model import BODY_POS, BODY_RPY, FEET, FOOT_NAMES, N_FEET
from quadcal.cimpc.policy import PolicyOutput
from quadcal.cimpc.surfaces import Environment, Plane, TanhStep
from quadcal.experiments.stats import timing_stats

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


@dataclass
class CimpcLog:
    """Rows kept during a run: one per policy tick and one per control period; `measured_force_source` names
    where the measured foot forces come from (quadcal.control.contact_force)."""

    tick_t_s: list[float] = field(default_factory=list)
    q_actual: list[np.ndarray] = field(default_factory=list)
    q_reference: list[np.ndarray] = field(default_factory=list)
    status: list[str] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)
    solve_ms: list[float] = field(default_factory=list)
    solve_cpu_ms: list[float] = field(default_factory=list)
    planned_fz_n: list[np.ndarray] = field(default_factory=list)
    reference_fz_n: list[np.ndarray] = field(default_factory=list)
    sample_t_s: list[float] = field(default_factory=list)
    feet_m: list[np.ndarray] = field(default_factory=list)
    reference_feet_m: list[np.ndarray] = field(default_factory=list)
    contact: list[np.ndarray] = field(default_factory=list)
    measured_force_n: list[np.ndarray] = field(default_factory=list)
    measured_force_source: str = "foot sensor"

    def add_tick(self, t_s: float, out: PolicyOutput, cpu_ms: float, q_actual: np.ndarray, q_reference: np.ndarray,
                 reference_forces_n: np.ndarray) -> None:
        """One policy tick: its solve (wall and the solving thread's CPU time) and the actual vs reference
        configuration."""
        self.tick_t_s.append(t_s)
        self.q_actual.append(q_actual.copy())
        self.q_reference.append(q_reference.copy())
        self.status.append(out.status)
        self.iterations.append(out.iterations)
        self.solve_ms.append(1e3 * out.solve_time_s)
        self.solve_cpu_ms.append(cpu_ms)
        self.planned_fz_n.append(out.contact_force_world_n[:, 2].copy())
        self.reference_fz_n.append(reference_forces_n[:, 2].copy())

    def add_sample(self, t_s: float, q_actual: np.ndarray, q_reference: np.ndarray, contact: np.ndarray,
                   measured_force_n: np.ndarray | None) -> None:
        """One control period: feet (actual and reference), contacts and measured foot forces (NaN: none)."""
        self.sample_t_s.append(t_s)
        self.feet_m.append(q_actual[FEET].reshape(N_FEET, 3).copy())
        self.reference_feet_m.append(q_reference[FEET].reshape(N_FEET, 3).copy())
        self.contact.append(np.asarray(contact, dtype=bool).copy())
        self.measured_force_n.append(np.full(N_FEET, np.nan) if measured_force_n is None
                                     else np.asarray(measured_force_n, dtype=float).copy())

    def tracking_errors(self) -> dict[str, float | None]:
        """RMS body position (m), orientation (rad) and foot position (m) errors vs the reference."""
        if not self.q_actual:
            return {"body_position_m": None, "orientation_rad": None, "feet_m": None}
        err = np.asarray(self.q_actual) - np.asarray(self.q_reference)
        feet = err[:, FEET].reshape(-1, N_FEET, 3)

        def rms(e: np.ndarray) -> float:
            return float(np.sqrt(np.mean(np.sum(e**2, axis=-1))))

        return {"body_position_m": rms(err[:, BODY_POS]), "orientation_rad": rms(err[:, BODY_RPY]),
                "feet_m": rms(feet)}

    def solver(self, budget_ms: float) -> dict[str, Any]:
        """Solve times (ms: wall clock, and the solving thread's CPU time, which a busy machine does not
        inflate), policy evaluations per solve, statuses and solves over the budget (wall clock)."""
        return {"solve_ms": timing_stats(self.solve_ms), "solve_cpu_ms": timing_stats(self.solve_cpu_ms),
                "newton_iters_mean": float(np.mean(self.iterations)) if self.iterations else None,
                "statuses": {s: self.status.count(s) for s in sorted(set(self.status))},
                "budget_overruns": int(np.sum(np.asarray(self.solve_ms) > budget_ms))}

    def task(self, env: Environment) -> dict[str, Any]:
        """Box: front feet on the box top and the CoM's forward travel; wall: feet on the wall and the CoM's
        planar shift. Empty for other environments."""
        if not self.q_actual:
            return {}
        start, end = self.q_actual[0], self.q_actual[-1]
        feet, touching = self.feet_m[-1], self.contact[-1]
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

    def plots(self, out_dir: Path, budget_ms: float) -> list[Path]:
        """Foot heights (thesis Fig. 3.3), vertical contact forces (Fig. 3.4) and solve times."""
        from quadcal.record.plots import new_figure, save

        paths = []
        if self.sample_t_s:
            t = np.asarray(self.sample_t_s)
            feet, ref = np.asarray(self.feet_m), np.asarray(self.reference_feet_m)
            fig, (ax,) = new_figure(1)
            for i, name in enumerate(FOOT_NAMES):
                line, = ax.plot(t, feet[:, i, 2] * 1e2, lw=1.0, label=name)
                ax.plot(t, ref[:, i, 2] * 1e2, lw=0.8, ls="--", color=line.get_color())
            ax.set_ylabel("foot height (cm); dashed: reference")
            ax.set_xlabel("time (s)")
            ax.legend(ncol=4, fontsize=8)
            paths.append(save(fig, out_dir / "foot_heights.png"))
        if self.tick_t_s:
            t = np.asarray(self.tick_t_s)
            planned, ref = np.asarray(self.planned_fz_n), np.asarray(self.reference_fz_n)
            measured = np.asarray(self.measured_force_n)
            fig, axes = new_figure(N_FEET, row_height_in=1.8)
            for i, (ax, name) in enumerate(zip(axes, FOOT_NAMES)):
                ax.plot(t, planned[:, i], lw=1.0, label="planned")
                ax.plot(t, ref[:, i], lw=0.8, ls="--", label="reference")
                if np.isfinite(measured[:, i]).any():
                    ax.plot(self.sample_t_s, measured[:, i], lw=0.5, alpha=0.6, label=self.measured_force_source)
                ax.set_ylabel(f"{name} f_z (N)")
            axes[0].legend(ncol=3, fontsize=8)
            axes[-1].set_xlabel("time (s)")
            paths.append(save(fig, out_dir / "normal_forces.png"))
            fig, (ax,) = new_figure(1)
            ax.plot(t, self.solve_ms, ".", ms=3, label="wall clock")
            ax.plot(t, self.solve_cpu_ms, ".", ms=2, label="thread CPU")
            ax.axhline(budget_ms, color="r", lw=0.8, ls="--", label=f"budget {budget_ms:g} ms")
            ax.axhline(SOLVE_TARGET_MEDIAN_MS, color="k", lw=0.8, ls=":", label="2 ms (median target)")
            ax.set_yscale("log")
            ax.set_ylabel("policy solve (ms)")
            ax.set_xlabel("time (s)")
            ax.legend(fontsize=8)
            paths.append(save(fig, out_dir / "solve_times.png"))
        return paths
