"""Foot-sensor calibration: offset and scale of each foot's raw pressure reading (REALISM §4), from still stances.

The robot stands on four feet, then, for each shift in `shifts_mm` and each foot in turn, moves its body away
from that foot (towards the opposite corner, so the CoM lies well inside the other three feet's triangle), takes
the weight off it, lifts it and stands still on three feet; then it puts the foot down and returns to the stand.
Each still stance is averaged (raw readings, joint angles, IMU tilt) and quadcal.calibration.foot_fit turns the
stances into one line r = o + k F per foot, with the robot's weight from the profile's model and the loads from
each stance's statics. A last four-foot stand, not used by the fit, checks it: the calibrated forces must add up
to the weight.

Uses only SensorState (raw foot readings, encoders, IMU). Ground truth (a Simulator only, in metrics): the
sensors' drawn scale and offset (the summary's `sim.draw`; the ideal plant reports raw = F, scale 1 and offset
0), the true contact forces during the check, and the simulated robot's mass.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadcal.backends.base import TimedPlant
from quadcal.calibration.foot_fit import FootFit, StanceReading, fit_feet, three_foot_loads_n
from quadcal.calibration.motion import JointMove
from quadcal.calibration.plan import Plan, PlanStep
from quadcal.calibration.probe import tilt_rotation
from quadcal.calibration.stance import StanceKinematics
from quadcal.calibration.stance_control import ALL_FEET, StanceController
from quadcal.calibration.truth import mass_truth
from quadcal.constants import GRAVITY_M_S2
from quadcal.errors import InputError, SolverFailed
from quadcal.experiments.base import RunContext, Target, check_seed, standing_start
from quadcal.experiments.scripted import ScriptedExperiment
from quadcal.model.kinematics import RobotKinematics
from quadcal.profile import ProfileFile
from quadcal.robot import LEG_NAMES, Command, GroundTruth, StartPose

STAND_S = 1.0
MOVE_S = 0.5
SETTLE_S = 0.3
LOAD_S = 0.3
LIFT_S = 0.3
LIFT_HEIGHT_M = 0.03
STILL_S = 0.5              # after a lift, before averaging: the pads and the body settle
LINEARITY_LIMIT = 0.05     # largest residual ≤ 5 % of the full reading; the statics' loads alone carry ~±2 N (pads)
ACCURACY_LIMIT = 0.03      # the 3 % targets


@dataclass(frozen=True)
class CalibrateFeetParams:
    shifts_mm: tuple[float, ...] = (40.0,)
    average_s: float = 0.5
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.shifts_mm or not all(20.0 <= s <= 70.0 for s in self.shifts_mm):
            raise InputError(f"--shift-mm: expected one or more body shifts of 20 to 70 mm, got {self.shifts_mm}")
        if not 0.1 <= self.average_s <= 5.0:
            raise InputError(f"--average-s: expected 0.1 to 5 s, got {self.average_s:g}")
        check_seed(self.seed)


@dataclass
class _Window:
    """One still window's samples."""

    raw: list[np.ndarray]
    feet_xy_m: list[np.ndarray]
    com_xy_m: list[np.ndarray]


def _per_foot(values: Any) -> dict[str, Any]:
    """{FR: …, FL: …, RR: …, RL: …} of four values (or pairs)."""
    return dict(zip(LEG_NAMES, np.asarray(values, dtype=float).tolist()))


