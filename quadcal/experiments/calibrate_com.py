"""CoM calibration: the bisection search of thesis §4.2 (Algorithms 1 and 2), the CoM height by tilting
(§4.5, future work) and, with --verify, a balance on two diagonal feet that relies on the estimate (§4.4.2).

The procedure is one script of robot motions driven tick by tick (a generator: each `yield` is one control tick)
that uses only SensorState: joint encoders for the stance, joint torques for the weight, the IMU for tilt, the
feet's vertical contact forces (the calibrated foot sensors, else the joint torques with the ground pushing at the
contact points, CalibrateCom._vertical_n) for the centre of pressure. The joint position
controller feeds the measured weight forward (quadcal.calibration.stance_control). For each diagonal pair, for
each probe x_m (the bounds are centred on the model's balance point): shift the body over the planted feet until
the measured support line sits where the model puts it for x_m, lift the other pair, note the capture state at
the end of the lift, read which way the robot tips after t_thres or as soon as it has tipped clearly, set the
feet down gently, narrow [x_l, x_u] (quadcal.calibration.com_search turns the probes into the line). A probe that
tips past a threshold is caught by its own lowered feet and still tells the side; a robot that ends up toppled
stops the search. The run always ends on four feet in the standing pose.

Noise (a real IMU and encoders): the still end of each four-foot settle measures the gyro's bias and noise
(quadcal.calibration.probe.GyroAtRest) and the IMU's tilt error against the feet on the level floor
(quadcal.calibration.leveling), both taken out of what follows; the capture state is averaged over the lift's
last ticks; the side is the bias-corrected tilt over the wait's last RATE_WINDOW_TICKS against its σ, and an
ambiguous probe is tried again (com_search.Verdict, try_again). Intervals (95 %): planar the box the two lines'
brackets allow, height the tilt fit's t-interval ⊕ half the difference of the two approach directions (_estimate).

Ground truth (MuJoCo only, in metrics): the CoM of the simulated robot (MJCF + simulation.payloads) with the
base at identity and the joints at the standing pose, base frame (quadcal.calibration.truth).
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque
from collections.abc import Generator, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from quadcal.backends.base import Simulator
from quadcal.robot import LEG_NAMES, Command, SensorState, StartPose
from quadcal.calibration.balance import BalanceResult, WheelBalance
from quadcal.calibration.bisection import Bisection
from quadcal.calibration.com_height import HeightFit, PoseSample, centre_of_pressure, fit_com_height
from quadcal.calibration.com_search import (LineSearch, Probe, Verdict, convergence_errors, planar_box,
                                           solve_planar, try_again)
from quadcal.calibration.leveling import TiltCorrection, feet_tilt_rotation
from quadcal.calibration.motion import JointMove
from quadcal.calibration.plan import Plan, PlanStep
from quadcal.calibration.probe import (GyroAtRest, ProbeState, ProbeTrace, balance_offset, capture_line,
                                      drop_rate_rad_s, drop_toward_rad, support_line_base,
                                      tilt_rotation)
from quadcal.calibration.stance import DIAGONALS, StanceKinematics
from quadcal.calibration.stance_control import ALL_FEET, GRAVITY_M_S2, StanceController
from quadcal.calibration.truth import MassTruth, mass_truth
from quadcal.calibration.stance_wrench import StanceWrench
from quadcal.control.contact_force import ContactForces, ContactForceSource
from quadcal.errors import InputError, SolverFailed
from quadcal.experiments.base import RecomputedMetrics, RunContext, Target, check_seed, logged_truth, standing_start
from quadcal.experiments.calibration_traces import (POSE_TOPIC, PROBE_TOPIC, PROGRESS_TOPIC, PoseTraceRows,
                                                   ProbeTraceRows, ProgressTraceRows)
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
RATE_WINDOW_TICKS = 100       # the side and the tipping rate from the gyro over the last ticks before the read
CAPTURE_TICKS = 20            # the capture state is the mean of the lift's last ticks (noisy joint velocities)
STILL_FRACTION = 0.5          # the gyro's bias and noise from the last half of the settle on four feet
MAX_REPEATS = 1               # an ambiguous probe is tried again at most this often
CAUGHT_TILT_RAD = 0.10      # beyond this the probe counts as a (caught) fall
TOPPLED_RAD = 0.5           # roll or pitch this large after restoring the stance: the robot fell over
POSE_MOVE_S = 0.5
# After a tilting move the feet's pads hold a rolling moment that puts the centre of pressure up to ~4 mm off the
# CoM; it relaxes with a time constant of ~0.55 s (realistic robot, the truth's forces and CoM), so the pose is
# averaged over the second second of its hold, where what is left is ≲ 0.3 mm (≲ 2 mm of height at 10°).
POSE_HOLD_S = 2.0
POSE_AVERAGE_S = 1.0
POSE_LEVEL_S = 0.1          # the IMU's tilt error against the feet, before the level pose is averaged
OVERSHOOT = 1.25           # the second visit of a tilted pose comes back from this multiple of the tilt
HEIGHT_TILTS = ((0.0, 1.0), (0.0, -1.0), (1.0, 0.0), (-1.0, 0.0))  # (roll, pitch) of the tilted poses, × tilt
GROUND_TRUTH = ("MuJoCo model (MJCF + simulation.payloads), base at identity, joints at the standing pose: "
                "whole-robot CoM in the base frame")


@dataclass(frozen=True)
class _Try:
    """One lift at a probe's x_m: the bias-corrected tilt since the end of the lift and its σ, the tipping rate
    at the read, the capture state, and the trace."""

    tilt_rad: float
    sigma_rad: float
    rate_rad_s: float
    waited_s: float
    caught: bool
    max_tilt_rad: float
    t_lift_s: float
    at_liftoff: ProbeState
    times_s: np.ndarray
    tilts_rad: np.ndarray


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
        probe_s = (1 + MAX_REPEATS) * (SHIFT_S + SETTLE_S + (POSITION_TRIES - 1) * (CORRECT_S + SETTLE_S) + LIFT_S
                                       + params.t_thres_s + LOWER_S)
        verify_s = params.verify_s + 2 * SHIFT_S + SETTLE_S + LIFT_S + LOWER_S + RESETTLE_S if params.verify else 0.0
        # The procedure ends itself (done()); this limit only guards against a bug, with a wide margin.
        self.max_duration_s = 1.5 * (STAND_S + n_probes * probe_s + 9 * (POSE_MOVE_S + POSE_HOLD_S)
                                     + POSE_MOVE_S + verify_s) + 10.0
        self.searches: list[LineSearch] = []
        self.poses: list[PoseSample] = []
        self.traces: list[ProbeTrace] = []
        self.falls = 0
        self.failure: str | None = None
        self.offset_m: np.ndarray | None = None
        self.uncertainty_m: dict[str, float | None] = {}
        self.offset_interval95_m: dict[str, tuple[float, float] | None] = {}
        self.balance: BalanceResult | None = None
        self.toppled = False  # the robot fell over: the search stopped
        self.estimated = False  # the estimate was made (or failed)
        self.probe_rows = ProbeTraceRows.allocate(2 * params.probes_per_line, ProbeTraceRows.SHAPES)
        self.pose_rows = PoseTraceRows.allocate(2 * 9, PoseTraceRows.SHAPES)
        self.progress_rows = ProgressTraceRows.allocate(2 * params.probes_per_line + 4, ProgressTraceRows.SHAPES)

    # --- set-up ------------------------------------------------------------------------------------
    def start_pose(self, profile_file: ProfileFile) -> StartPose:
        return standing_start(profile_file, clearance_m=0.002)

    def setup(self, ctx: RunContext) -> None:
        self.build(ctx.profile)

    def build(self, profile: Profile) -> None:
        """What the procedure and the metrics need of the profile (a recomputation from a log builds it too)."""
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
        th = np.radians(self.p.tilt_deg)
        for rpy in ((0.0, th, 0.0), (0.0, -th, 0.0), (th, 0.0, 0.0), (-th, 0.0, 0.0)):  # reachable, or an error now
            self.stance.solve(self.stance.feet_for_body_pose(np.zeros(3), OVERSHOOT * np.array(rpy)))
        self.dt_s = profile.control.control_dt_s
        self.leveling = TiltCorrection(np.array([1.0, 0.0, 0.0, 0.0]), 0.0)  # until measured
        self.control = StanceController(profile, self.kin_nominal)
        self.contact_forces = ContactForces(profile, self.kin_nominal)
        self.wrench = StanceWrench(self.kin_nominal)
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

    def _still(self, duration_s: float) -> Generator[Command, None, GyroAtRest]:
        """Hold still on four feet for duration_s: the gyro's bias and noise (GyroAtRest), and the IMU's tilt error
        against the feet on the level floor (quadcal.calibration.leveling), which `_level` takes out from then on
        (the onboard filter's error settles over seconds, so each still window measures it again)."""
        gyro, quats, feet = [], [], []
        t_end = self.state.t_s + duration_s
        while self.state.t_s < t_end:
            gyro.append(self.state.imu_gyro_rad_s.copy())
            quats.append(self.state.imu_quat_wxyz.copy())
            feet.append(self.kin_nominal.foot_positions_base(self.state.q_joint_rad))
            yield self.pd(self.q_des)
        self.leveling = TiltCorrection.of(np.mean(quats, axis=0), np.mean(feet, axis=0))
        return GyroAtRest.of(np.array(gyro))

    def _level(self, state: SensorState) -> np.ndarray:
        """The IMU's quaternion with the tilt error of the last still window taken out."""
        return self.leveling.apply(state.imu_quat_wxyz)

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
        self._progress(ctx)
        weight = self.control.support.weight_n
        ctx.event(self.state.t_s, f"weight from the joint torques: {weight:.1f} N ({weight / GRAVITY_M_S2:.2f} kg; "
                                  f"model {self.kin_nominal.mass_kg:.2f} kg)")
        for search in self.searches:
            while not search.bisection.done:
                yield from self._probe(ctx, search)
                self.toppled = self._toppled()
                self._progress(ctx)
                if self.toppled:
                    self.failure = self._fell_over(search)
                    ctx.event(self.state.t_s, self.failure)
                    return
        yield from self._go(self.stance.q_stand_rad, SHIFT_S)
        if self.p.tilt_deg > 0:
            yield from self._height_poses(ctx)
            for pose in self.poses:
                self.pose_rows.add(pose)
                ctx.record_trace(POSE_TOPIC, self.state.t_s, self.pose_rows)
            yield from self._go(self.stance.q_stand_rad, POSE_MOVE_S)
        self.estimated = True
        self._progress(ctx)
        if self._estimate_or_failure() is not None:
            ctx.event(self.state.t_s, str(self.failure))
            return
        if self.balance_ctrl is not None and self.offset_m is not None:
            yield from self._verify(ctx, self.balance_ctrl, self.offset_m)
        yield from self.hold(RESETTLE_S)

    def finish(self, ctx: RunContext) -> None:
        self._progress(ctx)

    def _progress(self, ctx: RunContext) -> None:
        """Log the script's state so far (weight, tilt correction, toppled, estimated, finished)."""
        self.progress_rows.add(self.state.t_s, self.control.support.weight_n, self.leveling, self.toppled,
                               self.estimated, self.finished)
        ctx.record_trace(PROGRESS_TOPIC, self.state.t_s, self.progress_rows)

    @staticmethod
    def _fell_over(search: LineSearch) -> str:
        return (f"the robot fell over during probe {len(search.probes)} of line {search.name} "
                f"(x_m = {search.probes[-1].x_m * 1e3:+.1f} mm); search stopped")

    def _estimate_or_failure(self) -> str | None:
        """`_estimate`; a solver failure becomes the run's failure, which is returned."""
        try:
            self._estimate()
        except SolverFailed as exc:
            self.failure = str(exc)
        return self.failure

    def _probe(self, ctx: RunContext, search: LineSearch) -> Iterator[Command]:
        """One iteration of Algorithm 1 (lines 2–17) with the repeat rule (quadcal.calibration.com_search.Verdict):
        a try whose tilt is not decisive is tried again at the same x_m, at most MAX_REPEATS times; the side is
        then the sign of all tries' tilts together. A caught probe decides at once."""
        x_m = search.bisection.midpoint_m
        tries: list[_Try] = []
        while True:
            tries.append((yield from self._try(search, x_m)))
            evidence = [(t.tilt_rad, t.sigma_rad) for t in tries]
            if tries[-1].caught or not try_again(evidence, MAX_REPEATS):
                break
            v = Verdict.of(evidence)
            ctx.event(self.state.t_s, f"line {search.name} probe {len(search.probes) + 1}: tilt "
                                      f"{v.tilt_rad * 1e3:+.2f} ± {v.sigma_rad * 1e3:.2f} mrad (1 σ) is ambiguous; "
                                      "trying x_m again")
        last, verdict = tries[-1], Verdict.of(evidence)
        tilt, sigma = verdict.tilt_rad, verdict.sigma_rad
        probe = Probe(x_m=x_m, com_positive=verdict.com_positive, rate_rad_s=last.rate_rad_s,
                      waited_s=round(last.waited_s, 6), caught=last.caught, t_lift_s=last.t_lift_s,
                      at_liftoff=last.at_liftoff, tilt_rad=tilt, tilt_sigma_rad=sigma, tries=len(tries),
                      ambiguous=not verdict.decisive and not last.caught)
        search.record(probe)
        self.probe_rows.add(self.searches.index(search), probe)
        ctx.record_trace(PROBE_TOPIC, self.state.t_s, self.probe_rows)
        self.traces.append(ProbeTrace(search.name, len(search.probes), last.times_s, last.tilts_rad))
        ctx.event(self.state.t_s, f"line {search.name} probe {len(search.probes)}/{self.p.probes_per_line} at x_m "
                                  f"{x_m * 1e3:+.1f} mm: CoM on the {'+' if probe.com_positive else '−'} side "
                                  f"(tilt {tilt * 1e3:+.2f} ± {sigma * 1e3:.2f} mrad, {len(tries)} tr"
                                  f"{'y' if len(tries) == 1 else 'ies'})")
        if last.caught:
            self.falls += 1
            ctx.event(self.state.t_s, f"line {search.name} probe {len(search.probes)}: tilted {last.max_tilt_rad:.2f} "
                                      "rad before the feet were down (caught); stance restored, search narrowed")
        ctx.record("/calibration/probe", last.t_lift_s, {
            "line": search.name, "iteration": len(search.probes), "x_m": x_m, "tipped_rad": tilt,
            "tilt_sigma_rad": sigma, "tries": len(tries), "ambiguous": int(probe.ambiguous),
            "rate_rad_s": last.rate_rad_s, "waited_s": last.waited_s, "com_positive": int(probe.com_positive),
            "caught": int(last.caught), "max_tilt_rad": last.max_tilt_rad,
            "x_low_m": search.bisection.lower_m, "x_high_m": search.bisection.upper_m})

    def _try(self, search: LineSearch, x_m: float) -> Generator[Command, None, _Try]:
        """Place the line at x_m, lift the other pair, wait for the tipping, set the feet down: a _Try.

        The tilt is the bias-corrected gyro's rate toward the line normal, integrated (the IMU's quaternion
        integrates the same gyro with its bias in it); the capture state is the mean of the last CAPTURE_TICKS
        of the lift."""
        feet, q_probe, still = yield from self._position(search, x_m)
        normal = support_line_base(feet, search.support).normal
        drop0 = drop_toward_rad(self.state.imu_quat_wxyz, normal)
        q_lift = self.stance.solve(self.stance.lifted(feet, search.lifted, LIFT_HEIGHT_M), q_probe)
        t_lift = self.state.t_s
        lift = JointMove(q_probe, q_lift, t_lift, LIFT_S)
        self._shift_load(search.support, 0.5 * LIFT_S)
        recent: deque[ProbeState] = deque(maxlen=CAPTURE_TICKS)
        at_liftoff: ProbeState | None = None
        times_s: list[float] = []
        tilts_rad: list[float] = []
        tilt, t_prev, tilt_liftoff, t_liftoff = 0.0, self.state.t_s, 0.0, 0.0
        while True:
            s = self.state
            rate = drop_rate_rad_s(s.imu_quat_wxyz, s.imu_gyro_rad_s - still.bias_rad_s, normal)
            tilt += rate * (s.t_s - t_prev)
            t_prev = s.t_s
            times_s.append(s.t_s - t_lift)
            tilts_rad.append(tilt)
            dropped = abs(drop_toward_rad(s.imu_quat_wxyz, normal) - drop0)
            if at_liftoff is None:
                recent.append(ProbeState(s.q_joint_rad.copy(), s.dq_joint_rad_s.copy(), self._level(s),
                                         s.imu_gyro_rad_s.copy()))
                if s.t_s >= lift.t_end_s or dropped >= CAUGHT_TILT_RAD:
                    at_liftoff = ProbeState.mean_of(list(recent), still.bias_rad_s)
                    tilt_liftoff, t_liftoff = tilt, s.t_s
            if at_liftoff is not None and (abs(tilt - tilt_liftoff) >= DECIDE_TILT_RAD or dropped >= CAUGHT_TILT_RAD
                                           or s.t_s >= lift.t_end_s + self.p.t_thres_s):
                break
            self.q_des, dq = lift.at(s.t_s)
            yield self.pd(self.q_des, dq)
        waited = self.state.t_s - t_liftoff
        max_tilt = abs(drop_toward_rad(self.state.imu_quat_wxyz, normal) - drop0)
        lower = JointMove(self.q_des.copy(), q_probe, self.state.t_s, LOWER_S)
        self._shift_load(ALL_FEET, 0.5 * LOWER_S, delay_s=0.5 * LOWER_S)
        while self.state.t_s < lower.t_end_s:
            max_tilt = max(max_tilt, abs(drop_toward_rad(self.state.imu_quat_wxyz, normal) - drop0))
            self.q_des, dq = lower.at(self.state.t_s)
            yield self.pd(self.q_des, dq)
        self.q_des = q_probe
        # The evidence is the tilt over the wait's last ticks, where the divergent mode dominates: just after the
        # lift the body still rocks from the jolt, and early tilts can point the other way.
        n = min(RATE_WINDOW_TICKS, len(tilts_rad) - 1, max(1, int(round(waited / self.dt_s))))
        evidence = tilts_rad[-1] - tilts_rad[-1 - n]
        window_s = times_s[-1] - times_s[-1 - n]
        return _Try(tilt_rad=evidence, sigma_rad=still.tilt_sigma_rad(window_s, self.dt_s),
                    rate_rad_s=evidence / window_s, waited_s=waited,
                    caught=max_tilt > CAUGHT_TILT_RAD, max_tilt_rad=max_tilt, t_lift_s=t_lift, at_liftoff=at_liftoff,
                    times_s=np.array(times_s), tilts_rad=np.array(tilts_rad))

    def _position(self, search: LineSearch,
                  x_m: float) -> Generator[Command, None, tuple[np.ndarray, np.ndarray, GyroAtRest]]:
        """Shift the body over the planted feet until the measured support line sits where the model puts it
        for the offset x_m (feet that slipped in earlier probes would otherwise shift it by millimetres);
        returns (feet targets, joint targets, the gyro at rest at the end)."""
        target = self._line_offset(self.stance.solve(self._feet_at(x_m)), search)
        slope = (self._line_offset(self.stance.solve(self._feet_at(x_m + SLOPE_STEP_M)), search) - target) \
            / SLOPE_STEP_M
        x_cmd, duration = x_m, SHIFT_S
        for _ in range(POSITION_TRIES):
            feet = self._feet_at(x_cmd)
            q_probe = self.stance.solve(feet, self.q_des)
            yield from self._go(q_probe, duration)
            self._shift_load(ALL_FEET, 0.5 * SETTLE_S)
            yield from self.hold((1.0 - STILL_FRACTION) * SETTLE_S)
            still = yield from self._still(STILL_FRACTION * SETTLE_S)
            error = self._line_offset(self.state.q_joint_rad, search, self._level(self.state)) - target
            if abs(error) <= POSITION_TOL_FRACTION * self.p.tolerance_mm * 1e-3:
                break
            x_cmd -= error / slope
            duration = CORRECT_S
        return feet, q_probe, still

    def _feet_at(self, x_m: float) -> np.ndarray:
        return self.stance.feet_for_body_pose(np.array([-x_m, 0.0, 0.0]))

    def _line_offset(self, q_joint_rad: np.ndarray, search: LineSearch,
                     quat_wxyz: np.ndarray = np.array([1.0, 0.0, 0.0, 0.0])) -> float:
        """Where the static support line lies along its normal in offset space (m)."""
        zero = np.zeros(12)
        state = ProbeState(q_joint_rad, zero, quat_wxyz, np.zeros(3))
        return -capture_line(self.kin_nominal, state, search.support).signed_distance_m(np.zeros(2))

    def _height_poses(self, ctx: RunContext) -> Iterator[Command]:
        """Four-foot poses tilted by ±tilt in pitch and roll (and level), each averaged once static. Each tilted
        pose is taken twice: moving away from level, and back from OVERSHOOT times the tilt. The feet's pads hold
        a moment that opposes the last motion (rolling friction), which shifts the centre of pressure like a CoM
        height would (it changes sign with the tilt); arriving from both sides cancels it in the fit."""
        th = np.radians(self.p.tilt_deg)
        yield from self._pose_sample(ctx, 0.0, 0.0)
        for roll, pitch in ((th * r, th * p) for r, p in HEIGHT_TILTS):
            yield from self._pose_sample(ctx, roll, pitch)
            yield from self._go(self._tilted(OVERSHOOT * roll, OVERSHOOT * pitch), 0.5 * POSE_MOVE_S)
            yield from self._pose_sample(ctx, roll, pitch, 0.5 * POSE_MOVE_S, from_beyond=True)

    def _tilted(self, roll: float, pitch: float) -> np.ndarray:
        return self.stance.solve(self.stance.feet_for_body_pose(np.zeros(3), np.array([roll, pitch, 0.0])),
                                 self.q_des)

    def _pose_sample(self, ctx: RunContext, roll: float, pitch: float, move_s: float = POSE_MOVE_S,
                     from_beyond: bool = False) -> Iterator[Command]:
        """Move to the pose, settle (POSE_HOLD_S), and keep its means as two PoseSamples, one per tilt reference:
        the feet's plane on the level floor (quadcal.calibration.leveling.feet_tilt_rotation) and the IMU, leveled
        at the level pose. Each has an error the other lacks: the IMU's onboard filter moves by a mrad or two from
        pose to pose (the gyro's bias over the filter's gain, projected anew at each tilt; up to ±2 mm of height),
        and the pads' uneven sinking tilts the feet's plane (+0.75 mm of height on every seed measured; both on
        the realistic robot, against the true attitude). `_estimate` uses both."""
        yield from self._go(self._tilted(roll, pitch), move_s)
        self._shift_load(ALL_FEET, 0.5 * (POSE_HOLD_S - POSE_AVERAGE_S))
        if roll == pitch == 0.0:  # level: the IMU's tilt error against the feet, for this pose and those after it
            yield from self.hold(POSE_HOLD_S - POSE_AVERAGE_S - POSE_LEVEL_S)
            yield from self._still(POSE_LEVEL_S)
        else:
            yield from self.hold(POSE_HOLD_S - POSE_AVERAGE_S)
        samples: dict[bool, tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]] = {
            imu: ([], [], []) for imu in (False, True)}
        t_end = self.state.t_s + POSE_AVERAGE_S
        while self.state.t_s < t_end:
            s = self.state
            feet, forces, com = (self.kin_nominal.foot_positions_base(s.q_joint_rad), self._vertical_n(s),
                                 self.kin_nominal.com_base(s.q_joint_rad))
            for imu, r_t in ((False, feet_tilt_rotation(feet)), (True, tilt_rotation(self._level(s)))):
                cops, coms, rots = samples[imu]
                cops.append(centre_of_pressure(feet @ r_t.T, forces))
                coms.append(r_t @ com)
                rots.append(r_t)
            yield self.pd(self.q_des)
        for imu, (cops, coms, rots) in samples.items():
            self.poses.append(PoseSample((roll, pitch), np.mean(cops, axis=0), np.mean(coms, axis=0)[0:2],
                                         np.mean(rots, axis=0), from_beyond, imu))
        count = sum(not p.imu_tilt for p in self.poses)
        ctx.event(self.state.t_s, _pose_label(count, height_pose_count(self.p), roll, pitch, from_beyond))

    def _vertical_n(self, state: SensorState) -> np.ndarray:
        """The feet's vertical forces for a still pose's centre of pressure: the calibrated foot sensors, or else the
        joint torques at rest with the ground pushing at the contact points (StanceWrench). The general joint-torque
        estimate (quadcal.control.contact_force) takes the foot centres instead, which turns the feet's sideways
        forces into vertical ones that change with the tilt: about 2 mm of CoM height on the ideal robot."""
        if self.contact_forces.source is ContactForceSource.CALIBRATION:
            return self.contact_forces.vertical_n(state)
        return self.wrench.vertical_forces_at_rest_n(state)

    def _estimate(self) -> None:
        """δ_xy from the two lines, δ_z from the poses (`_height`), iterated once for their small coupling. 95 %
        intervals: x and y the box of the offsets the two lines' brackets allow (each probe's side is wrong with
        p < 0.0014 under the probe noise model, quadcal.calibration.probe.GyroAtRest), z `_height`'s."""
        dz, dz_sigma, dz_half95 = 0.0, None, None
        for _ in range(2):
            dxy, planar_sigma, self.lines = solve_planar(self.searches, self.kin_nominal, dz)
            if not self.poses:
                break
            dz, dz_sigma, dz_half95 = self._height(dxy)
        self.offset_m = np.array([dxy[0], dxy[1], dz])
        self.uncertainty_m = {"planar": planar_sigma, "z": dz_sigma}
        lo, hi = planar_box(self.lines[0], self.lines[1])
        self.offset_interval95_m = {"x": (float(lo[0]), float(hi[0])), "y": (float(lo[1]), float(hi[1])),
                                    "z": None if dz_half95 is None else (dz - dz_half95, dz + dz_half95)}

    def _height(self, dxy: np.ndarray) -> tuple[float, float, float]:
        """(δ_z, its standard error, the 95 % half-width): the mean of the fits with each tilt reference (feet,
        IMU). The half-width adds in quadrature to the fits' t₀.₉₇₅(2K − 3) standard errors over K poses (the two
        share the forces, so their mean's error is taken as their errors' mean) the run's own measures of what the
        residuals cannot show: half the difference of the two references' heights, and half the difference between
        the heights of the poses reached moving away from level and of those reached moving back (what the pads'
        hysteresis adds)."""
        heights, sigmas, errors, approach = [], [], [], []
        for imu in (False, True):
            poses = [p for p in self.poses if p.imu_tilt == imu]
            fit = self._height_fit(poses, dxy)
            level = [p for p in poses if p.rpy_rad == (0.0, 0.0)]
            away = self._height_fit(level + [p for p in poses if p.rpy_rad != (0.0, 0.0) and not p.from_beyond], dxy)
            back = self._height_fit(level + [p for p in poses if p.from_beyond], dxy)
            heights.append(fit.com_offset_z_m)
            sigmas.append(fit.std_error_m)
            errors.append(stats.t.ppf(0.975, 2 * len(poses) - 3) * fit.std_error_m)
            approach.append(away.com_offset_z_m - back.com_offset_z_m)
        half = float(np.sqrt(np.mean(errors) ** 2 + (0.5 * (heights[0] - heights[1])) ** 2
                             + (0.5 * np.mean(approach)) ** 2))
        return float(np.mean(heights)), float(np.mean(sigmas)), half

    @staticmethod
    def _height_fit(poses: list[PoseSample], dxy: np.ndarray) -> HeightFit:
        shift = np.array([p.cop_m - p.com_nominal_m - p.r_tilt[0:2, 0:2] @ dxy for p in poses])
        return fit_com_height(shift, np.array([p.r_tilt[0:2, 2] for p in poses]))

    def _verify(self, ctx: RunContext, ctrl: WheelBalance, offset_estimate_m: np.ndarray) -> Iterator[Command]:
        """Balance on FR–RL for verify_s with the estimated (or nominal) CoM; always back on four feet."""
        offset = offset_estimate_m if self.p.verify_com == "estimate" else np.zeros(3)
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
        return self.trace_metrics(ctx.profile, isinstance(ctx.backend, Simulator))

    @classmethod
    def metrics_from_log(cls, log_path: Path, params: CalibrateComParams, profile: Profile) -> RecomputedMetrics:
        """The procedure's state rebuilt from the log's trace topics (the searches replayed probe by probe, the
        poses, the progress), then its metrics; the wall time and the --verify balance are not in the traces."""
        exp = cls(params)
        exp.build(profile)
        lines = []
        for line, probe in ProbeTraceRows.from_log(log_path, PROBE_TOPIC, ProbeTraceRows.SHAPES).probes():
            exp.searches[line].record(probe)
            exp.falls += probe.caught
            lines.append(line)
        exp.poses = PoseTraceRows.from_log(log_path, POSE_TOPIC, PoseTraceRows.SHAPES).poses()
        progress = ProgressTraceRows.from_log(log_path, PROGRESS_TOPIC, ProgressTraceRows.SHAPES)
        if progress.n:
            exp.control.support.weight_n = float(progress.weight_n[-1])
            exp.leveling = progress.leveling()
            exp.finished, exp.toppled, exp.estimated = (bool(progress.finished[-1]), bool(progress.toppled[-1]),
                                                        bool(progress.estimated[-1]))
            if exp.toppled:
                exp.failure = exp._fell_over(exp.searches[lines[-1]])
            elif exp.estimated:
                exp._estimate_or_failure()
        balance = "the --verify balance's result, not in the traces"
        return RecomputedMetrics.without(exp.trace_metrics(profile, logged_truth(log_path)), {
            "wall_time_s": "a fact of the machine, not of the traces", "balance_held_s": balance,
            "balance_tolerance_mm": balance, "balance_wheel_speed_max_rpm": balance})

    def trace_metrics(self, profile: Profile, simulated: bool) -> dict[str, Any]:
        """The metrics from the searches, poses and progress (what the traces hold), the profile, and whether the
        run was simulated (ground truth)."""
        com = self.com_estimate_base_m()
        failure = self.failure or (None if self.finished else "the procedure did not finish (run cut short)")
        out: dict[str, Any] = {
            "failure": failure,
            "com_estimate_m": None if com is None else dict(zip("xyz", com.tolist())),
            "com_offset_in_base_m": None if self.offset_m is None else dict(zip("xyz", self.offset_m.tolist())),
            "com_uncertainty_mm": {k: None if v is None else v * 1e3 for k, v in self.uncertainty_m.items()},
            "com_interval95_m": None if com is None else self._com_interval95(),
            "ambiguous_probes": sum(p.ambiguous for s in self.searches for p in s.probes),
            "repeated_tries": sum(p.tries - 1 for s in self.searches for p in s.probes),
            "mass_estimate_kg": self.control.support.weight_n / GRAVITY_M_S2,
            "iterations": {s.name: len(s.probes) for s in self.searches},
            "probes": sum(len(s.probes) for s in self.searches),
            "falls": self.falls,
            "wall_time_s": time.perf_counter() - self.wall0,
            "balance_held_s": None if self.balance is None else self.balance.held_s,
            "balance_com": self.p.verify_com if self.p.verify else None,
            "contact_force_source": self.contact_forces.source.value,
            "imu_tilt_error_mrad": self.leveling.angle_rad * 1e3,
        }
        if self.balance is not None:
            out["balance_tolerance_mm"] = self.balance.tolerance_m * 1e3
            out["balance_wheel_speed_max_rpm"] = self.balance.wheel_speed_max_rpm
        truth = self._truth(profile, simulated)
        if truth is not None:
            out["ground_truth"] = GROUND_TRUTH
            out["com_true_m"] = dict(zip("xyz", truth.com_base_m.tolist()))
            out["mass_true_kg"] = truth.mass_kg
            if com is not None:
                out["com_true_in_interval"] = {a: None if iv is None else bool(iv[0] <= out["com_true_m"][a] <= iv[1])
                                               for a, iv in out["com_interval95_m"].items()}
                err = com - truth.com_base_m
                out["com_error_mm"] = {"planar": float(np.hypot(err[0], err[1]) * 1e3),
                                       "z": float(abs(err[2]) * 1e3) if self.poses else None}
        return out

    def _com_interval95(self) -> dict[str, list[float] | None]:
        """The 95 % intervals of the CoM at the standing pose (base frame): c_nom(q_stand) + δ's intervals."""
        nominal = dict(zip("xyz", self.kin_nominal.com_base(self.stance.q_stand_rad).tolist()))
        return {a: None if iv is None else [nominal[a] + iv[0], nominal[a] + iv[1]]
                for a, iv in self.offset_interval95_m.items()}

    def _truth(self, profile: Profile, simulated: bool) -> MassTruth | None:
        return mass_truth(profile, self.stance.q_stand_rad) if simulated else None

    def targets(self, metrics: dict[str, Any]) -> list[Target]:
        out = [Target("search completed", metrics["failure"] is None, metrics["failure"] or "both lines found")]
        err = metrics.get("com_error_mm")
        if err:
            out.append(Target("planar CoM error ≤ 1 mm", err["planar"] <= 1.0,
                              f"{err['planar']:.2f} mm vs ground truth: {GROUND_TRUTH}"))
            if err["z"] is not None:
                out.append(Target("CoM height error ≤ 5 mm", err["z"] <= 5.0, f"{err['z']:.2f} mm"))
        for axis, inside in (metrics.get("com_true_in_interval") or {}).items():
            if inside is not None:
                iv = metrics["com_interval95_m"][axis]
                out.append(Target(f"true CoM {axis} inside the 95 % interval", inside,
                                  f"{metrics['com_true_m'][axis] * 1e3:+.2f} mm in [{iv[0] * 1e3:+.2f}, "
                                  f"{iv[1] * 1e3:+.2f}] mm"))
        out.append(Target("wall time < 60 s", metrics["wall_time_s"] < 60.0, f"{metrics['wall_time_s']:.1f} s"))
        if metrics["balance_held_s"] is not None:
            held = metrics["balance_held_s"] >= self.p.verify_s - 1e-6
            out.append(Target(f"two-leg balance holds {self.p.verify_s:g} s ({metrics['balance_com']} CoM)", held,
                              f"held {metrics['balance_held_s']:.2f} s"))
        return out

    def plot(self, ctx: RunContext, out_dir: Path) -> list[Path]:
        from quadcal.calibration.plots import convergence_plot, height_plot, tilt_plot

        paths = [tilt_plot(self.traces, out_dir / "calibrate_com_tilt.png")]
        truth = self._truth(ctx.profile, isinstance(ctx.backend, Simulator))
        if self.offset_m is not None:
            nominal = self.kin_nominal.com_base(self.stance.q_stand_rad)
            delta_true = None if truth is None else truth.com_base_m - nominal
            errors = None if delta_true is None else convergence_errors(self.searches, self.kin_nominal, delta_true,
                                                                         float(self.offset_m[2]))
            paths.append(convergence_plot(self.searches, errors, self.p.tolerance_mm,
                                          out_dir / "calibrate_com_convergence.png"))
            if self.poses:
                paths.append(height_plot([p for p in self.poses if not p.imu_tilt], self.offset_m,
                                         out_dir / "calibrate_com_height.png"))
        if self.balance is not None:
            paths.append(self.balance.plot(out_dir / "calibrate_com_balance.png"))
        return paths


