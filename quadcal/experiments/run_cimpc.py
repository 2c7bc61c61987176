"""Contact-implicit MPC on the full robot (thesis chapter 3): trot, box climb, wall lean or stand.

Every h = 0.05 s (the reference's step) the policy plans from the measured centroidal pair (q_prev, q_now),
which stands for reference knots (q̄_k, q̄_{k+1}); the knot advances by one per tick. Every control period
the force-tracking controller (eq. 3.32) turns the held plan into joint torques. Both act on sensors only
(CentroidalObserver); ground truth reaches `observe` only, for metrics. A push (quadcal.experiments.disturbances)
is the simulator's: by default along world +y, for 0.1 s from 2 s. A fall seen in the estimate ends the run
half a second later; the truth (where there is one) grades it.

The policy's time budget is enforced on a real robot only: in simulation the world waits for the solve,
so every solve runs to its iteration count; solves longer than the budget are still counted (budget_overruns).
In simulation the solve stands for a planner beside the 1 kHz loop, as on a robot: it is not charged to the
control tick, and its plan reaches the tracking controller as late as the plant's compute-time mode says
(PlanLatency: `measured`, the solve's time on the run's compute clock, the thread's CPU time in simulation, so
that other work on the host does not delay plans; ideal: at once); until then the tracking controller keeps
tracking the plan before (`plan_delay_ms`), and its odometry trusts only the feet that plan loads. With
`--backend centroidal` the same policy drives the centroidal model itself (quadcal.cimpc.centroidal_backend),
through the same runner.
"""

from __future__ import annotations

import os
import time
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from quadcal.backends.base import Simulator, TimedPlant
from quadcal.cimpc.centroidal_backend import CentroidalBackend, CentroidalInput, CentroidalState
from quadcal.robot import Command, GroundTruth, SceneSpec, SensorState, StartPose
from quadcal.cimpc.force_tracking import FootTargets, ForceTrackingGains
from quadcal.cimpc.tracking_control import ForceTrackingController, PlanLatency
from quadcal.cimpc.model import BODY_POS, BODY_RPY, FEET, N_FEET
from quadcal.cimpc.policy import CIMPCPolicy, PolicyOptions, PolicyOutput
from quadcal.cimpc.reference import Reference
from quadcal.cimpc.state import configuration
from quadcal.errors import InputError
from quadcal.experiments.base import Experiment, RecomputedMetrics, RunContext, Target
from quadcal.experiments.disturbances import Disturbances
from quadcal.experiments.walking_params import (CIMPC_DEFAULT_DURATION_S, CIMPC_HOLD_AFTER_REFERENCE_S,
                                              RunCimpcParams)
from quadcal.experiments.falls import FallDetector
from quadcal.experiments.stats import timing_stats
from quadcal.experiments.cimpc_metrics import (SAMPLES_TOPIC, SOLVE_TARGET_MEDIAN_MS, TICKS_TOPIC, CimpcSamples,
                                              CimpcTicks, box_of, plots, run_metrics, wall_x_of)
from quadcal.cimpc.observer import CentroidalObserver
from quadcal.control.contact_force import ContactForces
from quadcal.cimpc.reference_library import load_reference
from quadcal.model.kinematics import RobotKinematics
from quadcal.model.standing import FOOT_RADIUS_M
from quadcal.profile import FallThresholds, Profile, ProfileFile
from quadcal.rotations import rpy_matrix_and_derivatives

BOX_LENGTH_M, BOX_WIDTH_M = 1.0, 1.2
WALL_THICKNESS_M, WALL_HEIGHT_M, WALL_WIDTH_M = 0.1, 1.0, 2.0
START_IK_ROUNDS = 5


