"""Leg actuator identification on a stand (trunk fixed and level, feet off the ground): per joint, Coulomb and
viscous friction, motor strength and the command-to-motion latency. The other joints are held by the motor
boards' PD at the stand pose; the joint under test is driven by torque alone (kp = kd = 0), so the torque it gets
is the motor strength s times the torque commanded, whatever the link's latency (a PD on the board would act
on a stale q_des and bias the torque by kp·v·latency).

Per joint j, from its stand angle q₀ (all within the profile's limits, through the one safety layer):
1. velocity sweeps: for each speed v, across [q₀ − r, q₀ + r] at +v and back at −v, the torque from this
   experiment's own PD on the measured q, dq (sent as feed-forward). Each pass's steady part is one window;
2. torque steps: from rest at q₀ ∓ r, a constant torque u = g(q) ± (F̂ + I a) toward the far side for STEP_S
   (F̂ the sweeps' friction, a two accelerations), then the board's PD brakes and holds. Each step from
   ONSET_WINDOW_S after the motion began to its end is one window; the onset of the motion
   (quadcal.identification.timing) after the tick that sent the step is the command-to-motion latency
   (command link + state link + compute).

Every window is one row of one least-squares fit of (s, F_c, b), the joint's momentum balance over it
(quadcal.identification.momentum):

    s τ̄ − F_c sign v̄ − b v̄ = Σ_k M_jk Δq̇_k / T + c̄

τ̄ the mean torque that acted (the commands held, one measured latency late), v̄ the window's exact mean
velocity, Δq̇_k every joint's velocity change between the window's ends (parabolas through END_SEGMENT_S of
samples; the held joints yield a little), c̄ the mean gravity and Coriolis torque, M and c from the profile's
model with the trunk fixed (MuJoCo's mass matrix, rotor armature included, and bias force). The balance,
unlike a quadratic fit of the window, is blind to the sweep PD's ringing transient, which is odd in the
direction and would alias into b. The steps give s its leverage: their inertial torque is several times the
friction. The 95 % intervals are t intervals on the delete-one jackknife's covariance over the windows
(quadcal.identification.friction: plateaus and steps carry errors of different size, which the pooled
residual variance of ordinary least squares averages away), widened in quadrature by the estimates' shifts under
the two analysis choices the data do not fix: END_SEGMENT_S doubled, and the torque's delay ±LATENCY_SPREAD_S.

Uses only SensorState. Ground truth (a Simulator only, in metrics): the simulated joints' friction and the drawn
motor strengths (the profile's `simulation.joint_actuators`, the summary's `sim.draw`), and the link latencies
(`sim.timing`), and the wheels' current-loop bandwidth (`simulation.wheel_motors`), as `X_true` beside each
estimate `X`.

Per wheel (all wheels asked for together, from rest): torque steps for the current loop's bandwidth
(quadcal.identification.current_loop): triangles of ±u (+u for a step, −u for two, +u for one, then rest), each
repetition one control tick later on the grid of the CAN feedback frames than the one before (CurrentSteps), so
the torque changes fall at every phase of the readings; the fit models the lag as the simulator computes it,
advanced once per physics step of the profile, and its interval is widened by the shift to a continuous lag (a
driver that updates much faster); then a spin-down with the torque off for the bearing friction.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadcal.backends.base import TimedPlant
from quadcal.calibration.motion import JointMove
from quadcal.errors import InputError, SolverFailed
from quadcal.experiments.base import Experiment, RunContext, check_seed
from quadcal.experiments.identify_sensors import STAND_HEIGHT_M, STAND_SCENE, stand_start
from quadcal.identification.current_loop import CurrentLoopFit, StepEvent, fit_current_loop
from quadcal.identification.estimate import Estimate, t_estimate, with_systematic
from quadcal.identification.friction import SpinDownFit, fit_spin_down, jackknife_least_squares
from quadcal.identification.momentum import held_mean, local_state
from quadcal.identification.timing import quadratic_onset_s
from quadcal.profile import Profile, ProfileFile
from quadcal.record.targets import Target
from quadcal.robot import JOINT_NAMES, N_JOINTS, Command, SceneSpec, SensorState, StartPose
from quadcal.schema import check_fields, param

MOVE_S = 0.6              # a smooth move between test poses
REST_S = 0.3              # still before a sweep pass or a step
RAMP_S = 0.05             # a sweep's reference reaches its speed evenly over this,
SETTLE_S = 0.05           # the tracking settles over this after it,
END_FRACTION = 0.05       # and the pass's last 5 % is not steady either (the stop follows)
MIN_PLATEAU_SAMPLES = 50
STEP_S = 0.1              # how long a torque step drives the joint
BRAKE_S = 0.3             # the board's PD stops the joint and holds
ONSET_WINDOW_S = 0.006    # after the step is sent: the motion is still quadratic (speed-dependent terms small)
END_SEGMENT_S = 0.01      # a balance window's end states from a parabola through this much of its samples
LATENCY_SPREAD_S = 0.25e-3  # how far the onset latency may sit from the torque's action (in simulation it reads
                            # a quarter tick early: the integrator's half physics step, README)
BIAS_SUBSAMPLE = 4        # gravity and Coriolis averaged over every 4th sample of a window (4 ms: g(q) is smooth)
STEP_TRAVEL = 1.2         # a step's full-torque travel, in units of the sweep half-range r (within 2r)
TRACK_KP_NM_PER_RAD = 60.0
TRACK_KD_NM_S_PER_RAD = 2.0
FRICTION_LIMIT = 0.10     # the targets: Coulomb friction and strength within 10 %,
VISCOUS_LIMIT = 0.20      # viscous within 20 %,
LATENCY_LIMIT_S = 0.5e-3  # latency within 0.5 ms,
COVERAGE_LIMIT = 0.90     # the truth inside the 95 % interval for ≥ 90 % of the estimates
BEARING_LIMIT = 0.15      # wheel bearing friction within 15 %
WHEEL_NAMES = ("roll", "pitch")
SPIN_FRACTION = 0.2       # the wheels spin up to this fraction of their speed limit (a slow start, so the coast
                          # covers a wide range of speed and Coulomb and viscous friction separate),
SPIN_TORQUE_FRACTION = 0.5  # at this fraction of their torque limit,
SPIN_UP_MAX_S = 1.0       # within this (the plan's bound: 0.2 s for the a1_rw wheels)
COAST_S = 15.0            # the spin-down record: 40 rad/s lost at 0.005 N·m on the roll wheel
COAST_MIN_RAD_S = 2.0     # frames slower than this are left out (friction smooths toward zero speed there)
SPIN_DOWN_WINDOW_S = 0.5  # the deceleration's least-squares windows (50 wheel-speed frames at 10 ms)
CURRENT_STEP_MIN_S = 0.015  # a current-loop torque step lasts at least this (15 lag time constants at 1000 rad/s),
CURRENT_STEP_FRAMES = 6     # and at least this many feedback frames,
CURRENT_REST_S = 0.03       # then the wheels rest at zero torque at least this long;
CURRENT_REPEATS = 3         # the triangles at each phase of the frame grid
CURRENT_PRE_FRACTION = 0.5  # a torque change's window: the last half of the step before it (its transient over)
CURRENT_POST_FRACTION = 0.7  # and 70 % of the step after it (before the next change)
ODRIVE_FRAME_PERIOD_S = 0.01  # the ODrive's default encoder frame period: max_duration_s's bound before set-up


@dataclass(frozen=True)
class CurrentSteps:
    """The wheels' current-loop torque steps: `repetitions` triangles of step_ticks +u, 2 step_ticks −u,
    step_ticks +u and rest_ticks at zero, each repetition one control tick longer than a whole number of frame
    periods (`phases` ticks), so that consecutive ones meet the frames one tick later."""

    phases: int
    step_ticks: int
    rest_ticks: int
    repetitions: int

    @staticmethod
    def for_frames(control_dt_s: float, frame_period_s: float) -> "CurrentSteps":
        phases = max(1, round(frame_period_s / control_dt_s))
        step = math.ceil(max(CURRENT_STEP_MIN_S, CURRENT_STEP_FRAMES * frame_period_s) / control_dt_s - 1e-9)
        rest = max(math.ceil(CURRENT_REST_S / control_dt_s - 1e-9), step)  # outlasting the window after a change
        rest += (1 - 4 * step - rest) % phases
        return CurrentSteps(phases, step, rest, phases * CURRENT_REPEATS)

    @property
    def ticks(self) -> int:
        """One repetition's control ticks."""
        return 4 * self.step_ticks + self.rest_ticks

    def torque_sign(self, tick: int) -> float:
        """+1, −1 or 0: the torque of the triangle at `tick` of a repetition."""
        k = tick % self.ticks
        if k < self.step_ticks or 3 * self.step_ticks <= k < 4 * self.step_ticks:
            return 1.0
        return -1.0 if k < 3 * self.step_ticks else 0.0

    def duration_s(self, control_dt_s: float) -> float:
        return self.repetitions * self.ticks * control_dt_s