def _pose_label(k: int, count: int, roll_rad: float, pitch_rad: float, from_beyond: bool) -> str:
    """How the run's /events and the plan name height pose k of count."""
    return (f"height pose {k}/{count}: roll {np.degrees(roll_rad):+.1f}°, pitch {np.degrees(pitch_rad):+.1f}°"
            + (" (from beyond)" if from_beyond else ""))


def height_pose_count(params: CalibrateComParams) -> int:
    """The level pose and each tilted one twice (CalibrateCom._height_poses); none without a tilt."""
    return 1 + 2 * len(HEIGHT_TILTS) if params.tilt_deg > 0 else 0


def plan(params: CalibrateComParams, profile: Profile) -> Plan:
    """The run's steps from the same constants as CalibrateCom.procedure (quadcal.calibration.plan): each line's
    probe count is exact (the bisection halves the bracket whichever way the robot tips); where a probe goes and
    how long its wait lasts depend on the robot, so a probe's duration is its longest wait and no repeat, its
    max_s every correction and repeat."""
    params.validate(profile)
    lo, hi = params.bounds_mm
    n = params.probes_per_line
    position_s = SHIFT_S + SETTLE_S
    try_s = position_s + LIFT_S + params.t_thres_s + LOWER_S
    try_max_s = try_s + (POSITION_TRIES - 1) * (CORRECT_S + SETTLE_S)
    steps = [PlanStep("stand on four feet in the standing pose", STAND_S - WEIGH_S),
             PlanStep("weigh: hold still, the weight from the joint torques", WEIGH_S)]
    for name, (support, lifted) in DIAGONALS.items():
        up = " and ".join(LEG_NAMES[i] for i in lifted)
        steps.append(PlanStep(
            f"line {name}, probes 1–{n}: shift the body along x over the planted feet to x_m (first the middle of "
            f"[{lo:g}, {hi:g}] mm around the model's balance point, then the middle of what is left), settle, "
            f"lift {up} {LIFT_HEIGHT_M * 1e3:g} mm, wait up to {params.t_thres_s:g} s for the tip, set them down",
            try_s, (1 + MAX_REPEATS) * try_max_s, repeat=n))
    steps.append(PlanStep("back to the standing pose", SHIFT_S))
    if params.tilt_deg > 0:
        count, th = height_pose_count(params), np.radians(params.tilt_deg)
        steps.append(PlanStep(f"{_pose_label(1, count, 0.0, 0.0, False)} — level on four feet, averaged",
                              POSE_MOVE_S + POSE_HOLD_S))
        for k, (r, p) in enumerate(HEIGHT_TILTS):
            steps += [PlanStep(f"{_pose_label(2 + 2 * k, count, th * r, th * p, False)} — tilt the body on four "
                               "feet, averaged", POSE_MOVE_S + POSE_HOLD_S),
                      PlanStep(f"tilt on to {OVERSHOOT:g} × that", 0.5 * POSE_MOVE_S),
                      PlanStep(f"{_pose_label(3 + 2 * k, count, th * r, th * p, True)} — back from beyond, averaged",
                               0.5 * POSE_MOVE_S + POSE_HOLD_S)]
        steps.append(PlanStep("back to the standing pose", POSE_MOVE_S))
    if params.verify:
        support, lifted = DIAGONALS["FR-RL"]
        up = " and ".join(LEG_NAMES[i] for i in lifted)
        steps += [PlanStep("verify: shift over FR-RL by the estimated CoM, settle", SHIFT_S + SETTLE_S),
                  PlanStep(f"verify: lift {up}, balance on FR and RL with the wheels", LIFT_S + params.verify_s),
                  PlanStep("verify: set the feet down, settle, back to the standing pose",
                           LOWER_S + RESETTLE_S + SHIFT_S)]
    steps.append(PlanStep("hold the standing pose", RESETTLE_S))
    return Plan("calibrate-com", tuple(steps), (
        f"{2 * n} probes in all; each shows on the progress line as \"line L probe k/{n} at x_m …: CoM on the ± side "
        "(tilt …)\"; an ambiguous one is tried again once (\"… is ambiguous; trying x_m again\")",
        "a probe that tips past 0.1 rad lands on its own lowered feet (\"caught\") and still counts",
        f"{height_pose_count(params)} height poses, each shown on the progress line by its name above"))