def scene_for(ref: Reference) -> SceneSpec | None:
    """The MuJoCo world matching the reference's surfaces: the box occupies x ≥ edge up to its height; the
    wall's face is one foot radius beyond the reference's wall, where a foot centre at the wall touches it."""
    box, wall_x = box_of(ref.env), wall_x_of(ref.env)
    if box is not None:
        half_h = box.height_m / 2
        return SceneSpec("scene_box.xml", (
            ("box", "size", f"{BOX_LENGTH_M / 2} {BOX_WIDTH_M / 2} {half_h}"),
            ("box", "pos", f"{box.edge_x_m + BOX_LENGTH_M / 2} 0 {half_h}")))
    if wall_x is not None:
        face_x = wall_x + FOOT_RADIUS_M
        return SceneSpec("scene_wall.xml", (
            ("wall", "size", f"{WALL_THICKNESS_M / 2} {WALL_WIDTH_M / 2} {WALL_HEIGHT_M / 2}"),
            ("wall", "pos", f"{face_x + WALL_THICKNESS_M / 2} 0 {WALL_HEIGHT_M / 2}")))
    return None


def actual_configuration(truth: GroundTruth | None, fallback_q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The centroidal configuration and foot contacts from ground truth (CoM, base orientation, foot
    centres lowered by the foot radius); without ground truth, `fallback_q` (the estimate) and no contacts."""
    if truth is None:
        return fallback_q, np.zeros(N_FEET, dtype=bool)
    radius = np.array([0.0, 0.0, FOOT_RADIUS_M])
    q = configuration(truth.com_world_m - radius, truth.base_quat_wxyz, truth.foot_pos_world_m - radius)
    return q, truth.foot_contact


class RunCimpc(Experiment):
    name = "run-cimpc"

    def __init__(self, params: RunCimpcParams):
        self.p = params
        self.max_duration_s = params.duration_s or CIMPC_DEFAULT_DURATION_S.get(params.policy, 10.0)
        self.ticks = CimpcTicks.allocate(1, CimpcTicks.SHAPES)  # sized in setup
        self.samples = CimpcSamples.allocate(1, CimpcSamples.SHAPES)
        self.measured_force_source = ""
        self.knot = 0
        self.non_foot_contact_at: float | None = None
        self._planned: tuple[float, PolicyOutput, float, np.ndarray] | None = None  # for observe to log
        self._q_estimate = np.zeros(0)
        self.falls_estimated = FallDetector(FallThresholds())  # ends the run (the profile's, from setup)
        self.falls = FallDetector(FallThresholds())  # grades it (from the truth where there is one)
        self._t0: float | None = None
        self._tick = 0
        self._q_reference = np.zeros((2, 0))
        self._tick_t_s = 0.0
        self.plan_delay_ms: list[float] = []  # how late each plan reached the tracking controller

    @cached_property
    def reference(self) -> Reference:
        return load_reference(self.p.reference_ref)

    # --- world and start ------------------------------------------------------------------------
    def scene(self) -> SceneSpec | None:
        return scene_for(self.reference)

    def backend_options(self, backend_name: str) -> dict[str, Any]:
        """MuJoCo: the reference's world; the centroidal model: the reference itself."""
        if backend_name == "centroidal":
            return {"reference": self.reference}
        return super().backend_options(backend_name)

    def disturbances(self) -> Disturbances:
        return Disturbances(self.p.push, self.p.seed)

    def start_pose(self, profile_file: ProfileFile) -> StartPose:
        """At rest in the reference's first configuration: joints by leg IK so that the whole-robot CoM
        and the foot centres sit where q̄_0 puts them (raised by the foot radius)."""
        q0 = self.reference.q[0]
        kin = RobotKinematics(profile_file.profile)
        radius = np.array([0.0, 0.0, FOOT_RADIUS_M])
        rot, _ = rpy_matrix_and_derivatives(q0[BODY_RPY])
        com, feet = q0[BODY_POS] + radius, q0[FEET].reshape(N_FEET, 3) + radius
        q_joint = np.tile(profile_file.profile.gains.stand_q_rad, 4).astype(float)
        try:
            for _ in range(START_IK_ROUNDS):
                base = com - rot @ kin.com_base(q_joint)
                q_joint = kin.leg_ik((feet - base) @ rot, q_joint)
        except ValueError as exc:
            raise InputError(f"reference {self.reference.name!r}: the robot cannot stand in its first pose "
                             f"({exc})") from None
        return StartPose(tuple(com - rot @ kin.com_base(q_joint)), tuple(q0[BODY_RPY]), tuple(q_joint))

    # --- set-up -----------------------------------------------------------------------------------
    def setup(self, ctx: RunContext) -> None:
        """The policy, and the observer and gains of the force-tracking controller."""
        self.setup_policy(ctx)
        profile = ctx.profile
        ratio = self.reference.dt_s / ctx.backend.control_dt_s
        if abs(ratio - round(ratio)) > 1e-9:
            raise InputError(f"the reference's step {self.reference.dt_s:g} s is not a whole number of control "
                             f"periods ({ctx.backend.control_dt_s:g} s)")
        self._ticks_per_step = int(round(ratio))
        kin = RobotKinematics(profile)
        self.observer = CentroidalObserver(kin, ctx.backend.control_dt_s, self.reference.env, self.reference.dt_s,
                                           ContactForces(profile, kin))
        self.measured_force_source = self.observer.contact_forces.source.value
        control_dt_s = ctx.backend.control_dt_s
        self.ticks = CimpcTicks.allocate(int(self.max_duration_s / self.reference.dt_s) + 2, CimpcTicks.SHAPES)
        self.samples = CimpcSamples.allocate(int(self.max_duration_s / control_dt_s) + 2, CimpcSamples.SHAPES)
        gains = ForceTrackingGains(np.asarray(profile.gains.swing_kp_n_per_m),
                                   np.asarray(profile.gains.swing_kd_n_s_per_m))
        self.tracking = ForceTrackingController(self.observer, gains, ctx.backend.n_wheels)
        backend = ctx.backend
        self._beside_loop = isinstance(backend, Simulator)  # on a robot the solve still blocks the loop
        self.plan_latency = PlanLatency.of_plant(backend.sim_summary() if isinstance(backend, TimedPlant) else None)
        self._start = self.start_pose(ctx.profile_file)
        self.falls_estimated, self.falls = FallDetector(profile.falls), FallDetector(profile.falls)

    def setup_policy(self, ctx: RunContext) -> None:
        """The policy (budget enforced only on a robot, in real time: not on a Simulator) and the run length."""
        real_time = not isinstance(ctx.backend, Simulator)
        budget_s = self.p.time_budget_ms * 1e-3 if real_time else np.inf
        self.policy = CIMPCPolicy(self.reference, PolicyOptions(horizon=self.p.horizon, time_budget_s=budget_s))
        self._reference_forces = self.reference.dynamics().residual.contact_forces_world
        if self.p.duration_s is None and not self.reference.periodic:
            self.max_duration_s = self.reference.n_knots * self.reference.dt_s + CIMPC_HOLD_AFTER_REFERENCE_S
        ctx.event(0.0, f"CI-MPC on reference {self.reference.name!r}: {self.reference.n_knots} knots of "
                       f"{self.reference.dt_s:g} s, horizon {self.p.horizon}")

    # --- one control period -------------------------------------------------------------------
    def step(self, ctx: RunContext, state: SensorState | CentroidalState) -> Command | CentroidalInput:
        if self._t0 is None:
            if isinstance(state, SensorState):
                self.observer.reset(state, np.asarray(self._start.base_pos_world_m))
                self.tracking.reset(state)
            self._t0 = state.t_s
        t = state.t_s - self._t0
        if isinstance(state, CentroidalState):  # the model: its state is the configuration pair
            self._q_estimate = state.q_now
            return CentroidalInput(self.plan(ctx, t, state.q_prev, state.q_now).u)
        view = self.tracking.observe(state)
        self._q_estimate = view.q_now
        if self._tick % self._ticks_per_step == 0:
            solve0_s = ctx.compute_clock()
            out = self.plan(ctx, t, view.q_prev, view.q_now)
            solve_s = ctx.compute_clock() - solve0_s
            if self._beside_loop:
                ctx.ran_beside_loop(solve_s)
            # The first plan is in force at once: the robot stands still until the loop starts.
            delay_s = self.plan_latency.delay_s(solve_s) if self._tick else 0.0
            self.plan_delay_ms.append(1e3 * delay_s)
            planned_loaded = out.contact_force_world_n[:, 2] > self.observer.loaded_force_n
            self.tracking.set_targets(FootTargets(state.t_s, self.reference.dt_s,
                                                  out.foot_position_target_m + view.offset_world_m,
                                                  out.foot_velocity_target_m_s, out.foot_force_world_n,
                                                  planned_loaded),
                                      state.t_s + delay_s)
        self._tick += 1
        cmd, _ = self.tracking.compute(state, state.t_s)
        return cmd

    def plan(self, ctx: RunContext, t_s: float, q_prev: np.ndarray, q_now: np.ndarray) -> PolicyOutput:
        """One policy tick at the current knot; recorded on /cimpc, the knot then advances."""
        cpu0_s = time.thread_time()
        out = self.policy.solve(q_prev, q_now, self.knot)
        cpu_ms = 1e3 * (time.thread_time() - cpu0_s)
        base, offsets = self.policy.knot_window(self.knot, 2)
        self._q_reference = self.reference.q[base + 1] + offsets  # q̄_{k+1}, q̄_{k+2}
        self._tick_t_s = t_s
        self._planned = (t_s, out, cpu_ms, self._reference_forces(self.reference.w[base[0]]))
        ctx.record("/cimpc", t_s, {
            "knot": self.knot, "status": out.status, "iterations": out.iterations,
            "solve_ms": 1e3 * out.solve_time_s, "q_prev": q_prev, "q_now": q_now,
            "q_reference": self._q_reference[0],
            "u_n": out.u, "contact_force_world_n": out.contact_force_world_n.ravel(),
            "foot_position_target_m": out.foot_position_target_m.ravel(),
            "foot_velocity_target_m_s": out.foot_velocity_target_m_s.ravel()})
        if out.status != "solved":
            ctx.event(t_s, f"policy {out.status} at knot {self.knot} ({1e3 * out.solve_time_s:.1f} ms)")
        self.knot += 1
        return out

    def observe(self, ctx: RunContext, state: SensorState | CentroidalState, cmd: Any,
                truth: GroundTruth | None) -> None:
        """Log the tick against the actual configuration (truth, else the estimate); falls both ways."""
        t = state.t_s - (self._t0 or 0.0)
        q, contact = actual_configuration(truth, self._q_estimate)
        if self._planned is not None:
            tick_t_s, out, cpu_ms, reference_forces_n = self._planned
            self.ticks.add(tick_t_s, out, cpu_ms, self.policy.lcp_failures, q, self._q_reference[0],
                           reference_forces_n)
            ctx.record(TICKS_TOPIC, state.t_s, self.ticks.row())
            self._planned = None
        s = min((t - self._tick_t_s) / self.reference.dt_s, 1.0)  # the reference between its knots
        foot_force_n = (self.observer.contact_forces.vertical_n(state) if isinstance(state, SensorState)
                        else np.full(N_FEET, np.nan))
        non_foot_contact = truth is not None and truth.non_foot_contact
        self.samples.append(t_s=t, q_actual=q, q_reference=(1.0 - s) * self._q_reference[0] + s * self._q_reference[1],
                            contact=contact, non_foot_contact=non_foot_contact, measured_force_n=foot_force_n)
        ctx.record(SAMPLES_TOPIC, state.t_s, self.samples.row())
        if non_foot_contact and self.non_foot_contact_at is None:
            self.non_foot_contact_at = t
            ctx.event(t, "a body other than a foot touched the world")
        q_est = self._q_estimate
        if self.falls_estimated.update(t, float(q_est[2]), float(q_est[3]), float(q_est[4])) is not None:
            ctx.event(t, f"fell (estimate): {self.falls_estimated.reason}")
        if self.falls.update(t, float(q[2]), float(q[3]), float(q[4])) is not None:
            ctx.event(t, f"fell: {self.falls.reason}")

    def done(self, ctx: RunContext, state: SensorState | CentroidalState) -> bool:
        """Half a second after a fall seen in the estimate."""
        fell_at = self.falls_estimated.fell_at_s
        return fell_at is not None and self._t0 is not None and state.t_s - self._t0 > fell_at + 0.5

    # --- results ------------------------------------------------------------------------------
    def metrics(self, ctx: RunContext) -> dict[str, Any]:
        """The traces' metrics (cimpc_metrics.run_metrics) and the run's set-up: reference, BLAS threads, machine
        load and where measured foot forces came from."""
        observer = getattr(self, "observer", None)
        if isinstance(ctx.backend, CentroidalBackend):
            observer = None  # the model reports no sensors: no contact forces used
        return {"reference": self.reference.name,
                **run_metrics(self.ticks.view(), self.samples.view(), self.reference.env, ctx.profile.falls,
                              self.p.time_budget_ms),
                "plan_delay_ms": timing_stats(self.plan_delay_ms), **self.setup_metrics(observer)}

    @staticmethod
    def setup_metrics(observer: CentroidalObserver | None) -> dict[str, Any]:
        return {"blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"), "machine_load_1min": os.getloadavg()[0],
                "contact_force_source": observer.contact_forces.source.value if observer is not None else None}

    @classmethod
    def metrics_from_log(cls, log_path: Path, params: RunCimpcParams, profile: Profile) -> RecomputedMetrics:
        """The traces' metrics from the log's trace topics; the set-up's are facts of the machine and the
        controller at run time, which the log's traces do not hold."""
        ticks = CimpcTicks.from_log(log_path, TICKS_TOPIC, CimpcTicks.SHAPES)
        samples = CimpcSamples.from_log(log_path, SAMPLES_TOPIC, CimpcSamples.SHAPES)
        env = load_reference(params.reference_ref).env
        metrics = run_metrics(ticks, samples, env, profile.falls, params.time_budget_ms)
        return RecomputedMetrics(metrics, {k: "a fact of the run's set-up, not of its trace"
                                           for k in ("reference", "plan_delay_ms", "blas_threads",
                                                     "machine_load_1min", "contact_force_source")})

    def targets(self, metrics: dict[str, Any]) -> list[Target]:
        out = [Target("did not fall", not metrics["fell"], metrics.get("fell_reason") or ""),
               Target("only feet touched the world", metrics.get("non_foot_contact_at_s") is None,
                      "" if metrics.get("non_foot_contact_at_s") is None
                      else f"first at {metrics['non_foot_contact_at_s']:.2f} s"),
               Target("no interior-point failures", metrics.get("ip_failures") == 0, f"{metrics.get('ip_failures')}")]
        solve = metrics.get("solve_ms")
        if solve is not None and self.p.horizon == 2:
            out.append(Target(f"median solve ≤ {SOLVE_TARGET_MEDIAN_MS:g} ms (horizon 2)",
                              solve["median"] <= SOLVE_TARGET_MEDIAN_MS, f"{solve['median']:.2f} ms"))
        if "front_feet_on_box" in metrics:
            feet = metrics["front_feet_on_box"]
            out.append(Target("both front feet on the box", len(feet) == 2, ", ".join(feet) or "none"))
        if "feet_on_wall" in metrics:
            feet = metrics["feet_on_wall"]
            out.append(Target("both front feet on the wall", {"FR", "FL"} <= set(feet), ", ".join(feet) or "none"))
            out.append(Target("CoM shifted ≥ 5 cm", metrics["com_shift_m"] >= 0.05, f"{metrics['com_shift_m']:.3f} m"))
        return out

    def plot(self, ctx: RunContext, out_dir: Path) -> list[Path]:
        return plots(self.ticks.view(), self.samples.view(), out_dir, self.p.time_budget_ms, self.measured_force_source)