class CalibrateFeet(ScriptedExperiment):
    name = "calibrate-feet"

    def __init__(self, params: CalibrateFeetParams):
        super().__init__()
        self.p = params
        n_lifts = 4 * len(params.shifts_mm)
        lift_s = 2 * MOVE_S + SETTLE_S + 2 * LOAD_S + 2 * LIFT_S + STILL_S + params.average_s
        # The procedure ends itself (done()); this limit only guards against a bug, with a wide margin.
        self.max_duration_s = 1.5 * (STAND_S + 3 * params.average_s + n_lifts * lift_s) + 5.0
        self.readings: list[StanceReading] = []
        self.labels: list[str] = []
        self.fit: FootFit | None = None
        self.failure: str | None = None
        self.check_raw: np.ndarray | None = None
        self._truth_to: list[np.ndarray] | None = None  # where observe() puts the true forces (a window's)
        self._true_forces: list[np.ndarray] = []         # during the check
        self._stance_true_forces: list[np.ndarray] = []  # per stance, its window's mean

    def start_pose(self, profile_file: ProfileFile) -> StartPose:
        return standing_start(profile_file, clearance_m=0.002)

    def setup(self, ctx: RunContext) -> None:
        self.wall0 = time.perf_counter()
        self.kin = RobotKinematics(ctx.profile)
        self.weight_n = self.kin.mass_kg * GRAVITY_M_S2
        self.stance = StanceKinematics(self.kin, ctx.profile)
        self.q_des = self.stance.q_stand_rad.copy()
        self.control = StanceController(ctx.profile, self.kin)
        self.poses: list[tuple[int, np.ndarray, np.ndarray]] = []  # (lifted foot, q shifted, q lifted)
        for shift_m in (s * 1e-3 for s in self.p.shifts_mm):
            for foot in range(4):
                p_xy = self.stance.p_feet_stand_base_m[foot, 0:2]
                away = -shift_m * p_xy / np.linalg.norm(p_xy)
                feet = self.stance.feet_for_body_pose(np.array([away[0], away[1], 0.0]))
                q_shift = self.stance.solve(feet)  # reachable, or a clear error before moving
                q_lift = self.stance.solve(self.stance.lifted(feet, (foot,), LIFT_HEIGHT_M), q_shift)
                self.poses.append((foot, q_shift, q_lift))

    # --- motion primitives -------------------------------------------------------------------------
    def _go(self, q_to: np.ndarray, duration_s: float) -> Iterator[Command]:
        move = JointMove(self.q_des.copy(), q_to, self.state.t_s, duration_s)
        while self.state.t_s < move.t_end_s:
            self.q_des, dq = move.at(self.state.t_s)
            yield self.pd(self.q_des, dq)
        self.q_des = q_to.copy()

    def _average(self, on_ground: np.ndarray, label: str, ctx: RunContext) -> Iterator[Command]:
        """Hold still for average_s and keep the window's mean as a StanceReading."""
        w = _Window([], [], [])
        true_forces: list[np.ndarray] = []
        self._truth_to = true_forces
        t_end = self.state.t_s + self.p.average_s
        while self.state.t_s < t_end:
            s = self.state
            r_t = tilt_rotation(s.imu_quat_wxyz)
            w.raw.append(np.asarray(s.foot_force_raw, dtype=float))
            w.feet_xy_m.append((self.kin.foot_positions_base(s.q_joint_rad) @ r_t.T)[:, 0:2])
            w.com_xy_m.append((r_t @ self.kin.com_base(s.q_joint_rad))[0:2])
            yield self.pd(self.q_des)
        self._truth_to = None
        if true_forces:
            self._stance_true_forces.append(np.mean(true_forces, axis=0))
        reading = StanceReading(np.mean(w.raw, axis=0), np.mean(w.feet_xy_m, axis=0), np.mean(w.com_xy_m, axis=0),
                                on_ground.copy())
        self.readings.append(reading)
        self.labels.append(label)
        ctx.event(self.state.t_s, f"{label}: raw " + ", ".join(f"{n} {v:.1f}" for n, v in zip(LEG_NAMES, reading.raw)))
        ctx.record("/calibration/foot_stance", self.state.t_s,
                   {"label": label, **{f"raw_{n}": float(v) for n, v in zip(LEG_NAMES, reading.raw)},
                    **{f"on_ground_{n}": int(v) for n, v in zip(LEG_NAMES, on_ground)}})

    # --- the procedure -----------------------------------------------------------------------------
    def procedure(self, ctx: RunContext) -> Iterator[Command]:
        four = np.ones(4, dtype=bool)
        yield from self.hold(STAND_S)
        yield from self._average(four, "four feet", ctx)
        for foot, q_shift, q_lift in self.poses:
            three = tuple(i for i in ALL_FEET if i != foot)
            on_ground = np.array([i != foot for i in ALL_FEET])
            yield from self._go(q_shift, MOVE_S)
            self.control.shift_load(self.state, ALL_FEET, 0.5 * SETTLE_S)
            yield from self.hold(SETTLE_S)
            self.control.shift_load(self.state, three, LOAD_S)
            yield from self.hold(LOAD_S)
            yield from self._go(q_lift, LIFT_S)
            yield from self.hold(STILL_S)
            yield from self._average(on_ground, f"{LEG_NAMES[foot]} lifted", ctx)
            yield from self._go(q_shift, LIFT_S)
            self.control.shift_load(self.state, ALL_FEET, LOAD_S)
            yield from self.hold(LOAD_S)
            yield from self._go(self.stance.q_stand_rad, MOVE_S)
            self.control.shift_load(self.state, ALL_FEET, 0.5 * SETTLE_S)
        yield from self.hold(SETTLE_S)
        yield from self._average(four, "four feet again", ctx)
        try:
            self.fit = fit_feet(self.readings, self.weight_n)
        except SolverFailed as exc:
            self.failure = str(exc)
            ctx.event(self.state.t_s, self.failure)
            return
        ctx.event(self.state.t_s, "scales " + ", ".join(
            f"{n} {k:.3f} raw/N" for n, k in zip(LEG_NAMES, self.fit.scale_raw_per_n)))
        self._truth_to = self._true_forces
        check: list[np.ndarray] = []
        t_end = self.state.t_s + self.p.average_s
        while self.state.t_s < t_end:
            check.append(np.asarray(self.state.foot_force_raw, dtype=float))
            yield self.pd(self.q_des)
        self._truth_to = None
        self.check_raw = np.mean(check, axis=0)

    def observe(self, ctx: RunContext, state: Any, cmd: Any, truth: GroundTruth | None) -> None:
        if self._truth_to is not None and truth is not None:
            self._truth_to.append(np.asarray(truth.foot_force_n, dtype=float))

    # --- results -----------------------------------------------------------------------------------
    def metrics(self, ctx: RunContext) -> dict[str, Any]:
        failure = self.failure or (None if self.finished else "the procedure did not finish (run cut short)")
        out: dict[str, Any] = {"failure": failure, "wall_time_s": time.perf_counter() - self.wall0,
                               "weight_model_n": self.weight_n, "stances": len(self.readings)}
        fit = self.fit
        if fit is not None:
            out["foot_offset_raw"] = _per_foot(fit.offset_raw)
            out["foot_scale_raw_per_n"] = _per_foot(fit.scale_raw_per_n)
            out["foot_scale_interval95"] = _per_foot(fit.scale_interval95)
            out["foot_offset_interval95_raw"] = _per_foot(fit.offset_interval95_raw)
            out["foot_linearity_percent"] = _per_foot(100.0 * fit.linearity)
            out["foot_max_load_n"] = _per_foot(fit.max_load_n)
            out["com_offset_xy_mm"] = dict(zip("xy", (1e3 * fit.com_offset_xy_m).tolist()))
        if fit is not None and self.check_raw is not None:
            forces = fit.forces_n(self.check_raw)
            out["check_forces_n"] = _per_foot(forces)
            out["check_sum_n"] = float(forces.sum())
        if isinstance(ctx.backend, TimedPlant):
            out.update(self._truth_metrics(ctx.backend, ctx, out))
        return out

    def _truth_metrics(self, plant: TimedPlant, ctx: RunContext, out: dict[str, Any]) -> dict[str, Any]:
        draw = plant.sim_summary().get("draw")
        if draw is not None:
            scale_true = np.array(draw["foot_scale_raw_per_n"])
            offset_true = np.array(draw["foot_offset_raw"])
        else:  # the ideal plant reports raw = rint(F) (quadcal.robot_model.foot_sensors)
            scale_true, offset_true = np.ones(4), np.zeros(4)
        weight_true = mass_truth(ctx.profile, self.stance.q_stand_rad).mass_kg * GRAVITY_M_S2
        t: dict[str, Any] = {"foot_scale_true": _per_foot(scale_true),
                             "foot_offset_true": _per_foot(offset_true),
                             "weight_true_n": weight_true}
        fit = self.fit
        if fit is not None:
            standing_raw = scale_true * weight_true / 4.0
            t["foot_scale_error_percent"] = _per_foot(100.0 * (fit.scale_raw_per_n / scale_true - 1.0))
            t["foot_offset_error_raw"] = _per_foot(fit.offset_raw - offset_true)
            # An offset of −1 raw has no meaningful 3 %: its error is graded against the reading at a quarter
            # of the weight (the standing load), which is what it falsifies in newtons.
            t["foot_offset_error_percent_of_standing"] = _per_foot(
                100.0 * (fit.offset_raw - offset_true) / standing_raw)
            t["scale_true_in_interval"] = dict(zip(LEG_NAMES, [
                bool(lo <= k <= hi) for (lo, hi), k in zip(fit.scale_interval95, scale_true)]))
        if fit is not None and len(self._stance_true_forces) == len(self.readings):
            # How far the statics' loads (the fit's references) are from the simulated contact forces.
            t["stance_load_error_n"] = {label: _per_foot(loads - true) for label, loads, true in zip(
                self.labels, self._statics_loads(fit), self._stance_true_forces) if loads is not None}
        if "check_sum_n" in out:
            t["check_sum_error_percent"] = 100.0 * (out["check_sum_n"] / weight_true - 1.0)
            if self._true_forces:
                t["check_true_forces_n"] = _per_foot(np.mean(self._true_forces, axis=0))
        return t

    def _statics_loads(self, fit: FootFit) -> list[np.ndarray | None]:
        """Each stance's loads from its statics with the fitted CoM (None on four feet: indeterminate)."""
        return [three_foot_loads_n(r, r.com_model_xy_m + fit.com_offset_xy_m, self.weight_n)
                if r.on_ground.sum() == 3 else None for r in self.readings]

    def targets(self, metrics: dict[str, Any]) -> list[Target]:
        out = [Target("calibration completed", metrics["failure"] is None, metrics["failure"] or "four lines fitted")]
        if "foot_linearity_percent" in metrics:
            worst = max(metrics["foot_linearity_percent"].values())
            out.append(Target(f"linear within {100 * LINEARITY_LIMIT:g} %", worst <= 100 * LINEARITY_LIMIT,
                              f"largest residual {worst:.2f} % of the full reading"))
        limit = 100 * ACCURACY_LIMIT
        for key, what in (("foot_scale_error_percent", "scales"),
                          ("foot_offset_error_percent_of_standing", "offsets (of the standing reading)")):
            if key in metrics:
                worst = max(abs(v) for v in metrics[key].values())
                out.append(Target(f"{what} within {limit:g} % of the simulated sensor", worst <= limit,
                                  f"worst {worst:.2f} %"))
        if "check_sum_error_percent" in metrics:
            err = metrics["check_sum_error_percent"]
            out.append(Target(f"summed forces at rest = weight within {limit:g} %", abs(err) <= limit,
                              f"{metrics['check_sum_n']:.1f} N vs {metrics['weight_true_n']:.1f} N ({err:+.2f} %)"))
        return out

    def plot(self, ctx: RunContext, out_dir: Path) -> list[Path]:
        from quadcal.calibration.plots import foot_fit_plot

        if self.fit is None:
            return []
        return [foot_fit_plot(self.fit, out_dir / "calibrate_feet_lines.png")]


