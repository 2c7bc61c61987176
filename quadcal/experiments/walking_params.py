"""The walking commands' parameters (run-mpc, beam-walk, run-cimpc): one vocabulary across the three.

Each field is a `quadcal.schema.param`: default, option, help, unit and range in one place, read by the CLI (its
options), by `check_fields` (range checks naming the option) and by run-file checks. The three share the push
options (quadcal.experiments.disturbances.PushParams, each command with its own default schedule) and `--speed`:
the forward speed in m/s, one value everywhere; run-mpc alone also takes `--lateral-speed` and `--yaw-rate` (the
beam walk follows the beam, and a CI-MPC reference is made for one forward speed). Checks that need the profile
(a gait, the wheels, a reference) are in `validate(profile)`.

This module imports no solver, simulator or kinematics library, so that building the commands' options
(`quadcal run-mpc --help`) stays light.
"""

from __future__ import annotations

from dataclasses import dataclass

from quadcal.cimpc.reference_library import POLICIES, check_params, load_reference, reference_name
from quadcal.errors import InputError
from quadcal.experiments.base import check_seed
from quadcal.experiments.disturbances import PushParams, push_param
from quadcal.experiments.timeline import Timeline
from quadcal.profile import Profile
from quadcal.schema import check_fields, param

TIMELINE = Timeline()
MPC_RATE_MAX_HZ = 10_000.0  # the fastest control tick a profile allows (control_dt_s ≥ 1e-4 s)
RUN_MAX_S = 600.0
BEAM_START_X_M = 0.36   # where the base starts along the beam (the trailing foot ≈ 0.33 m behind, on the beam)
BEAM_END_MARGIN_M = 0.45  # the walk ends this far before the beam's end (the leading foot is ≈ 0.35 m ahead)
CIMPC_HOLD_AFTER_REFERENCE_S = 2.0
CIMPC_DEFAULT_DURATION_S = {"trot": 10.0, "stand": 5.0}


def _wheels(help_text: str) -> bool:
    return param(True, "--no-wheels", help_text)


WALK_SPEED_M_S = 0.3  # the forward speed when none is given, for every gait but stand
STAND_GAIT = "stand"


@dataclass(frozen=True)
class RunMpcParams(PushParams):
    gait: str = param("trot", "--gait", "A gait of the profile: trot, stand, narrow-trot")
    speed_m_s: float | None = param(None, "--speed", "Commanded forward speed, yaw frame (default: WALK_SPEED_M_S; "
                                    "0 with --gait stand, which takes no other)", range=(-2.0, 2.0))
    lateral_speed_m_s: float = param(0.0, "--lateral-speed", "Commanded leftward speed, yaw frame", range=(-2.0, 2.0))
    yaw_rate_rad_s: float = param(0.0, "--yaw-rate", "Commanded yaw rate", range=(-2.0, 2.0))
    duration_s: float = param(10.0, "--duration", "Run length; longer than the stand", range=(TIMELINE.stand_s,
                              RUN_MAX_S), open_low=True)
    wheels: bool = _wheels("Same robot and module mass, wheels not used (the base MPC)")
    mpc_rate_hz: float | None = param(None, "--mpc-rate", "MPC solves per second (default: the profile's mpc.rate_hz)",
                                      range=(0.0, MPC_RATE_MAX_HZ), open_low=True)
    push_duration_s: float = push_param("duration_s", 0.05)
    push_at_s: float | None = push_param("at_s", 3.6)
    seed: int = 0  # --seed is every experiment's option (quadcal.cli.common)

    def __post_init__(self) -> None:
        check_fields(self)
        check_seed(self.seed)
        self.push.check_within(self.duration_s)
        moving = (self.speed_m_s or 0.0, self.lateral_speed_m_s, self.yaw_rate_rad_s)
        if self.gait == STAND_GAIT and any(moving):
            given = ", ".join(f"{name} {v:g}" for name, v in zip(("--speed", "--lateral-speed", "--yaw-rate"), moving)
                              if v)
            raise InputError(f"--gait {STAND_GAIT} stands still: give it no speed (got {given})")

    @property
    def velocity(self) -> tuple[float, float, float]:
        """The commanded (vx m/s, vy m/s, wz rad/s) in the yaw frame; no --speed: WALK_SPEED_M_S forward, or 0 with
        the stand gait."""
        vx = self.speed_m_s if self.speed_m_s is not None else (0.0 if self.gait == STAND_GAIT else WALK_SPEED_M_S)
        return vx, self.lateral_speed_m_s, self.yaw_rate_rad_s

    def validate(self, profile: Profile) -> None:
        if self.gait not in profile.gaits:
            raise InputError(f"--gait: '{self.gait}' is not in profile '{profile.name}' "
                             f"(known: {', '.join(sorted(profile.gaits))})")
        if self.wheels and not profile.has_wheels:
            raise InputError(f"profile '{profile.name}' has no wheel module: use --no-wheels or a1_rw")


