"""The planar CoM from the probes of two bisection searches (thesis Algorithms 1 and 2).

Each search ends with an interval [x_l, x_u] whose two ends were probed with opposite tilts, so the CoM offset
δ_xy lies between their offset-space lines (quadcal.calibration.probe). The line estimate is the midway blend of
the two, uncertain by half the distance between them; δ_xy is the intersection of the two lines' estimates,
and its uncertainty the largest displacement that perpendicular errors within those half-widths can cause.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quadcal.calibration.bisection import Bisection
from quadcal.calibration.lines import Line2D, blend, intersect
from quadcal.calibration.probe import offset_line, tilt_rotation
from quadcal.calibration.stance import FOOT_RADIUS_M
from quadcal.errors import SolverFailed
from quadcal.model.kinematics import RobotKinematics

GRAVITY_M_S2 = 9.81


@dataclass(frozen=True)
class Probe:
    """One two-leg probe: where the line was, which way it tipped, and the state at the end of the lift
    (joints, orientation, rate of tipping) from which its capture point is judged."""

    x_m: float
    tilt_rad: float
    com_positive: bool
    caught: bool
    t_lift_s: float
    q_joint_rad: np.ndarray
    quat_wxyz: np.ndarray
    drop_rate_rad_s: float


@dataclass
class LineSearch:
    name: str
    support: tuple[int, int]
    lifted: tuple[int, int]
    bisection: Bisection
    probes: list[Probe] = field(default_factory=list)

    def record(self, probe: Probe) -> None:
        self.probes.append(probe)
        self.bisection.update(probe.com_positive)

    def probe_at(self, x_m: float) -> Probe | None:
        return next((p for p in self.probes if p.x_m == x_m), None)


def probe_line(probe: Probe, support: tuple[int, int], kin_nominal: RobotKinematics,
               com_offset_z_m: float = 0.0) -> Line2D:
    """The offset-space line of one probe, from its measured stance and orientation."""
    q = probe.q_joint_rad
    feet = kin_nominal.foot_positions_base(q)
    com = kin_nominal.com_base(q)
    height, lam = pendulum(kin_nominal, q, feet, support, com)
    return offset_line(feet, support, com, tilt_rotation(probe.quat_wxyz), height * probe.drop_rate_rad_s / lam,
                       com_offset_z_m)


def pendulum(kin: RobotKinematics, q_joint_rad: np.ndarray, feet_base_m: np.ndarray, support: tuple[int, int],
             com_base_m: np.ndarray) -> tuple[float, float]:
    """(h, λ): CoM height above the support contacts and λ = sqrt(m g h / I_line), I_line = e I_c e + m h²."""
    a, b = feet_base_m[support[0]], feet_base_m[support[1]]
    height = float(com_base_m[2] - 0.5 * (a[2] + b[2]) + FOOT_RADIUS_M)
    e = (b - a) / np.linalg.norm(b - a)
    i_line = float(e @ kin.composite_inertia_base(q_joint_rad) @ e) + kin.mass_kg * height ** 2
    return height, float(np.sqrt(kin.mass_kg * GRAVITY_M_S2 * height / i_line))


def line_estimate(search: LineSearch, kin_nominal: RobotKinematics,
                  com_offset_z_m: float = 0.0) -> tuple[Line2D, float]:
    """(line, half-width m) at the middle of the final interval; SolverFailed if the CoM is outside the bounds."""
    bis = search.bisection
    end = bis.unprobed_end()
    if end is not None:
        raise SolverFailed(f"line {search.name}: the CoM lies beyond the search bound {end * 1e3:+.0f} mm; "
                           "widen --bounds-mm")
    low = probe_line(search.probe_at(bis.lower_m), search.support, kin_nominal, com_offset_z_m)
    high = probe_line(search.probe_at(bis.upper_m), search.support, kin_nominal, com_offset_z_m)
    mid = blend(low, high)
    half_width = 0.5 * abs(mid.signed_distance_m(high.point_m) - mid.signed_distance_m(low.point_m))
    return mid, half_width


def planar_offset(a: tuple[Line2D, float], b: tuple[Line2D, float]) -> tuple[np.ndarray, float]:
    """(δ_xy (2,), worst-case planar uncertainty m) from two line estimates."""
    (line_a, wa), (line_b, wb) = a, b
    centre = intersect(line_a, line_b)
    worst = 0.0
    for sa in (-1.0, 1.0):
        for sb in (-1.0, 1.0):
            moved = intersect(line_a.shifted(sa * wa * line_a.normal), line_b.shifted(sb * wb * line_b.normal))
            worst = max(worst, float(np.linalg.norm(moved - centre)))
    return centre, worst


def iteration_lines(search: LineSearch, kin_nominal: RobotKinematics, com_offset_z_m: float = 0.0) -> list[Line2D]:
    """Line estimates after probes 1..n: the next probe's line (the next midpoint), then the final one."""
    lines = [probe_line(p, search.support, kin_nominal, com_offset_z_m) for p in search.probes[1:]]
    return lines + [line_estimate(search, kin_nominal, com_offset_z_m)[0]]
