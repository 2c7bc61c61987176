"""The planar CoM from the probes of two bisection searches (thesis Algorithms 1 and 2).

Every probe tipped one way, which puts the CoM offset δ_xy on one side of its capture line in offset space
(quadcal.calibration.probe). The bisection drives the probes toward the line where the tipping changes sign;
each search's line estimate is the midway line between the tightest probe lines either side, uncertain by half
the distance between them. Judging by the measured lines rather than by the commanded offsets x_l, x_u keeps
the estimate honest when the stance lands a little differently from probe to probe. δ_xy is the intersection
of the two lines (FindIntersection), its uncertainty the largest displacement the half-widths allow.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quadcal.calibration.bisection import Bisection
from quadcal.calibration.lines import Line2D, blend, intersect
from quadcal.calibration.probe import ProbeState, capture_line
from quadcal.errors import SolverFailed
from quadcal.model.kinematics import RobotKinematics


@dataclass(frozen=True)
class Probe:
    """One two-leg probe: where the line was, which way the robot tipped (and how fast, `rate_rad_s`, after
    `waited_s` from the end of the lift), and the sensors at the end of the lift, from which its capture point
    is judged. `tilt_rad` ± `tilt_sigma_rad` is the evidence the side was decided on (all `tries` at this x_m
    together: quadcal.calibration.probe.GyroAtRest); `ambiguous` when even that stayed within the noise."""

    x_m: float
    com_positive: bool
    rate_rad_s: float
    waited_s: float
    caught: bool
    t_lift_s: float
    at_liftoff: ProbeState
    tilt_rad: float = 0.0
    tilt_sigma_rad: float = 0.0
    tries: int = 1
    ambiguous: bool = False


Z_DECISIVE = 3.0  # a side ≥ 3 σ from zero: wrong with p < 0.0014 under the noise model


@dataclass(frozen=True)
class Verdict:
    """A probe's side from its tries' tilts θ_k ± σ_k at one x_m (quadcal.calibration.probe.GyroAtRest): the
    tries are independent, so together they say Σθ_k ± √Σσ_k²; decisive when that is ≥ Z_DECISIVE σ from 0."""

    tilt_rad: float
    sigma_rad: float

    @staticmethod
    def of(tries: list[tuple[float, float]]) -> "Verdict":
        """From (θ_k, σ_k) of each try."""
        return Verdict(float(sum(t for t, _ in tries)), float(np.sqrt(sum(s * s for _, s in tries))))

    @property
    def com_positive(self) -> bool:
        return self.tilt_rad > 0.0

    @property
    def decisive(self) -> bool:
        return abs(self.tilt_rad) >= Z_DECISIVE * self.sigma_rad


def try_again(tries: list[tuple[float, float]], max_repeats: int) -> bool:
    """The repeat rule: another try at the same x_m while the verdict is not decisive and repeats are left."""
    return not Verdict.of(tries).decisive and len(tries) <= max_repeats


@dataclass
class LineSearch:
    name: str
    support: tuple[int, int]
    lifted: tuple[int, int]
    bisection: Bisection
    centre_m: float = 0.0  # the model's balance point, which the bounds are relative to
    probes: list[Probe] = field(default_factory=list)

    def record(self, probe: Probe) -> None:
        self.probes.append(probe)
        self.bisection.update(probe.com_positive)


def probe_line(probe: Probe, support: tuple[int, int], kin_nominal: RobotKinematics,
               com_offset_z_m: float = 0.0) -> Line2D:
    """The offset-space line of one probe (its capture point on the support line)."""
    return capture_line(kin_nominal, probe.at_liftoff, support, com_offset_z_m)


@dataclass(frozen=True)
class LineEstimate:
    """A support line in offset space: the midway line between the tightest probes either side, its
    half-width (how far apart they are) and whether they agree (the + probe on the + side of the − one)."""

    line: Line2D
    half_width_m: float
    consistent: bool


def line_estimate(search: LineSearch, kin_nominal: RobotKinematics, reference_m: np.ndarray,
                  com_offset_z_m: float = 0.0, n_probes: int | None = None) -> LineEstimate:
    """The line from the first n_probes probes (all by default), judged near the point `reference_m` (2,).

    Near r, a probe whose line lies at signed distance s_k from r and that tipped toward +n says
    ρ = n·(δ − r) > −s_k; one that tipped toward −n says ρ < −s_k. The tightest bound on each side gives the
    lines, and their tipping places the estimate between them; SolverFailed when every probe tipped the same way
    (the CoM is outside the search bounds).
    """
    probes = search.probes[:n_probes]
    pos = [(p, probe_line(p, search.support, kin_nominal, com_offset_z_m)) for p in probes if p.com_positive]
    neg = [(p, probe_line(p, search.support, kin_nominal, com_offset_z_m)) for p in probes if not p.com_positive]
    if not pos or not neg:
        side = "+" if pos else "-"
        end = search.bisection.initial_m[1 if pos else 0] - search.centre_m
        raise SolverFailed(f"line {search.name}: every probe tipped toward {side}n: the CoM lies beyond the "
                           f"search bound {end * 1e3:+.0f} mm; widen --bounds-mm")
    low_probe, low_line = max(pos, key=lambda pl: -pl[1].signed_distance_m(reference_m))
    high_probe, high_line = min(neg, key=lambda pl: -pl[1].signed_distance_m(reference_m))
    low, high = -low_line.signed_distance_m(reference_m), -high_line.signed_distance_m(reference_m)
    return LineEstimate(blend(low_line, high_line, _crossing_weight(low_probe, high_probe)), 0.5 * abs(high - low),
                        high >= low)


def _crossing_weight(positive: Probe, negative: Probe) -> float:
    """Where ξ = 0 between the two tightest probes, 0 at the + one and 1 at the − one.

    When both waited the full t_thres, the tipping rate then is ≈ λ ξ₀ e^{λt} (the growing mode of the
    pendulum), so ξ is interpolated linearly by it (regula falsi); otherwise halfway.
    """
    same_wait = abs(positive.waited_s - negative.waited_s) < 1e-3
    if same_wait and positive.rate_rad_s > 0 > negative.rate_rad_s:
        return positive.rate_rad_s / (positive.rate_rad_s - negative.rate_rad_s)
    return 0.5


def planar_offset(a: LineEstimate, b: LineEstimate) -> tuple[np.ndarray, float]:
    """(δ_xy (2,), worst-case planar uncertainty m) from two line estimates."""
    centre = intersect(a.line, b.line)
    worst = 0.0
    for sa in (-1.0, 1.0):
        for sb in (-1.0, 1.0):
            moved = intersect(a.line.shifted(sa * a.half_width_m * a.line.normal),
                              b.line.shifted(sb * b.half_width_m * b.line.normal))
            worst = max(worst, float(np.linalg.norm(moved - centre)))
    return centre, worst


def planar_box(a: LineEstimate, b: LineEstimate) -> tuple[np.ndarray, np.ndarray]:
    """(low (2,), high (2,)): the x-y box around the offsets the two lines' brackets allow (their four corners)."""
    corners = np.array([intersect(a.line.shifted(sa * a.half_width_m * a.line.normal),
                                  b.line.shifted(sb * b.half_width_m * b.line.normal))
                        for sa in (-1.0, 1.0) for sb in (-1.0, 1.0)])
    return corners.min(axis=0), corners.max(axis=0)


