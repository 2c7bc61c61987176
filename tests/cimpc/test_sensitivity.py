"""IFT sensitivities (eq. 3.27) of the smoothed step against finite differences of re-solves."""

import numpy as np

from quadcal.cimpc.dynamics import ContactDynamics
from quadcal.cimpc.model import CentroidalModel, N_Q
from quadcal.cimpc.surfaces import box_step, flat_ground

KAPPA = 1e-2
STAND = np.array([0.0, 0.0, 0.28, 0.02, -0.03, 0.1, 0.18, -0.13, 0.0, 0.18, 0.13, 0.01,
                  -0.18, -0.13, 0.002, -0.18, 0.13, 0.0])


def _check(dyn: ContactDynamics, q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> None:
    _, sens = dyn.step_with_sensitivities(q0, q1, u, KAPPA)
    theta = dyn.theta(q0, q1, u)
    eps = 1e-6
    columns = np.arange(0, theta.size, 3)  # every third datum: q0, q1 and u components alike
    fd = np.zeros((sens.dw_dtheta.shape[0], columns.size))
    for i, k in enumerate(columns):
        plus, minus = theta.copy(), theta.copy()
        plus[k] += eps
        minus[k] -= eps
        w_plus = dyn.step_with_sensitivities(plus[:N_Q], plus[N_Q:2 * N_Q], plus[2 * N_Q:], KAPPA)[0].w
        w_minus = dyn.step_with_sensitivities(minus[:N_Q], minus[N_Q:2 * N_Q], minus[2 * N_Q:], KAPPA)[0].w
        fd[:, i] = (w_plus - w_minus) / (2 * eps)
    ift = sens.dw_dtheta[:, columns]
    np.testing.assert_allclose(ift[:N_Q], fd[:N_Q], atol=1e-5 * (1 + np.abs(fd[:N_Q]).max()))
    np.testing.assert_allclose(ift, fd, atol=1e-4 * (1 + np.abs(fd).max()))


def test_sensitivities_standing_on_flat_ground() -> None:
    dyn = ContactDynamics(CentroidalModel(), flat_ground(), 0.05)
    u = np.tile([1.0, -2.0, 33.0], 4)
    q0 = STAND.copy()
    q0[6] -= 0.01
    _check(dyn, q0, STAND, u)


def test_sensitivities_near_the_box_edge() -> None:
    dyn = ContactDynamics(CentroidalModel(), box_step(), 0.05)
    q1 = STAND.copy()
    q1[6] = 0.245
    u = np.tile([2.0, 0.0, 30.0], 4)
    _check(dyn, q1, q1, u)
