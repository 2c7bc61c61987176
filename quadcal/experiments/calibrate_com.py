"""CoM calibration: the bisection search of thesis §4.2 (Algorithms 1 and 2), the CoM height by tilting
(§4.5, future work) and, with --verify, a balance on two diagonal feet that relies on the estimate (§4.4.2).

The procedure is one script of robot motions driven tick by tick (a generator: each `yield` is one control tick)
that uses only SensorState: joint encoders for the stance, joint torques for the weight, the IMU for tilt, the
feet's vertical contact forces (quadcal.control.contact_force) for the centre of pressure. The joint position
controller feeds the measured weight forward (quadcal.calibration.stance_control). For each diagonal pair, for
each probe x_m (the bounds are centred on the model's balance point): shift the body over the planted feet until
the measured support line sits where the model puts it for x_m, lift the other pair, note the capture state at
the end of the lift, read which way the robot tips (the IMU's tipping rate) after t_thres or as soon as it has
tipped clearly, set the feet down gently, narrow [x_l, x_u] (quadcal.calibration.com_search turns the probes into
the line). A probe that tips past a threshold is caught by its own lowered feet and still tells the side; a robot
that ends up toppled stops the search. The run always ends on four feet in the standing pose.

Ground truth (MuJoCo only, in metrics): the CoM of the simulated robot (MJCF + simulation.payloads) with the
base at identity and the joints at the standing pose, base frame (quadcal.calibration.truth).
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
from quadcal.robot import Command, StartPose
from quadcal.calibration.balance import BalanceResult, WheelBalance
from quadcal.calibration.bisection import Bisection
from quadcal.calibration.com_height import PoseSample, centre_of_pressure, fit_com_height
from quadcal.calibration.com_search import LineSearch, Probe, convergence_errors, solve_planar
from quadcal.calibration.motion import JointMove
from quadcal.calibration.probe import (ProbeState, ProbeTrace, balance_offset, capture_line, drop_rate_rad_s,
                                      drop_toward_rad, support_line_base, tilt_rotation)
from quadcal.calibration.stance import DIAGONALS, StanceKinematics
from quadcal.calibration.stance_control import ALL_FEET, GRAVITY_M_S2, StanceController
from quadcal.calibration.truth import MassTruth, mass_truth
from quadcal.control.contact_force import ContactForces
from quadcal.errors import InputError, SolverFailed
from quadcal.experiments.base import RunContext, Target, check_seed, standing_start
from quadcal.experiments.scripted import ScriptedExperiment
from quadcal.model.kinematics import RobotKinematics
from quadcal.rotations import quat_wxyz_to_rpy
from quadcal.profile import MassProperties, Profile, ProfileFile
from quadcal.schema import check_fields, param

STAND_S = 1.0
WEIGH_S = 0.3
SHIFT_S = 0.35
SETTLE_S = 0.25
LIFT_S = 0.25
LIFT_HEIGHT_M = 0.04
LOWER_S = 0.3
RESETTLE_S = 0.3
CORRECT_S = 0.15
POSITION_TRIES = 3
POSITION_TOL_FRACTION = 0.3   # place the support line to within this fraction of the tolerance
SLOPE_STEP_M = 0.002
DECIDE_TILT_RAD = 0.01      # tipped this far since the lift: its direction is beyond doubt, stop waiting
RATE_RESOLUTION_RAD_S = 1e-3  # below this the tipping rate is no evidence: the tilt change decides
RATE_WINDOW_TICKS = 40        # the tipping rate is the gyro's mean over the last ticks before the read
CAUGHT_TILT_RAD = 0.10      # beyond this the probe counts as a (caught) fall
TOPPLED_RAD = 0.5           # roll or pitch this large after restoring the stance: the robot fell over
POSE_MOVE_S = 0.5
POSE_HOLD_S = 0.5           # the CoP settles onto the CoM within ~0.3 s of a move
POSE_AVERAGE_S = 0.15
GROUND_TRUTH = ("MuJoCo model (MJCF + simulation.payloads), base at identity, joints at the standing pose: "
                "whole-robot CoM in the base frame")


@dataclass(frozen=True)
class CalibrateComParams:
    bounds_mm: tuple[float, float] = param((-25.0, 25.0), "--bounds-mm", "Search range of the support-line offset "
                                           "x_m along body x, around the model's balance point; LOW < HIGH",
                                           range=(-100.0, 100.0), metavar="LOW HIGH")
    t_thres_s: float = param(0.4, "--t-thres", "Longest wait on two feet before reading the tilt",
                             range=(0.05, 3.0))
    tolerance_mm: float = param(1.0, "--tolerance-mm", "Stop when x_u − x_l ≤ this; less than the bounds' width",
                                range=(0.05, 200.0))
    tilt_deg: float = param(10.0, "--tilt-deg", "Body tilt for the CoM height; 0 skips the height",
                            range=(0.0, 15.0))
    verify: bool = param(False, "--verify", "Afterwards, balance on two diagonal feet using the CoM found")
    verify_com: str = param("estimate", "--verify-com", "Which CoM the --verify balance believes (nominal: the "
                            "uncalibrated model)", choices=("estimate", "nominal"))
    verify_s: float = param(10.0, "--verify-s", "How long --verify balances", range=(1.0, 60.0))
    sim_payload: tuple[float, float, float, float] | None = None  # --sim-payload (quadcal.cli.calibrate_com)
    seed: int = 0  # --seed is every experiment's option (quadcal.cli.common)

    def __post_init__(self) -> None:
        check_fields(self)
        lo, hi = self.bounds_mm
        if not lo < hi:
            raise InputError(f"--bounds-mm: expected LOW < HIGH, got {lo:g} {hi:g}")
        if not self.tolerance_mm < hi - lo:
            raise InputError(f"--tolerance-mm: expected less than the bounds' width {hi - lo:g} mm, "
                             f"got {self.tolerance_mm:g}")
        check_seed(self.seed)

    def validate(self, profile: Profile) -> None:
        """Checks that need the profile."""
        if self.verify and not profile.wheels:
            raise InputError(f"--verify: profile '{profile.name}' has no reaction wheels; the two-leg balance check "
                             "needs them (on two point feet the legs alone move the CoM too little), e.g. a1_rw")

    @property
    def probes_per_line(self) -> int:
        lo, hi = self.bounds_mm
        return int(np.ceil(np.log2((hi - lo) / self.tolerance_mm)))


class CalibrateCom(ScriptedExperiment):
    name = "calibrate-com"

    def __init__(self, params: CalibrateComParams):
        super().__init__()
        self.p = params
        n_probes = 2 * params.probes_per_line
        probe_s = (SHIFT_S + SETTLE_S + (POSITION_TRIES - 1) * (CORRECT_S + SETTLE_S) + LIFT_S + params.t_thres_s
                   + LOWER_S)
        verify_s = params.verify_s + 2 * SHIFT_S + SETTLE_S + LIFT_S + LOWER_S + RESETTLE_S if params.verify else 0.0
        # The procedure ends itself (done()); this limit only guards against a bug, with a wide margin.
        self.max_duration_s = 1.5 * (STAND_S + n_probes * probe_s + 5 * (POSE_MOVE_S + POSE_HOLD_S)
                                     + POSE_MOVE_S + verify_s) + 10.0
        self.searches: list[LineSearch] = []
        self.poses: list[PoseSample] = []
        self.traces: list[ProbeTrace] = []
        self.falls = 0
        self.failure: str | None = None
        self.offset_m: np.ndarray | None = None
        self.uncertainty_m: dict[str, float] = {}
        self.balance: BalanceResult | None = None

    # --- set-up ------------------------------------------------------------------------------------
    def start_pose(self, profile_file: ProfileFile) -> StartPose:
        return standing_start(profile_file, clearance_m=0.002)

    def setup(self, ctx: RunContext) -> None:
        profile = ctx.profile
        self.wall0 = time.perf_counter()
        self.kin_nominal = RobotKinematics(dataclasses.replace(profile, mass_properties=MassProperties()))
        self.stance = StanceKinematics(self.kin_nominal, profile)
        self.q_des = self.stance.q_stand_rad.copy()
        lo, hi = (b * 1e-3 for b in self.p.bounds_mm)
        self.searches = []
        for name, (support, lifted) in DIAGONALS.items():
            centre = balance_offset(self.stance, np.zeros(3), support, lifted, LIFT_HEIGHT_M)[0]
            for x_m in (centre + lo, centre + hi):  # reachable at both ends, or a clear error before moving
                self.stance.solve(self.stance.lifted(self._feet_at(x_m), lifted, LIFT_HEIGHT_M))
            self.searches.append(LineSearch(name, support, lifted,
                                            Bisection(centre + lo, centre + hi, self.p.tolerance_mm * 1e-3), centre))
        self.control = StanceController(profile, self.kin_nominal)
        self.contact_forces = ContactForces(profile, self.kin_nominal)
        self.balance_ctrl = (WheelBalance(profile, self.kin_nominal, self.stance, self.control) if self.p.verify
                             else None)

    # --- motion primitives -------------------------------------------------------------------------
    def _shift_load(self, feet: tuple[int, ...], duration_s: float, delay_s: float = 0.0) -> None:
        self.control.shift_load(self.state, feet, duration_s, delay_s)

    def _weigh(self, duration_s: float) -> Iterator[Command]:
        """Hold still and measure the weight from the joint torques; carry that weight from then on."""
        weights = []
        t_end = self.state.t_s + duration_s
        while self.state.t_s < t_end:
            weights.append(self.control.weight_sample_n(self.state))
            yield self.pd(self.q_des)
        self.control.set_weight(self.state, float(np.mean(weights)))

    def _go(self, q_to: np.ndarray, duration_s: float) -> Iterator[Command]:
        move = JointMove(self.q_des.copy(), q_to, self.state.t_s, duration_s)
        while self.state.t_s < move.t_end_s:
            q, dq = move.at(self.state.t_s)
            self.q_des = q
            yield self.pd(q, dq)
        self.q_des = q_to.copy()

    def _toppled(self) -> bool:
        roll, pitch, _ = quat_wxyz_to_rpy(self.state.imu_quat_wxyz)
        return max(abs(roll), abs(pitch)) > TOPPLED_RAD

    # --- the procedure -----------------------------------------------------------------------------
    def procedure(self, ctx: RunContext) -> Iterator[Command]:
        yield from self.hold(STAND_S - WEIGH_S)
        yield from self._weigh(WEIGH_S)
        weight = self.control.support.weight_n
        ctx.event(self.state.t_s, f"weight from the joint torques: {weight:.1f} N ({weight / GRAVITY_M_S2:.2f} kg; "
                                  f"model {self.kin_nominal.mass_kg:.2f} kg)")
        for search in self.searches:
            while not search.bisection.done:
                yield from self._probe(ctx, search)
                if self._toppled():
                    self.failure = (f"the robot fell over during probe {len(search.probes)} of line {search.name} "
                                    f"(x_m = {search.probes[-1].x_m * 1e3:+.1f} mm); search stopped")
                    ctx.event(self.state.t_s, self.failure)
                    return
        yield from self._go(self.stance.q_stand_rad, SHIFT_S)
        if self.p.tilt_deg > 0:
            yield from self._height_poses()
            yield from self._go(self.stance.q_stand_rad, POSE_MOVE_S)
        try:
            self._estimate()
        except SolverFailed as exc:
            self.failure = str(exc)
            ctx.event(self.state.t_s, self.failure)
            return
        if self.balance_ctrl is not None:
            yield from self._verify(ctx)
        yield from self.hold(RESETTLE_S)

    def _probe(self, ctx: RunContext, search: LineSearch) -> Iterator[Command]:
        """One iteration of Algorithm 1 (lines 2–17)."""
        x_m = search.bisection.midpoint_m
        feet, q_probe = yield from self._position(search, x_m)
        normal = support_line_base(feet, search.support).normal
        drop0 = drop_toward_rad(self.state.imu_quat_wxyz, normal)
        q_lift = self.stance.solve(self.stance.lifted(feet, search.lifted, LIFT_HEIGHT_M), q_probe)
        t_lift = self.state.t_s
        lift = JointMove(q_probe, q_lift, t_lift, LIFT_S)
        self._shift_load(search.support, 0.5 * LIFT_S)
        at_liftoff: ProbeState | None = None
        times_s: list[float] = []
        tilts_rad: list[float] = []
        rates: list[float] = []
        while True:
            s = self.state
            tilt = drop_toward_rad(s.imu_quat_wxyz, normal) - drop0
            times_s.append(s.t_s - t_lift)
            tilts_rad.append(tilt)
            rates.append(drop_rate_rad_s(s.imu_quat_wxyz, s.imu_gyro_rad_s, normal))
            if at_liftoff is None and (s.t_s >= lift.t_end_s or abs(tilt) >= CAUGHT_TILT_RAD):
                at_liftoff, tilt_liftoff, t_liftoff = ProbeState.of(s), tilt, s.t_s
            if at_liftoff is not None and (abs(tilt - tilt_liftoff) >= DECIDE_TILT_RAD
                                           or abs(tilt) >= CAUGHT_TILT_RAD
                                           or s.t_s >= lift.t_end_s + self.p.t_thres_s):
                break
            self.q_des, dq = lift.at(s.t_s)
            yield self.pd(self.q_des, dq)
        rate = float(np.mean(rates[-RATE_WINDOW_TICKS:]))
        tipped, waited = tilt - tilt_liftoff, self.state.t_s - t_liftoff
        tipping_positive = rate > 0 if abs(rate) > RATE_RESOLUTION_RAD_S else tipped > 0
        max_tilt = abs(tilt)
        lower = JointMove(self.q_des.copy(), q_probe, self.state.t_s, LOWER_S)
        self._shift_load(ALL_FEET, 0.5 * LOWER_S, delay_s=0.5 * LOWER_S)
        while self.state.t_s < lower.t_end_s:
            max_tilt = max(max_tilt, abs(drop_toward_rad(self.state.imu_quat_wxyz, normal) - drop0))
            self.q_des, dq = lower.at(self.state.t_s)
            yield self.pd(self.q_des, dq)
        self.q_des = q_probe
        caught = max_tilt > CAUGHT_TILT_RAD
        probe = Probe(x_m=x_m, com_positive=tipping_positive, rate_rad_s=rate, waited_s=round(waited, 6),
                      caught=caught, t_lift_s=t_lift, at_liftoff=at_liftoff)
        search.record(probe)
        self.traces.append(ProbeTrace(search.name, len(search.probes), np.array(times_s), np.array(tilts_rad)))
        if caught:
            self.falls += 1
            ctx.event(self.state.t_s, f"line {search.name} probe {len(search.probes)}: tilted {max_tilt:.2f} rad "
                                      "before the feet were down (caught); stance restored, search narrowed")
        ctx.record("/calibration/probe", t_lift, {
            "line": search.name, "iteration": len(search.probes), "x_m": x_m, "tipped_rad": tipped,
            "rate_rad_s": rate, "waited_s": waited, "com_positive": int(probe.com_positive), "caught": int(caught),
            "max_tilt_rad": max_tilt,
            "x_low_m": search.bisection.lower_m, "x_high_m": search.bisection.upper_m})

    def _position(self, search: LineSearch, x_m: float) -> Iterator[Command]:
        """Shift the body over the planted feet until the measured support line sits where the model puts it
        for the offset x_m (feet that slipped in earlier probes would otherwise shift it by millimetres);
        returns (feet targets, joint targets)."""
        target = self._line_offset(self.stance.solve(self._feet_at(x_m)), search)
        slope = (self._line_offset(self.stance.solve(self._feet_at(x_m + SLOPE_STEP_M)), search) - target) \
            / SLOPE_STEP_M
        x_cmd, duration = x_m, SHIFT_S
        for _ in range(POSITION_TRIES):
            feet = self._feet_at(x_cmd)
            q_probe = self.stance.solve(feet, self.q_des)
            yield from self._go(q_probe, duration)
            self._shift_load(ALL_FEET, 0.5 * SETTLE_S)
            yield from self.hold(SETTLE_S)
            error = self._line_offset(self.state.q_joint_rad, search, self.state.imu_quat_wxyz) - target
            if abs(error) <= POSITION_TOL_FRACTION * self.p.tolerance_mm * 1e-3:
                break
            x_cmd -= error / slope
            duration = CORRECT_S
        return feet, q_probe

    def _feet_at(self, x_m: float) -> np.ndarray:
        return self.stance.feet_for_body_pose(np.array([-x_m, 0.0, 0.0]))

    def _line_offset(self, q_joint_rad: np.ndarray, search: LineSearch,
                     quat_wxyz: np.ndarray = np.array([1.0, 0.0, 0.0, 0.0])) -> float:
        """Where the static support line lies along its normal in offset space (m)."""
        zero = np.zeros(12)
        state = ProbeState(q_joint_rad, zero, quat_wxyz, np.zeros(3))
        return -capture_line(self.kin_nominal, state, search.support).signed_distance_m(np.zeros(2))

    def _height_poses(self) -> Iterator[Command]:
        """Four-foot poses tilted by ±tilt in pitch and roll (and level), each averaged once static."""
        th = np.radians(self.p.tilt_deg)
        for roll, pitch in ((0.0, 0.0), (0.0, th), (0.0, -th), (th, 0.0), (-th, 0.0)):
            q = self.stance.solve(self.stance.feet_for_body_pose(np.zeros(3), np.array([roll, pitch, 0.0])),
                                  self.q_des)
            yield from self._go(q, POSE_MOVE_S)
            self._shift_load(ALL_FEET, 0.5 * (POSE_HOLD_S - POSE_AVERAGE_S))
            yield from self.hold(POSE_HOLD_S - POSE_AVERAGE_S)
            cops, coms, rots = [], [], []
            t_end = self.state.t_s + POSE_AVERAGE_S
            while self.state.t_s < t_end:
                s = self.state
                r_t = tilt_rotation(s.imu_quat_wxyz)
                cops.append(centre_of_pressure(self.kin_nominal.foot_positions_base(s.q_joint_rad) @ r_t.T,
                                               self.contact_forces.vertical_n(s)))
                coms.append(r_t @ self.kin_nominal.com_base(s.q_joint_rad))
                rots.append(r_t)
                yield self.pd(self.q_des)
            self.poses.append(PoseSample((roll, pitch), np.mean(cops, axis=0), np.mean(coms, axis=0)[0:2],
                                         np.mean(rots, axis=0)))

    def _estimate(self) -> None:
        """δ_xy from the two lines, δ_z from the poses, iterated once for their small coupling."""
        dz, dz_sigma = 0.0, None
        for _ in range(2):
            dxy, planar_sigma, self.lines = solve_planar(self.searches, self.kin_nominal, dz)
            if not self.poses:
                break
            shift = np.array([p.cop_m - p.com_nominal_m - p.r_tilt[0:2, 0:2] @ dxy for p in self.poses])
            lever = np.array([p.r_tilt[0:2, 2] for p in self.poses])
            fit = fit_com_height(shift, lever)
            dz, dz_sigma = fit.com_offset_z_m, fit.std_error_m
        self.offset_m = np.array([dxy[0], dxy[1], dz])
        self.uncertainty_m = {"planar": planar_sigma, "z": dz_sigma}

    def _verify(self, ctx: RunContext) -> Iterator[Command]:
        """Balance on FR–RL for verify_s with the estimated (or nominal) CoM; always back on four feet."""
        ctrl = self.balance_ctrl
        offset = self.offset_m if self.p.verify_com == "estimate" else np.zeros(3)
        support, lifted = DIAGONALS["FR-RL"]
        q_stance, q_lift = ctrl.stance_for(offset, support, lifted, LIFT_HEIGHT_M)
        yield from self._go(q_stance, SHIFT_S)
        yield from self.hold(SETTLE_S)
        ctx.event(self.state.t_s, f"verify: balancing on FR-RL with the {self.p.verify_com} CoM")
        ctrl.set_line(offset, support, q_lift)
        ctrl.reset(self.state)  # the balance acts from the start of the lift
        self._shift_load(support, 0.5 * LIFT_S)
        lift = JointMove(q_stance, q_lift, self.state.t_s, LIFT_S)
        while self.state.t_s < lift.t_end_s:
            self.q_des, dq = lift.at(self.state.t_s)
            self.control.set_target(self.q_des, dq)
            yield ctrl.compute(self.state, self.state.t_s)[0]
        self.q_des = q_lift
        ctrl.begin_hold(self.state)
        self.control.set_target(self.q_des)
        while not ctrl.finished(self.state, self.p.verify_s):
            yield ctrl.compute(self.state, self.state.t_s)[0]
        self.balance = ctrl.result(self.state)
        ctx.event(self.state.t_s, f"verify: balance held {self.balance.held_s:.2f} s"
                                  + ("" if self.balance.held else " (fell: caught on the lifted feet)"))
        self._shift_load(ALL_FEET, 0.5 * LOWER_S, delay_s=0.5 * LOWER_S)
        yield from self._go(q_stance, LOWER_S)
        yield from self.hold(RESETTLE_S)
        yield from self._go(self.stance.q_stand_rad, SHIFT_S)

    # --- results -----------------------------------------------------------------------------------
    def com_estimate_base_m(self) -> np.ndarray | None:
        """Estimated whole-robot CoM at the standing pose, base frame: c_nom(q_stand) + δ."""
        if self.offset_m is None:
            return None
        return self.kin_nominal.com_base(self.stance.q_stand_rad) + self.offset_m

    def metrics(self, ctx: RunContext) -> dict[str, Any]:
        com = self.com_estimate_base_m()
        failure = self.failure or (None if self.finished else "the procedure did not finish (run cut short)")
        out: dict[str, Any] = {
            "failure": failure,
            "com_estimate_m": None if com is None else dict(zip("xyz", com.tolist())),
            "com_offset_in_base_m": None if self.offset_m is None else dict(zip("xyz", self.offset_m.tolist())),
            "com_uncertainty_mm": {k: None if v is None else v * 1e3 for k, v in self.uncertainty_m.items()},
            "mass_estimate_kg": self.control.support.weight_n / GRAVITY_M_S2,
            "iterations": {s.name: len(s.probes) for s in self.searches},
            "probes": sum(len(s.probes) for s in self.searches),
            "falls": self.falls,
            "wall_time_s": time.perf_counter() - self.wall0,
            "balance_held_s": None if self.balance is None else self.balance.held_s,
            "balance_com": self.p.verify_com if self.p.verify else None,
            "contact_force_source": self.contact_forces.source.value,
        }
        if self.balance is not None:
            out["balance_tolerance_mm"] = self.balance.tolerance_m * 1e3
            out["balance_wheel_speed_max_rpm"] = self.balance.wheel_speed_max_rpm
        truth = self._truth(ctx)
        if truth is not None:
            out["ground_truth"] = GROUND_TRUTH
            out["com_true_m"] = dict(zip("xyz", truth.com_base_m.tolist()))
            out["mass_true_kg"] = truth.mass_kg
            if com is not None:
                err = com - truth.com_base_m
                out["com_error_mm"] = {"planar": float(np.hypot(err[0], err[1]) * 1e3),
                                       "z": float(abs(err[2]) * 1e3) if self.poses else None}
        return out

    def _truth(self, ctx: RunContext) -> MassTruth | None:
        if not isinstance(ctx.backend, Simulator):
            return None
        return mass_truth(ctx.profile, self.stance.q_stand_rad)

    def targets(self, metrics: dict[str, Any]) -> list[Target]:
        out = [Target("search completed", metrics["failure"] is None, metrics["failure"] or "both lines found")]
        err = metrics.get("com_error_mm")
        if err:
            out.append(Target("planar CoM error ≤ 1 mm", err["planar"] <= 1.0,
                              f"{err['planar']:.2f} mm vs ground truth: {GROUND_TRUTH}"))
            if err["z"] is not None:
                out.append(Target("CoM height error ≤ 5 mm", err["z"] <= 5.0, f"{err['z']:.2f} mm"))
        out.append(Target("wall time < 60 s", metrics["wall_time_s"] < 60.0, f"{metrics['wall_time_s']:.1f} s"))
        if metrics["balance_held_s"] is not None:
            held = metrics["balance_held_s"] >= self.p.verify_s - 1e-6
            out.append(Target(f"two-leg balance holds {self.p.verify_s:g} s ({metrics['balance_com']} CoM)", held,
                              f"held {metrics['balance_held_s']:.2f} s"))
        return out

    def plot(self, ctx: RunContext, out_dir: Path) -> list[Path]:
        from quadcal.calibration.plots import convergence_plot, height_plot, tilt_plot

        paths = [tilt_plot(self.traces, out_dir / "calibrate_com_tilt.png")]
        truth = self._truth(ctx)
        if self.offset_m is not None:
            nominal = self.kin_nominal.com_base(self.stance.q_stand_rad)
            delta_true = None if truth is None else truth.com_base_m - nominal
            errors = None if delta_true is None else convergence_errors(self.searches, self.kin_nominal, delta_true,
                                                                         float(self.offset_m[2]))
            paths.append(convergence_plot(self.searches, errors, self.p.tolerance_mm,
                                          out_dir / "calibrate_com_convergence.png"))
            if self.poses:
                paths.append(height_plot(self.poses, self.offset_m, out_dir / "calibrate_com_height.png"))
        if self.balance is not None:
            paths.append(self.balance.plot(out_dir / "calibrate_com_balance.png"))
        return paths