@dataclass(frozen=True)
class IdentifyActuatorsParams:
    joints: tuple[str, ...] = param((), "--joint", "A joint to identify (repeatable), e.g. FR_calf; default: all 12, "
                                    "or none when --wheel is given")
    wheels: tuple[str, ...] = param((), "--wheel", "A wheel to spin down (repeatable: roll, pitch); default: every "
                                    "wheel of the profile, or none when --joint is given", choices=WHEEL_NAMES)
    speeds_rad_s: tuple[float, ...] = param((0.5, 1.0, 2.0, 3.0), "--speed", "Sweep speeds (repeatable)",
                                            range=(0.1, 6.0), unit="rad/s")
    half_range_rad: float = param(0.3, "--half-range", "Sweep and step travel each side of the stand angle",
                                  range=(0.1, 0.5), unit="rad")
    seed: int = 0  # --seed is every experiment's option (quadcal.cli.common)

    def __post_init__(self) -> None:
        check_fields(self)
        unknown = [j for j in self.joints if j not in JOINT_NAMES]
        if unknown:
            raise InputError(f"--joint: unknown joint {unknown[0]!r}; expected one of {', '.join(JOINT_NAMES)}")
        if len(self.speeds_rad_s) < 2:
            raise InputError(f"--speed: expected two or more sweep speeds, got {len(self.speeds_rad_s)}")
        check_seed(self.seed)

    @property
    def joint_indices(self) -> tuple[int, ...]:
        if self.joints:
            return tuple(JOINT_NAMES.index(j) for j in self.joints)
        return () if self.wheels else tuple(range(N_JOINTS))

    def wheel_indices(self, profile: Profile) -> tuple[int, ...]:
        """The profile's wheels to spin down, by their index in profile.wheels."""
        names = [w.name for w in profile.wheels]
        if self.wheels:
            return tuple(names.index(w) for w in self.wheels)
        return () if self.joints else tuple(range(len(names)))

    def validate(self, profile: Profile) -> None:
        """Every test pose inside the profile's joint ranges (not their margins); the wheels asked for exist."""
        missing = [w for w in self.wheels if w not in [x.name for x in profile.wheels]]
        if missing:
            raise InputError(f"--wheel {missing[0]}: profile {profile.name} has no such wheel "
                             f"(it has: {', '.join(w.name for w in profile.wheels) or 'none'})")
        lim = profile.limits
        lo = np.array([lim.hip_rad[0], lim.thigh_rad[0], lim.calf_rad[0]] * 4)
        hi = np.array([lim.hip_rad[1], lim.thigh_rad[1], lim.calf_rad[1]] * 4)
        q0 = np.tile(profile.gains.stand_q_rad, 4)
        for j in self.joint_indices:
            if q0[j] - self.half_range_rad < lo[j] or q0[j] + self.half_range_rad > hi[j]:
                raise InputError(f"--half-range {self.half_range_rad:g}: {JOINT_NAMES[j]} would leave its range "
                                 f"[{lo[j]:.3f}, {hi[j]:.3f}] rad from its stand angle {q0[j]:.3f}")


