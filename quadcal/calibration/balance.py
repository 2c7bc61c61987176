"""Balance on two diagonal feet with a believed CoM (thesis §4.4.2): the check that a CoM estimate is right.

The robot pivots about its support line. θ is how far the line's +n side has dropped (IMU), θ̇ = ω·e_θ with
e_θ = ẑ × n (base frame). The believed CoM c = c_nom(q) + δ sits at d = n·(c − p_a) beside the line and h above
the contacts, so it is over the line at θ_eq = −atan(d/h) (quadcal.calibration.probe.com_beside_line). With
I_p = e_θᵀ I_c e_θ + m h² the inertia about the line, the angular momentum about it obeys L̇ = m g d.

With the reaction wheels: I_p θ̈ = m g h (θ − θ_eq) + u, ḣ_w = −u, u the wheels' torque on the body
about e_θ, h_w = Σ J_i ω_i (a_i·e_θ) their momentum; an LQR on x = (θ − θ_eq, θ̇, h_w), spread over the wheels
as τ_i = −u J_i (a_i·e_θ) / Σ_j J_j (a_j·e_θ)². If the true CoM is e beside the believed one, the robot can
only rest where u = 0 needs a steady wheel momentum h_w = K_θ e / (K_h h): the wheels saturate — and the robot
falls onto its lifted feet — once |e| exceeds h·h_max·K_h/K_θ (`tolerance_m`, ≈ 6 mm on the A1 with the module).

Legs only (bare A1) is not offered: on two point feet, shifting the body by s moves the CoM x_c with
ẍ_c = (m g h / I_p) x_c + (β I_c / I_p) s̈ (β: CoM shift per body shift), and β I_c / I_p ≈ 0.03 on the A1, so
the legs' whole reach buys about a millimetre of correction.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quadcal.robot import Command, SensorState
from quadcal.calibration.probe import balance_offset, com_beside_line, drop_toward_rad
from quadcal.calibration.stance import StanceKinematics
from quadcal.calibration.stance_control import StanceController
from quadcal.model.kinematics import RobotKinematics
from quadcal.profile import Profile
from quadcal.units import RAD_S_TO_RPM
from quadcal.constants import GRAVITY_M_S2

FALLEN_RAD = 0.08            # |θ − θ_eq| beyond this: the balance is lost (the lifted feet catch the robot)
LQR_SCALE = {"theta_rad": 0.01, "theta_rate_rad_s": 0.1, "momentum_nms": 0.2, "torque_nm": 3.0}


@dataclass(frozen=True)
class BalanceInfo:
    """One tick of the balance: the LQR's state (θ − θ_eq, θ̇, h_w) and its torque u about e_θ."""

    theta_err_rad: float
    theta_rate_rad_s: float
    momentum_nms: float
    torque_nm: float


@dataclass
class BalanceResult:
    held_s: float
    held: bool
    tolerance_m: float
    wheel_speed_max_rpm: float
    log: dict[str, list[float]] = field(default_factory=dict)

    def plot(self, path: Path) -> Path:
        from quadcal.calibration.plots import balance_plot

        return balance_plot(self.log, path)


def _lqr(a: np.ndarray, b: np.ndarray, state_scale: list[float], input_scale: float) -> np.ndarray:
    from scipy.linalg import solve_continuous_are

    q = np.diag(np.asarray(state_scale) ** -2.0)
    r = np.array([[input_scale ** -2.0]])
    p = solve_continuous_are(a, b, q, r)
    return (b.T @ p / r[0, 0]).ravel()