@dataclass(frozen=True)
class BeamWalkParams(PushParams):
    speed_m_s: float = param(0.2, "--speed", "Forward speed", range=(0.0, 1.0), open_low=True)
    duration_s: float | None = param(None, "--duration", "Run length (default: long enough to cross the beam at "
                                     "--speed)", range=(1.0, RUN_MAX_S))
    wheels: bool = _wheels("Base MPC with the same narrow gait, wheels not used (baseline)")
    beam_width_m: float = param(0.06, "--beam-width", "Beam width", range=(0.01, 1.0))
    beam_length_m: float = param(3.0, "--beam-length", "Beam length", range=(1.0, 20.0))
    beam_height_m: float = param(0.3, "--beam-height", "Height of the beam top above the ground", range=(0.05, 2.0))
    push_at_s: float | None = push_param("at_s", None)
    push_every_s: tuple[float, float] | None = push_param("every_s", (1.0, 2.0))
    com_error_mm: float = param(0.0, "--com-error-mm", "Lateral CoM error in the controller's model; the simulated "
                                "robot is unchanged", range=(-50.0, 50.0))
    seed: int = 0  # --seed is every experiment's option (quadcal.cli.common)

    def __post_init__(self) -> None:
        check_fields(self)
        check_seed(self.seed)
        self.push.check_within(self.run_duration_s)

    @property
    def run_duration_s(self) -> float:
        """Default: long enough to cross at the commanded speed, plus the start and a margin."""
        if self.duration_s is not None:
            return self.duration_s
        walk_m = self.beam_length_m - BEAM_START_X_M - BEAM_END_MARGIN_M
        return TIMELINE.walk_start_s + walk_m / self.speed_m_s + 2.0

    def validate(self, profile: Profile) -> None:
        if self.wheels and not profile.has_wheels:
            raise InputError(f"profile '{profile.name}' has no wheel module: use --no-wheels or a1_rw")
        if "narrow-trot" not in profile.gaits:
            raise InputError(f"profile '{profile.name}' has no 'narrow-trot' gait")


@dataclass(frozen=True)
class RunCimpcParams(PushParams):
    policy: str = param("trot", "--policy", "The reference to track", choices=POLICIES)
    speed_m_s: float = param(0.0, "--speed", "Trot speed; a reference for it must exist (shipped: 0 and 0.2)",
                             range=(-0.5, 0.5))
    horizon: int = param(2, "--horizon", "Policy horizon", range=(1, 20), unit="knots of 0.05 s")
    duration_s: float | None = param(None, "--duration", "Run length; default 10 s for trot, 5 s for stand, the "
                                     "reference + 2 s otherwise", range=(0.1, RUN_MAX_S))
    push_frame: str = push_param("frame", "world")
    push_at_s: float | None = push_param("at_s", 2.0)
    reference: str | None = param(None, "--reference", "A stored reference (models/references) or a path to "
                                  ".npz + .json; default: the policy's", metavar="NAME|PATH")
    time_budget_ms: float = param(10.0, "--time-budget-ms", "Policy time budget; enforced on a robot, counted "
                                  "(budget_overruns) in simulation", range=(0.0, 1000.0), open_low=True)
    seed: int = 0  # --seed is every experiment's option (quadcal.cli.common)

    def __post_init__(self) -> None:
        check_fields(self)
        check_seed(self.seed)
        if self.speed_m_s != 0.0 and self.policy != "trot":
            raise InputError(f"--speed: only the trot has a speed, got {self.speed_m_s:g} m/s for {self.policy}")
        duration_s = self.duration_s or CIMPC_DEFAULT_DURATION_S.get(self.policy)
        if duration_s is not None:
            self.push.check_within(duration_s)

    @property
    def reference_ref(self) -> str:
        """The reference to load: --reference, else the policy's (and speed's) stored reference."""
        return self.reference or reference_name(self.policy, self.speed_m_s)

    def validate(self, profile: Profile) -> None:
        """The reference exists and was made for the profile's robot; a push falls within a run as long as it."""
        ref = load_reference(self.reference_ref)
        check_params(ref, profile)
        if self.duration_s is None and not ref.periodic:
            self.push.check_within(ref.n_knots * ref.dt_s + CIMPC_HOLD_AFTER_REFERENCE_S)