def solve_planar(searches: list[LineSearch], kin_nominal: RobotKinematics, com_offset_z_m: float = 0.0,
                 n_probes: int | None = None) -> tuple[np.ndarray, float, list[LineEstimate]]:
    """δ_xy, its uncertainty and the two lines; the lines are judged at the intersection (two passes)."""
    reference = np.zeros(2)
    for _ in range(2):
        lines = [line_estimate(s, kin_nominal, reference, com_offset_z_m, n_probes) for s in searches]
        reference, sigma = planar_offset(lines[0], lines[1])
    return reference, sigma, lines


def convergence_errors(searches: list[LineSearch], kin_nominal: RobotKinematics, delta_true_m: np.ndarray,
                       com_offset_z_m: float = 0.0) -> dict[str, list[float]]:
    """Errors against a known δ after each iteration (thesis Fig. 4.3): per line (perpendicular) and planar.

    After k probes of each line the estimate uses only those probes; NaN while a line has not yet been
    seen tipping both ways.
    """
    target = np.asarray(delta_true_m)[0:2]
    n = max(len(s.probes) for s in searches)
    out: dict[str, list[float]] = {s.name: [] for s in searches}
    out["planar"] = []
    for k in range(1, n + 1):
        for s in searches:
            try:
                est = line_estimate(s, kin_nominal, target, com_offset_z_m, k)
                out[s.name].append(abs(est.line.signed_distance_m(target)))
            except SolverFailed:
                out[s.name].append(float("nan"))
        try:
            dxy, _, _ = solve_planar(searches, kin_nominal, com_offset_z_m, k)
            out["planar"].append(float(np.linalg.norm(dxy - target)))
        except SolverFailed:
            out["planar"].append(float("nan"))
    return out