class WheelBalance:
    """Reaction-wheel balance about a diagonal support line (profiles with a wheel module). A Controller
    (quadcal.control.controller): `set_line` fixes the line and the gains, `reset` starts the clocks, and
    `compute` has the legs follow their controller's target (`legs.set_target`) while the wheels balance."""

    def __init__(self, profile: Profile, kin_nominal: RobotKinematics, stance: StanceKinematics,
                 legs: StanceController):
        self.kin = kin_nominal
        self.stance = stance
        self.legs = legs
        self.axes = np.array([w.axis_in_base for w in profile.wheels])
        self.spin_kgm2 = np.array([w.spin_inertia_kgm2 for w in profile.wheels])
        self.tau_max_nm = np.array([w.torque_max_nm for w in profile.wheels])
        self.speed_max_rad_s = np.array([w.speed_max_rad_s for w in profile.wheels])
        self.log: dict[str, list[float]] = {k: [] for k in ("t", "theta_err", "momentum", "torque")}

    def stance_for(self, offset_m: np.ndarray, support: tuple[int, int], lifted: tuple[int, int],
                   lift_height_m: float) -> tuple[np.ndarray, np.ndarray]:
        """(four-foot, lifted) joint angles with the believed CoM over the support line, body level."""
        _, q_four, q_lift = balance_offset(self.stance, offset_m, support, lifted, lift_height_m)
        return q_four, q_lift

    def set_line(self, offset_m: np.ndarray, support: tuple[int, int], q_lift: np.ndarray) -> None:
        """Fix the line and the gains for the believed CoM offset and the lifted stance."""
        self.offset_m, self.support = offset_m, support
        _, h, self.normal = com_beside_line(self.kin, q_lift, offset_m, support)
        self.e_theta = np.array([-self.normal[1], self.normal[0], 0.0])  # ẑ × n
        e, m = self.e_theta, self.kin.mass_kg
        i_p = float(e @ self.kin.composite_inertia_base(q_lift) @ e) + m * h * h
        a = np.array([[0.0, 1.0, 0.0], [m * GRAVITY_M_S2 * h / i_p, 0.0, 0.0], [0.0, 0.0, 0.0]])
        b = np.array([[0.0], [1.0 / i_p], [-1.0]])
        s = LQR_SCALE
        self.gain = _lqr(a, b, [s["theta_rad"], s["theta_rate_rad_s"], s["momentum_nms"]], s["torque_nm"])
        self.share = self.axes @ e
        self.weights = self.spin_kgm2 * self.share / float(self.spin_kgm2 @ self.share ** 2)
        active = np.abs(self.share) > 1e-9
        # ω_i ∝ (a_i·e_θ) under this split: the first wheel at its speed limit bounds h_w.
        h_max = float(np.min(self.speed_max_rad_s[active] / np.abs(self.share[active]))
                      * (self.spin_kgm2 @ self.share ** 2))
        self.tolerance_m = h * h_max * self.gain[2] / self.gain[0]

    def reset(self, state: SensorState) -> None:
        """The balance acts from now (the lift is about to begin): clocks, fall and top speed start here."""
        self.t0_s = self.t_log0_s = state.t_s
        self.fallen_at_s: float | None = None
        self.speed_max_seen = 0.0

    def begin_hold(self, state: SensorState) -> None:
        """Start the clock of the balance proper (the lift is over)."""
        self.t0_s = state.t_s

    def compute(self, state: SensorState, t_s: float) -> tuple[Command, BalanceInfo]:
        """The legs follow their target; the wheels balance."""
        d, h, _ = com_beside_line(self.kin, state.q_joint_rad, self.offset_m, self.support)
        theta_err = drop_toward_rad(state.imu_quat_wxyz, self.normal) + float(np.arctan2(d, h))
        rate = float(state.imu_gyro_rad_s @ self.e_theta)
        momentum = float(self.spin_kgm2 * state.wheel_speed_rad_s @ self.share)
        u = -float(self.gain @ np.array([theta_err, rate, momentum]))
        cmd, _ = self.legs.compute(state, t_s)
        cmd.tau_wheel_nm = np.clip(-u * self.weights, -self.tau_max_nm, self.tau_max_nm)
        if abs(theta_err) > FALLEN_RAD and self.fallen_at_s is None:
            self.fallen_at_s = t_s
        self.speed_max_seen = max(self.speed_max_seen, float(np.max(np.abs(state.wheel_speed_rad_s))))
        for key, value in (("t", t_s - self.t_log0_s), ("theta_err", theta_err), ("momentum", momentum),
                           ("torque", u)):
            self.log[key].append(value)
        return cmd, BalanceInfo(theta_err, rate, momentum, u)

    def finished(self, state: SensorState, duration_s: float) -> bool:
        return self.fallen_at_s is not None or state.t_s - self.t0_s >= duration_s

    def result(self, state: SensorState) -> BalanceResult:
        end = self.fallen_at_s if self.fallen_at_s is not None else state.t_s
        return BalanceResult(held_s=max(end - self.t0_s, 0.0), held=self.fallen_at_s is None,
                             tolerance_m=self.tolerance_m, wheel_speed_max_rpm=self.speed_max_seen * RAD_S_TO_RPM,
                             log=self.log)