def plan(params: CalibrateFeetParams) -> Plan:
    """The run's steps from the same constants as CalibrateFeet.procedure (quadcal.calibration.plan); each
    "average" step is one stance of the fit (the summary's `stances`, the log's /calibration/foot_stance)."""
    steps = [PlanStep("stand on four feet in the standing pose", STAND_S),
             PlanStep("average the raw readings: four feet", params.average_s)]
    for shift_mm in params.shifts_mm:
        for name in LEG_NAMES:
            steps += [PlanStep(f"{name}: shift the body {shift_mm:g} mm away from {name} (feet planted)", MOVE_S),
                      PlanStep("settle on four feet", SETTLE_S),
                      PlanStep(f"take the load off {name}", LOAD_S),
                      PlanStep(f"lift {name} {LIFT_HEIGHT_M * 1e3:g} mm", LIFT_S),
                      PlanStep("stand still on three feet", STILL_S),
                      PlanStep(f"average the raw readings: {name} lifted", params.average_s),
                      PlanStep(f"set {name} down", LIFT_S),
                      PlanStep("load all four feet", LOAD_S),
                      PlanStep("back to the standing pose", MOVE_S)]
    steps += [PlanStep("settle on four feet", SETTLE_S),
              PlanStep("average the raw readings: four feet again", params.average_s),
              PlanStep("check: hold still; the calibrated forces must add up to the weight", params.average_s)]
    return Plan("calibrate-feet", tuple(steps), (
        "each average shows on the progress line as \"LABEL: raw FR …, FL …, RR …, RL …\"",
        "a lifted foot must clear the ground: watch it; Ctrl-C puts the robot into the safe stop"))
