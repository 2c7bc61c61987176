"""The lateral CoM-error observer on a line support: it recovers a constant CoM error from the momentum about the
line, and contact moments that the model knows are not mistaken for one."""

from __future__ import annotations

import numpy as np

from quadcal.control.line_com_observer import GRAVITY_M_S2, LineComObserver, LineSupportState

MASS_KG, INERTIA_XX, FOOT_RADIUS_M, DT_S = 15.0, 0.2, 0.02, 0.001


def _run(bias_m: float, feet_y_m: float, seconds: float) -> LineComObserver:
    """A robot held still over the line (ω = v = 0) while its believed CoM moves sideways; only the roll wheel
    takes up the torque, so ρ_x integrates the true L̇ = −m g (y + b − y_l) + Σ (y_i − y_l) f_z,i."""
    obs = LineComObserver(MASS_KG, INERTIA_XX, 0.0, FOOT_RADIUS_M, bandwidth_rad_s=15.0)
    weight = MASS_KG * GRAVITY_M_S2
    feet = np.array([[0.18, feet_y_m, 0.02], [-0.18, feet_y_m, 0.02]])
    fz = np.full(2, weight / 2)
    rho = 0.0
    for k in range(int(seconds / DT_S)):
        y = 0.004 * np.sin(3.0 * k * DT_S)  # the model's CoM wanders ±4 mm
        s = LineSupportState(model_com_world_m=np.array([0.0, y, 0.3]), com_vel_world_m_s=np.zeros(3),
                             ang_vel_world_rad_s=np.zeros(3), roll_momentum_nms=rho, stance_feet_world_m=feet,
                             stance_fz_n=fz)
        obs.update(s, DT_S)
        rho += DT_S * (-weight * (y + bias_m) + float(feet[:, 1] @ fz))
    return obs


def test_observer_recovers_a_constant_com_error() -> None:
    obs = _run(bias_m=-0.01, feet_y_m=0.0, seconds=1.5)
    assert abs(obs.bias_y_m + 0.01) < 2e-4


def test_known_contact_moments_are_not_taken_for_a_com_error() -> None:
    """Feet 5 mm beside the line give a moment the model accounts for; the estimate stays at the true zero."""
    obs = _run(bias_m=0.0, feet_y_m=0.005, seconds=1.5)
    assert abs(obs.bias_y_m) < 2e-4


def test_momentum_about_the_line_counts_wheel_body_and_lateral_motion() -> None:
    """L = ρ_x + I_xx ω_x − m h v_y, with h measured from the contact points a foot radius below the centres."""
    obs = LineComObserver(MASS_KG, INERTIA_XX, 0.0, FOOT_RADIUS_M, bandwidth_rad_s=15.0)
    s = LineSupportState(model_com_world_m=np.array([0.0, 0.0, 0.32]), com_vel_world_m_s=np.array([0.0, 0.1, 0.0]),
                         ang_vel_world_rad_s=np.array([0.5, 0.0, 0.0]), roll_momentum_nms=0.1,
                         stance_feet_world_m=np.zeros((2, 3)), stance_fz_n=np.zeros(2))
    line_z = -FOOT_RADIUS_M
    assert np.isclose(obs.momentum_about_line_nms(s, line_z), 0.1 + INERTIA_XX * 0.5 - MASS_KG * 0.34 * 0.1)
