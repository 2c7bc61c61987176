"""The interior point on contact problems with known answers (a free foot point mass, a standing body)."""

import numpy as np

from quadcal.cimpc.dynamics import ContactDynamics
from quadcal.cimpc.model import CentroidalModel, foot_slice
from quadcal.cimpc.surfaces import flat_ground, wall

H = 0.05
MODEL = CentroidalModel()
M_FOOT = MODEL.params.foot_mass_kg
G = MODEL.params.gravity_m_s2
MU = MODEL.params.friction_coefficient
STAND = np.array([0.0, 0.0, 0.28, 0.0, 0.0, 0.0, 0.18, -0.13, 0.0, 0.18, 0.13, 0.0,
                  -0.18, -0.13, 0.0, -0.18, 0.13, 0.0])
FR = foot_slice(0)


def test_body_rests_on_four_feet() -> None:
    dyn = ContactDynamics(MODEL, flat_ground(), H)
    u = np.tile([0.0, 0.0, MODEL.params.body_mass_kg * G / 4], 4)
    sol = dyn.step(STAND, STAND, u)
    assert sol.result.converged
    np.testing.assert_allclose(sol.q2, STAND, atol=1e-8)
    np.testing.assert_allclose(sol.foot_contact_forces_world_n[:, 2], u[2] + M_FOOT * G, rtol=1e-7)
    np.testing.assert_allclose(sol.foot_contact_forces_world_n[:, :2], 0.0, atol=1e-6)


def test_free_foot_rests_on_ground() -> None:
    """With u_FR = 0 the FR foot is a lone point mass: it stays put and carries m_f g."""
    dyn = ContactDynamics(MODEL, flat_ground(), H)
    sol = dyn.step(STAND, STAND, np.zeros(12))
    np.testing.assert_allclose(sol.q2[FR], STAND[FR], atol=1e-8)
    np.testing.assert_allclose(sol.foot_contact_forces_world_n[0], [0.0, 0.0, M_FOOT * G], atol=1e-7)


def test_sliding_foot_decelerates_at_mu_g() -> None:
    dyn = ContactDynamics(MODEL, flat_ground(), H)
    v_x = 1.0
    q0 = STAND.copy()
    q0[FR.start] -= v_x * H
    sol = dyn.step(q0, STAND, np.zeros(12))
    v2 = (sol.q2[FR] - STAND[FR]) / H
    np.testing.assert_allclose(v2, [v_x - MU * G * H, 0.0, 0.0], atol=1e-7)
    np.testing.assert_allclose(sol.foot_contact_forces_world_n[0], [-MU * M_FOOT * G, 0.0, M_FOOT * G],
                               atol=1e-6)


def test_foot_stops_at_wall() -> None:
    """A foot sliding into the wall x ≤ 0.25 ends on the wall with zero normal velocity."""
    dyn = ContactDynamics(MODEL, wall(wall_x_m=0.25), H)
    q1 = STAND.copy()
    q1[FR.start] = 0.24
    q0 = q1.copy()
    q0[FR.start] -= 1.0 * H
    sol = dyn.step(q0, q1, np.zeros(12))
    assert abs(sol.q2[FR.start] - 0.25) < 1e-7
    assert abs(sol.q2[FR.start + 2]) < 1e-7
    v2_x = (0.25 - 0.24) / H
    total_push_x = sol.foot_contact_forces_world_n[0, 0]
    np.testing.assert_allclose(total_push_x, M_FOOT * (v2_x - 1.0) / H, atol=1e-6)
    wall_gamma = sol.w[dyn.layout.gamma][4]
    assert wall_gamma > 1.0