def sweep_duration_s(travel_rad: float, speed_rad_s: float) -> float:
    """A pass's time: the travel at speed plus half the even ramp up to it."""
    return travel_rad / speed_rad_s + 0.5 * RAMP_S


def current_steps(profile: Profile) -> CurrentSteps:
    """The current-loop steps for the profile's control period and wheel feedback frames."""
    return CurrentSteps.for_frames(profile.control.control_dt_s, profile.simulation.wheel_motors.feedback_period_s)


def plan(params: IdentifyActuatorsParams, wheel_names: tuple[str, ...], steps: CurrentSteps,
         control_dt_s: float) -> list[tuple[str, str, float]]:
    """(joint or wheels, what, robot-clock seconds) of every phase, in order: what --plan prints; wheel_names
    the wheels to test (together), `steps` their current-loop torque steps."""
    r = params.half_range_rad
    rows = []
    for j in params.joint_indices:
        name = JOINT_NAMES[j]
        rows.append((name, f"move to {r:g} rad below its stand angle", MOVE_S))
        for v in params.speeds_rad_s:
            rows.append((name, f"sweep ±{v:g} rad/s over {2 * r:g} rad, there and back",
                         2 * (REST_S + sweep_duration_s(2 * r, v))))
        for direction in ("up", "down"):
            if direction == "down":
                rows.append((name, f"move to {r:g} rad above its stand angle", MOVE_S))
            for level in ("full", "half"):
                rows.append((name, f"torque step {direction} ({level} acceleration), brake, return",
                             REST_S + STEP_S + BRAKE_S + MOVE_S))
        rows.append((name, "return to the stand angle", MOVE_S))
    if wheel_names:
        name = "+".join(wheel_names)
        rows.append((name, f"current-loop torque steps at ±{100 * SPIN_TORQUE_FRACTION:g} % of the torque limit, "
                           f"{steps.repetitions} triangles at every phase of the feedback frames",
                     steps.duration_s(control_dt_s)))
        rows.append((name, f"spin up to {100 * SPIN_FRACTION:g} % of the speed limit", SPIN_UP_MAX_S))
        rows.append((name, "coast, torque off (spin-down)", COAST_S))
        rows.append((name, "brake to rest", SPIN_UP_MAX_S + REST_S))
    return rows


class StandModel:
    """The profile's model with the trunk fixed level on the stand: each joint's inertia M_jj(q) and the torque
    that holds the legs against gravity (MuJoCo's bias force at zero velocity)."""

    def __init__(self, profile: Profile):
        import mujoco

        from quadcal.model.builder import MJCF_JOINT_NAMES, robot_xml

        self._mj = mujoco
        self.model = mujoco.MjModel.from_xml_string(robot_xml(profile, truth=False))
        self.data = mujoco.MjData(self.model)
        ids = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in MJCF_JOINT_NAMES]
        self._qadr = self.model.jnt_qposadr[ids]
        self._vadr = self.model.jnt_dofadr[ids]
        self._full = np.zeros((self.model.nv, self.model.nv))

    def at(self, q_joint_rad: np.ndarray, joint: int) -> tuple[float, float]:
        """(M_jj kg·m², holding torque N·m) of `joint` at the legs' angles q."""
        self._forward(q_joint_rad, np.zeros(N_JOINTS))
        v = self._vadr[joint]
        return float(self._full[v, v]), float(self.data.qfrc_bias[v])

    def mass_row(self, q_joint_rad: np.ndarray, joint: int) -> np.ndarray:
        """Row `joint` of the legs' mass matrix (kg·m², rotor armature included) at the angles q."""
        self._forward(q_joint_rad, np.zeros(N_JOINTS))
        return self._full[self._vadr[joint], self._vadr].copy()

    def torque_nm(self, q_joint_rad: np.ndarray, dq_rad_s: np.ndarray, ddq_rad_s2: np.ndarray, joint: int) -> float:
        """The torque `joint` needs for the legs' motion (q, q̇, q̈): M_j·q̈ + c_j(q, q̇), gravity and Coriolis in c,
        no friction (the fit's unknowns)."""
        self._forward(q_joint_rad, dq_rad_s)
        v = self._vadr[joint]
        return float(self._full[v, self._vadr] @ ddq_rad_s2 + self.data.qfrc_bias[v])

    def _forward(self, q_joint_rad: np.ndarray, dq_rad_s: np.ndarray) -> None:
        d = self.data
        d.qpos[:] = self.model.qpos0
        d.qpos[0:7] = (0.0, 0.0, STAND_HEIGHT_M, 1.0, 0.0, 0.0, 0.0)
        d.qpos[self._qadr] = q_joint_rad
        d.qvel[:] = 0.0
        d.qvel[self._vadr] = dq_rad_s
        self._mj.mj_forward(self.model, d)
        self._mj.mj_fullM(self.model, d, self._full)


@dataclass
class _Pass:
    """One sweep pass's or torque step's samples: time, q, commanded torque of the joint, and all joints' q."""

    kind: str                # "plateau" | "step"
    t_s: list[float] = field(default_factory=list)
    q_rad: list[float] = field(default_factory=list)
    tau_nm: list[float] = field(default_factory=list)
    q_all: list[np.ndarray] = field(default_factory=list)
    t_sent_all_s: list[float] = field(default_factory=list)  # a sweep: every tick's time and torque sent,
    tau_sent_all_nm: list[float] = field(default_factory=list)  # to align the torque with the motion it caused
    t_sent_s: float = 0.0    # a step: the tick that sent it
    q_before_rad: float = 0.0


@dataclass(frozen=True)
class _Balance:
    """One window's row (τ̄, −sign v̄, −v̄) of the fit of (s, F_c, b), its right-hand side (N·m) and v̄ (rad/s)."""

    row: tuple[float, float, float]
    rhs_nm: float
    v_rad_s: float


@dataclass(frozen=True)
class JointFit:
    strength: Estimate
    coulomb_nm: Estimate
    viscous_nm_s_per_rad: Estimate
    latency_s: Estimate
    # the systematic parts √Σδ² of the friction intervals: common to the joints, they do not average out
    coulomb_systematic_nm: float
    viscous_systematic_nm_s_per_rad: float


class IdentifyActuators(Experiment):
    name = "identify-actuators"

    def __init__(self, params: IdentifyActuatorsParams):
        self.p = params
        # The procedure ends itself (done()); this limit only guards against a bug, with a margin (set again in
        # setup() from the profile's frames).
        self.max_duration_s = self._max_duration_s(CurrentSteps.for_frames(1e-3, ODRIVE_FRAME_PERIOD_S), 1e-3)
        self.finished = False
        self._script: Iterator[Command] | None = None
        self.passes: dict[int, list[_Pass]] = {}
        self.fits: dict[int, JointFit] = {}
        self.balances: dict[int, list[_Balance]] = {}
        self.coast: tuple[list[float], list[np.ndarray]] = ([], [])  # frame times, wheel speeds while coasting
        self.wheel_fits: dict[int, SpinDownFit] = {}
        self.steps_record: tuple[list[float], list[np.ndarray], list[float]] = ([], [], [])  # tick times, wheel
        # speeds read, torque sign sent, through the current-loop steps
        self.current_fits: dict[int, tuple[CurrentLoopFit, float]] = {}  # and the shift to a continuous lag

    def _max_duration_s(self, steps: CurrentSteps, control_dt_s: float) -> float:
        return 1.2 * sum(d for _, _, d in plan(self.p, WHEEL_NAMES, steps, control_dt_s)) + 5.0

    def start_pose(self, profile_file: ProfileFile) -> StartPose:
        return stand_start(profile_file)

    def scene(self) -> SceneSpec | None:
        return STAND_SCENE

    def setup(self, ctx: RunContext) -> None:
        self.wall0 = time.perf_counter()
        self.model = StandModel(ctx.profile)
        self.control_dt_s = ctx.backend.control_dt_s
        g = ctx.profile.gains
        self.q_stand = np.tile(g.stand_q_rad, 4).astype(float)
        self.kp, self.kd = g.joint_kp_nm_per_rad, g.joint_kd_nm_s_per_rad
        self.n_wheels = ctx.backend.n_wheels
        self.q_des = self.q_stand.copy()
        self.wheel_index = self.p.wheel_indices(ctx.profile)
        self.wheels = ctx.profile.wheels
        self.steps = current_steps(ctx.profile)
        self.max_duration_s = self._max_duration_s(self.steps, self.control_dt_s)
        self.physics_dt_s = ctx.profile.simulation.physics_dt_s

    # --- the runner's hooks ------------------------------------------------------------------------
    def step(self, ctx: RunContext, state: SensorState) -> Command:
        self.state = state
        if self._script is None:
            self._script = self._procedure()
        try:
            return next(self._script)
        except StopIteration:
            self.finished = True
            return self._hold()

    def done(self, ctx: RunContext, state: SensorState) -> bool:
        return self.finished

    # --- motion primitives -------------------------------------------------------------------------
    def _hold(self, dq_des: np.ndarray | None = None) -> Command:
        cmd = Command.joint_pd(self.q_des, self.kp, self.kd, self.n_wheels)
        if dq_des is not None:
            cmd.dq_des_rad_s[:] = dq_des
        return cmd

    def _torque_on(self, joint: int, tau_nm: float) -> Command:
        """The board's PD on every joint but `joint`, which gets tau_nm alone."""
        cmd = self._hold()
        cmd.kp_nm_per_rad[joint] = cmd.kd_nm_s_per_rad[joint] = 0.0
        cmd.tau_joint_nm[joint] = tau_nm
        return cmd

    def _move(self, q_to: np.ndarray, duration_s: float) -> Iterator[Command]:
        move = JointMove(self.q_des.copy(), q_to.copy(), self.state.t_s, duration_s)
        while self.state.t_s < move.t_end_s:
            self.q_des, dq = move.at(self.state.t_s)
            yield self._hold(dq)
        self.q_des = q_to.copy()

    def _rest(self, duration_s: float) -> Iterator[Command]:
        t_end = self.state.t_s + duration_s
        while self.state.t_s < t_end:
            yield self._hold()

    def _sweep(self, joint: int, q_from: float, q_to: float, speed: float) -> Iterator[Command]:
        """One pass at constant speed under this experiment's PD (sent as torque): the reference accelerates
        evenly to `speed` over RAMP_S, so the tracking transient is small; the plateau is what follows
        SETTLE_S after the ramp, less the pass's last END_FRACTION."""
        direction = math.copysign(1.0, q_to - q_from)
        duration_s = sweep_duration_s(abs(q_to - q_from), speed)
        t0 = self.state.t_s
        p = _Pass("plateau")
        while self.state.t_s < t0 + duration_s:
            s = self.state
            t = s.t_s - t0
            travel = 0.5 * speed * t * t / RAMP_S if t < RAMP_S else speed * (t - 0.5 * RAMP_S)
            v_ref = speed * min(t / RAMP_S, 1.0)
            tau = (TRACK_KP_NM_PER_RAD * (q_from + direction * travel - s.q_joint_rad[joint])
                   + TRACK_KD_NM_S_PER_RAD * (direction * v_ref - s.dq_joint_rad_s[joint]))
            if RAMP_S + SETTLE_S <= t <= (1.0 - END_FRACTION) * duration_s:
                p.t_s.append(s.t_s)
                p.q_rad.append(float(s.q_joint_rad[joint]))
                p.tau_nm.append(tau)
                p.q_all.append(s.q_joint_rad.copy())
            p.t_sent_all_s.append(s.t_s)
            p.tau_sent_all_nm.append(tau)
            yield self._torque_on(joint, tau)
        self.q_des[joint] = q_to
        if len(p.t_s) < MIN_PLATEAU_SAMPLES:
            raise InputError(f"--speed {speed:g}: a pass of {abs(q_to - q_from):g} rad leaves {len(p.t_s)} steady "
                             f"samples (need {MIN_PLATEAU_SAMPLES}); lower the speed or widen --half-range")
        self.passes[joint].append(p)

    def _step(self, joint: int, q_from: float, direction: float, extra_nm: float) -> Iterator[Command]:
        """A torque step from rest at q_from: u = g(q) + direction·extra for STEP_S, then brake and hold."""
        _, g_hold = self.model.at(self.state.q_joint_rad, joint)
        u = g_hold + direction * extra_nm
        p = _Pass("step", t_sent_s=self.state.t_s, q_before_rad=float(self.state.q_joint_rad[joint]))
        t_end = self.state.t_s + STEP_S
        first = True
        while self.state.t_s < t_end:
            s = self.state
            if not first:  # the tick that sends the step reads the state before it
                p.t_s.append(s.t_s)
                p.q_rad.append(float(s.q_joint_rad[joint]))
                p.tau_nm.append(u)
                p.q_all.append(s.q_joint_rad.copy())
            first = False
            yield self._torque_on(joint, u)
        self.passes[joint].append(p)
        self.q_des[joint] = float(self.state.q_joint_rad[joint])
        yield from self._rest(BRAKE_S)
        q_back = self.q_des.copy()
        q_back[joint] = q_from
        yield from self._move(q_back, MOVE_S)

    def _wheel_torque(self, torque_nm: np.ndarray) -> Command:
        cmd = self._hold()
        cmd.tau_wheel_nm[list(self.wheel_index)] = torque_nm
        return cmd

    def _current_steps(self) -> Iterator[Command]:
        """The wheels' current-loop torque steps (CurrentSteps) from rest, at ±SPIN_TORQUE_FRACTION of their
        torque limits; every tick's time, wheel speeds and torque sign recorded."""
        idx = list(self.wheel_index)
        torque = np.array([SPIN_TORQUE_FRACTION * self.wheels[i].torque_max_nm for i in idx])
        times, speeds, signs = self.steps_record
        for tick in range(self.steps.repetitions * self.steps.ticks):
            sign = self.steps.torque_sign(tick)
            times.append(self.state.t_s)
            speeds.append(self.state.wheel_speed_rad_s[idx].copy())
            signs.append(sign)
            yield self._wheel_torque(sign * torque)
        yield from self._rest(REST_S)

    def _spin_down(self) -> Iterator[Command]:
        """Spin the wheels up, let them coast with zero torque (the record), then brake them to rest."""
        idx = list(self.wheel_index)
        target = np.array([SPIN_FRACTION * self.wheels[i].speed_max_rad_s for i in idx])
        torque = np.array([SPIN_TORQUE_FRACTION * self.wheels[i].torque_max_nm for i in idx])
        t_end = self.state.t_s + SPIN_UP_MAX_S
        while self.state.t_s < t_end and np.any(self.state.wheel_speed_rad_s[idx] < target):
            yield self._wheel_torque(np.where(self.state.wheel_speed_rad_s[idx] < target, torque, 0.0))
        t_end = self.state.t_s + COAST_S
        times, speeds = self.coast
        while self.state.t_s < t_end and np.any(self.state.wheel_speed_rad_s[idx] > COAST_MIN_RAD_S):
            speed = self.state.wheel_speed_rad_s[idx]
            if not speeds or np.any(speed != speeds[-1]):  # a new feedback frame
                times.append(self.state.t_s)
                speeds.append(speed.copy())
            yield self._wheel_torque(np.zeros(len(idx)))
        t_end = self.state.t_s + SPIN_UP_MAX_S
        while self.state.t_s < t_end and np.any(self.state.wheel_speed_rad_s[idx] > 0.0):
            yield self._wheel_torque(np.where(self.state.wheel_speed_rad_s[idx] > 0.0, -torque, 0.0))
        yield from self._rest(REST_S)

    def _procedure(self) -> Iterator[Command]:
        r = self.p.half_range_rad
        for j in self.p.joint_indices:
            self.passes[j] = []
            low, high = self.q_stand[j] - r, self.q_stand[j] + r
            q_low = self.q_des.copy()
            q_low[j] = low
            yield from self._move(q_low, MOVE_S)
            for v in self.p.speeds_rad_s:
                yield from self._rest(REST_S)
                yield from self._sweep(j, low, high, v)
                yield from self._rest(REST_S)
                yield from self._sweep(j, high, low, v)
            friction_nm = _friction_guess(self.passes[j], self.model, j)
            inertia, _ = self.model.at(self.q_des, j)
            accel = 2.0 * STEP_TRAVEL * r / STEP_S ** 2
            for direction, q_from in ((1.0, low), (-1.0, high)):
                if abs(self.q_des[j] - q_from) > 1e-9:
                    q_go = self.q_des.copy()
                    q_go[j] = q_from
                    yield from self._move(q_go, MOVE_S)
                for level in (1.0, 0.5):
                    yield from self._rest(REST_S)
                    yield from self._step(j, q_from, direction, friction_nm + level * inertia * accel)
            yield from self._move(self.q_stand.copy(), MOVE_S)
        if self.wheel_index:
            yield from self._current_steps()
            yield from self._spin_down()

    # --- the fit -----------------------------------------------------------------------------------
    def _fit(self, joint: int) -> JointFit:
        """(s, F_c, b) from the jackknifed fit of the windows' balances, each interval widened by the estimate's
        shifts under the two analysis choices the data do not fix (estimate.with_systematic): end states from
        windows twice as long, and the torque's delay a LATENCY_SPREAD_S later against as much earlier (half
        the change)."""
        onsets = [self._onset_s(joint, p) for p in self.passes[joint] if p.kind == "step"]
        latency_s = float(np.mean(onsets))
        balance = self._balances(joint, latency_s, END_SEGMENT_S)
        fit = jackknife_least_squares(np.array([b.row for b in balance]), np.array([b.rhs_nm for b in balance]))
        long_ends = self._coefficients(self._balances(joint, latency_s, 2.0 * END_SEGMENT_S))
        late = self._coefficients(self._balances(joint, latency_s + LATENCY_SPREAD_S, END_SEGMENT_S))
        early = self._coefficients(self._balances(joint, latency_s - LATENCY_SPREAD_S, END_SEGMENT_S))
        shifts = np.array([long_ends - [est.value for est in fit.coefficients], 0.5 * (late - early)])
        s, c, b = (with_systematic(est, *shifts[:, i]) for i, est in enumerate(fit.coefficients))
        systematic = np.sqrt((shifts ** 2).sum(axis=0))
        lat = np.array(onsets)
        latency = t_estimate(float(lat.mean()), float(lat.std(ddof=1) / math.sqrt(lat.size)), lat.size - 1)
        self.balances[joint] = balance
        return JointFit(s, c, b, latency, float(systematic[1]), float(systematic[2]))

    def _balances(self, joint: int, latency_s: float, end_segment_s: float) -> list["_Balance"]:
        return [self._balance(joint, p, latency_s, end_segment_s) for p in self.passes[joint]]

    @staticmethod
    def _coefficients(balance: list["_Balance"]) -> np.ndarray:
        """(s, F_c, b) of the balances' ordinary least-squares fit."""
        return np.linalg.lstsq(np.array([b.row for b in balance]), np.array([b.rhs_nm for b in balance]),
                               rcond=None)[0]

    def _balance(self, joint: int, p: _Pass, latency_s: float, end_segment_s: float) -> "_Balance":
        """One plateau's or step's momentum balance (quadcal.identification.momentum) over its window: a
        plateau's steady part, a step from ONSET_WINDOW_S after the motion began to its end; the end states from
        parabolas through end_segment_s of samples at each end. The torque that moved the joint at reading time
        t was sent one latency earlier (the measured command-to-motion latency)."""
        t, q_all = np.array(p.t_s), np.array(p.q_all)
        if p.kind == "plateau":
            start = t[0]
        else:
            start = t[np.flatnonzero(q_all[:, joint] != p.q_before_rad)[0]] + ONSET_WINDOW_S
        first = local_state(t, q_all, start, start + end_segment_s)
        last = local_state(t, q_all, t[-1] - end_segment_s, t[-1])
        span_s = last.t_s - first.t_s
        v_mean = (last.q_rad - first.q_rad) / span_s  # every joint's mean velocity over the window
        if p.kind == "plateau":
            tau = held_mean(np.array(p.t_sent_all_s), np.array(p.tau_sent_all_nm), self.control_dt_s, latency_s,
                            first.t_s, last.t_s)
        else:
            tau = p.tau_nm[0]
        inside = (t >= first.t_s) & (t <= last.t_s)
        c_mean_nm = np.mean([self.model.torque_nm(q, v_mean, np.zeros(N_JOINTS), joint)
                             for q in q_all[inside][::BIAS_SUBSAMPLE]])
        inertial = self.model.mass_row(0.5 * (first.q_rad + last.q_rad), joint) @ (last.dq_rad_s - first.dq_rad_s)
        v = float(v_mean[joint])
        return _Balance((tau, -math.copysign(1.0, v), -v), float(c_mean_nm + inertial / span_s), v)

    def _fit_wheel(self, wheel: int, column: int) -> SpinDownFit:
        times, speeds = np.array(self.coast[0]), np.array(self.coast[1])[:, column]
        fast = speeds > COAST_MIN_RAD_S
        return fit_spin_down(times[fast], speeds[fast], self.wheels[wheel].spin_inertia_kgm2, SPIN_DOWN_WINDOW_S)

    def _fit_current_loop(self, column: int) -> tuple[CurrentLoopFit, float]:
        """The current loop of the wheel in `column` from its torque steps: the fit with the lag advanced once
        per physics step (the simulator's form of the written parameter), and the bandwidth's shift to a
        continuous lag."""
        t = np.array(self.steps_record[0])
        omega = np.array(self.steps_record[1])[:, column]
        sign = np.array(self.steps_record[2])
        new = np.r_[False, omega[1:] != omega[:-1]]  # a tick that brought a new feedback frame
        step_s = self.steps.step_ticks * self.control_dt_s
        events = []
        for k in np.flatnonzero(np.r_[sign[0] != 0.0, sign[1:] != sign[:-1]]):
            pre = new & (t >= t[k] - CURRENT_PRE_FRACTION * step_s) & (t < t[k])
            post = new & (t >= t[k]) & (t <= t[k] + CURRENT_POST_FRACTION * step_s)
            if pre.sum() >= 2 and post.sum() >= 3:  # a change from rest (no frames before it) has no trend
                use = pre | post
                events.append(StepEvent(float(t[k]), t[use], omega[use]))
        held = fit_current_loop(events, self.physics_dt_s)
        continuous = fit_current_loop(events, 0.0)
        return held, continuous.bandwidth_rad_s.value - held.bandwidth_rad_s.value

    @staticmethod
    def _onset_s(joint: int, p: _Pass) -> float:
        """A step's command-to-motion latency: the quadratic onset of the first ONSET_WINDOW_S of motion, less
        the time the step was sent."""
        t, q = np.array(p.t_s), np.array(p.q_rad)
        moved = np.flatnonzero(q != p.q_before_rad)
        if moved.size == 0:
            raise SolverFailed(f"{JOINT_NAMES[joint]}: a torque step of {p.tau_nm[0]:.3f} N·m did not move the joint")
        early = (t >= t[moved[0]]) & (t <= t[moved[0]] + ONSET_WINDOW_S)
        return quadratic_onset_s(t[early], q[early]) - p.t_sent_s

    # --- results -----------------------------------------------------------------------------------
    def metrics(self, ctx: RunContext) -> dict[str, Any]:
        failure = None if self.finished else "the procedure did not finish (run cut short)"
        if failure is None:  # after the loop: fitting inside a tick would charge its time to that tick's command
            try:
                self.fits = {j: self._fit(j) for j in self.passes}
                self.wheel_fits = {i: self._fit_wheel(i, k) for k, i in enumerate(self.wheel_index)}
                self.current_fits = {i: self._fit_current_loop(k) for k, i in enumerate(self.wheel_index)}
            except (SolverFailed, ValueError) as exc:
                failure = str(exc)
        out: dict[str, Any] = {"failure": failure, "wall_time_s": time.perf_counter() - self.wall0,
                               "joints": [JOINT_NAMES[j] for j in self.fits]}
        names = {j: JOINT_NAMES[j] for j in self.fits}
        out["motor_strength"] = {names[j]: f.strength.as_dict() for j, f in self.fits.items()}
        out["coulomb_friction_nm"] = {names[j]: f.coulomb_nm.as_dict() for j, f in self.fits.items()}
        out["viscous_friction_nm_s_per_rad"] = {names[j]: f.viscous_nm_s_per_rad.as_dict()
                                                for j, f in self.fits.items()}
        out["latency_s"] = {names[j]: f.latency_s.as_dict() for j, f in self.fits.items()}
        out["wheels"] = [self.wheels[i].name for i in self.wheel_fits]
        out["bearing_friction_nm"] = {self.wheels[i].name: f.coulomb_nm.as_dict() for i, f in self.wheel_fits.items()}
        out["wheel_viscous_friction_nm_s_per_rad"] = {self.wheels[i].name: f.viscous_nm_s_per_rad.as_dict()
                                                      for i, f in self.wheel_fits.items()}
        out["current_bandwidth_rad_s"] = {self.wheels[i].name: self._bandwidth(i).as_dict() for i in self.current_fits}
        out["wheel_latency_s"] = {self.wheels[i].name: f.latency_s.as_dict() for i, (f, _) in self.current_fits.items()}
        out["wheel_step_residual_rms_rad_s"] = {self.wheels[i].name: f.residual_rms_rad_s
                                                for i, (f, _) in self.current_fits.items()}
        if self.fits or self.wheel_fits:
            out["profile"], out["profile_left_out"] = self._profile_values(ctx.profile)
        if isinstance(ctx.backend, TimedPlant):
            out.update(self._truth(ctx, ctx.backend))
        return out

    def _bandwidth(self, wheel: int) -> Estimate:
        """A wheel's current-loop bandwidth: the fit's, its interval widened by the shift to a continuous lag."""
        fit, shift = self.current_fits[wheel]
        return with_systematic(fit.bandwidth_rad_s, shift)

    def _profile_values(self, profile: Profile) -> tuple[dict[str, dict[str, Any]], dict[str, str]]:
        """simulation.joint_actuators, timing and wheel_motors keys: friction the mean over joints (an interval
        from the joints' spread, t with n − 1 dof, widened by their mean systematic part; a single joint's own),
        the strength range the fitted strengths' span, the command latency the measured latency less the
        profile's state latency (the two links are not separable from the motion alone), the bearing friction and
        the current-loop bandwidth the means over the wheels (likewise; the bandwidth's widened by the wheels' mean
        shift to a continuous lag, which they share); and the fitted keys left out, each with the reason (a
        negative bearing friction)."""
        fits = list(self.fits.values())
        out: dict[str, dict[str, Any]] = {}
        left_out: dict[str, str] = {}
        if fits:
            latency = _pooled([f.latency_s for f in fits])
            state_latency = profile.simulation.timing.state_latency_s
            strengths = [f.strength.value for f in fits]
            out["joint_actuators"] = {
                "coulomb_friction_nm": _pooled([f.coulomb_nm for f in fits],
                                               float(np.mean([f.coulomb_systematic_nm for f in fits]))),
                "viscous_friction_nm_s_per_rad": _pooled([f.viscous_nm_s_per_rad for f in fits],
                                                         float(np.mean([f.viscous_systematic_nm_s_per_rad
                                                                        for f in fits]))),
                "strength_scale_range": {"value": [min(strengths), max(strengths)],
                                         "lo": min(f.strength.lo for f in fits),
                                         "hi": max(f.strength.hi for f in fits)}}
            out["timing"] = {"command_latency_s": {k: max(v - state_latency, 0.0) for k, v in latency.items()}}
            out["measured_latency_s"] = latency
        if self.wheel_fits:
            out["wheel_motors"] = {"current_bandwidth_rad_s": _pooled(
                [self._bandwidth(i) for i in self.current_fits],
                float(np.mean([abs(shift) for _, shift in self.current_fits.values()])))}
            bearing = _pooled([f.coulomb_nm for f in self.wheel_fits.values()])
            if bearing["value"] >= 0.0:
                out["wheel_motors"]["bearing_friction_nm"] = bearing
            else:  # no friction drives a wheel
                left_out["wheel_motors.bearing_friction_nm"] = (
                    f"the coasts fit {bearing['value']:.3g} N·m: friction cannot drive a wheel, so the coast does "
                    "not follow I ω̇ = −f − b ω (on the ideal plant the MJCF's wheel damping stops the wheel within "
                    "the first window); the profile keeps its value")
        return out, left_out

    def _truth(self, ctx: RunContext, plant: TimedPlant) -> dict[str, Any]:
        summary = plant.sim_summary()
        draw = summary.get("draw")
        names = [JOINT_NAMES[j] for j in self.fits]
        if draw is None:  # ideal: the MJCF's joints, exact strength, no latency
            return {}
        act = ctx.profile.simulation.joint_actuators
        strength = draw["joint_strength_scale"]
        timing = summary["timing"]
        bearing = ctx.profile.simulation.wheel_motors.bearing_friction_nm
        bandwidth = ctx.profile.simulation.wheel_motors.current_bandwidth_rad_s
        t: dict[str, Any] = {
            "motor_strength_true": {n: strength[JOINT_NAMES.index(n)] for n in names},
            "coulomb_friction_nm_true": {n: act.coulomb_friction_nm for n in names},
            "viscous_friction_nm_s_per_rad_true": {n: act.viscous_friction_nm_s_per_rad for n in names},
            "latency_s_true": timing["leg_command_latency_s"] + timing["state_latency_s"],
            "bearing_friction_nm_true": {self.wheels[i].name: bearing for i in self.wheel_fits},
            "current_bandwidth_rad_s_true": {self.wheels[i].name: bandwidth for i in self.current_fits},
        }
        errors: dict[str, list[float]] = {"strength": [], "coulomb": [], "viscous": [], "latency": [], "bearing": [],
                                          "bandwidth": []}
        inside = []
        graded = [(key, est, truth) for j, f in self.fits.items() for key, est, truth in (
            ("strength", f.strength, t["motor_strength_true"][JOINT_NAMES[j]]),
            ("coulomb", f.coulomb_nm, act.coulomb_friction_nm),
            ("viscous", f.viscous_nm_s_per_rad, act.viscous_friction_nm_s_per_rad))]
        graded += [("bearing", f.coulomb_nm, bearing) for f in self.wheel_fits.values()]
        if bandwidth is not None:  # None: the simulated wheels have no lag
            graded += [("bandwidth", self._bandwidth(i), bandwidth) for i in self.current_fits]
        for key, est, truth in graded:
            errors[key].append(100.0 * abs(est.value / truth - 1.0) if truth else
                               (0.0 if est.value == 0.0 else math.inf))
            inside.append(est.contains(truth))
        errors["latency"] = [abs(f.latency_s.value - t["latency_s_true"]) for f in self.fits.values()]
        t["graded"] = {**{f"worst_{key}_error_percent": max(v) for key, v in errors.items()
                          if v and key != "latency"},
                       **({"worst_latency_error_s": max(errors["latency"])} if errors["latency"] else {}),
                       "truth_inside_interval": int(sum(inside)), "intervals": len(inside)}
        return t

    def targets(self, metrics: dict[str, Any]) -> list[Target]:
        failure = metrics["failure"]
        done = ", ".join(metrics.get("joints", []) + metrics.get("wheels", []))
        out = [Target("procedure completed", failure is None, failure or done)]
        g = metrics.get("graded")
        if g is None:
            return out
        for key, what, limit in (("worst_coulomb_error_percent", "Coulomb friction", FRICTION_LIMIT),
                                 ("worst_strength_error_percent", "motor strength", FRICTION_LIMIT),
                                 ("worst_viscous_error_percent", "viscous friction", VISCOUS_LIMIT),
                                 ("worst_bearing_error_percent", "wheel bearing friction", BEARING_LIMIT)):
            if key in g:
                each = "wheel" if "bearing" in key else "joint"
                out.append(Target(f"{what} within {100 * limit:g} % on every {each}", g[key] <= 100 * limit,
                                  f"worst {g[key]:.2f} %"))
        if "worst_latency_error_s" in g:
            lat = g["worst_latency_error_s"]
            out.append(Target(f"latency within {1e3 * LATENCY_LIMIT_S:g} ms", lat <= LATENCY_LIMIT_S,
                              f"worst {1e3 * lat:.3f} ms"))
        out.append(Target(f"the truth inside the 95 % interval for ≥ {100 * COVERAGE_LIMIT:g} % of the estimates",
                          g["truth_inside_interval"] >= COVERAGE_LIMIT * g["intervals"],
                          f"{g['truth_inside_interval']} of {g['intervals']}"))
        return out

    def plot(self, ctx: RunContext, out_dir: Path) -> list[Path]:
        if not self.fits:  # the spin-down alone has no plot
            return []
        import matplotlib.pyplot as plt

        joints = list(self.fits)
        cols = min(3, len(joints))
        rows = math.ceil(len(joints) / cols)
        fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
        for ax, j in zip(axes.flat, joints):
            f = self.fits[j]
            balance = self.balances[j]
            v = [b.v_rad_s for b in balance]
            tau = [f.strength.value * b.row[0] - b.rhs_nm for b in balance]  # delivered, less the model's torque
            grid = np.linspace(min(v), max(v), 200)
            ax.plot(v, tau, "o", ms=4, label="windows (s·τ̄ − model torque)")
            ax.plot(grid, f.coulomb_nm.value * np.sign(grid) + f.viscous_nm_s_per_rad.value * grid, "-", lw=1,
                    label=f"F_c={f.coulomb_nm.value:.3f}, b={f.viscous_nm_s_per_rad.value:.4f}, "
                          f"s={f.strength.value:.3f}")
            ax.set_title(JOINT_NAMES[j], fontsize=9)
            ax.set_xlabel("v (rad/s)")
            ax.set_ylabel("friction torque (N·m)")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=6)
        for ax in list(axes.flat)[len(joints):]:
            ax.axis("off")
        fig.tight_layout()
        path = out_dir / "identify_actuators_friction.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return [path]


def _pooled(values: list[Estimate], systematic: float = 0.0) -> dict[str, float]:
    """The mean of several estimates with a t interval from their spread (n − 1 dof), widened in quadrature by
    `systematic` (an error common to them, which the spread does not show); one estimate as it is."""
    if len(values) == 1:
        return values[0].as_dict()
    x = np.array([v.value for v in values])
    spread = t_estimate(float(x.mean()), float(x.std(ddof=1) / math.sqrt(x.size)), x.size - 1)
    return with_systematic(spread, systematic).as_dict()


def _friction_guess(passes: list[_Pass], model: StandModel, joint: int) -> float:
    """The sweeps' mean |τ̄ − g(q̄)| (unit strength): what a torque step must overcome before it accelerates.
    Runs inside a tick, so one model evaluation per pass (its middle sample)."""
    values = [abs(float(np.mean(p.tau_nm)) - model.at(p.q_all[len(p.q_all) // 2], joint)[1])
              for p in passes if p.kind == "plateau"]
    return float(np.mean(values))
