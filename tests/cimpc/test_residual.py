"""Residual Jacobians of eq. 3.10–3.16 against central finite differences."""

import numpy as np
import pytest

from quadcal.cimpc.dynamics import ContactDynamics
from quadcal.cimpc.model import CentroidalModel, N_Q
from quadcal.cimpc.residual import N_THETA
from quadcal.cimpc.surfaces import box_step, flat_ground, wall

ENVIRONMENTS = {"flat": flat_ground, "box": box_step, "wall": wall}


def _random_point(dynamics: ContactDynamics, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = np.array([0.0, 0.0, 0.28, 0.1, -0.2, 0.3, 0.18, -0.13, 0.0, 0.24, 0.13, 0.0,
                  -0.18, -0.13, 0.0, -0.18, 0.13, 0.02])
    w = rng.uniform(0.1, 2.0, dynamics.layout.n_w)
    w[:N_Q] = q + 0.02 * rng.standard_normal(N_Q)
    theta = np.concatenate([q + 0.02 * rng.standard_normal(N_Q), q + 0.02 * rng.standard_normal(N_Q),
                            rng.normal(0.0, 20.0, 12)])
    return w, theta


def _central_difference(f, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    return np.stack([(f(x + eps * e) - f(x - eps * e)) / (2 * eps) for e in np.eye(x.size)], axis=1)


@pytest.mark.parametrize("name", sorted(ENVIRONMENTS))
def test_jacobians_match_finite_differences(name: str) -> None:
    dyn = ContactDynamics(CentroidalModel(), ENVIRONMENTS[name](), 0.05)
    res = dyn.residual
    for seed in range(3):
        w, theta = _random_point(dyn, seed)
        jw_fd = _central_difference(lambda v: res.residual(v, theta, 0.1), w)
        jt_fd = _central_difference(lambda v: res.residual(w, v, 0.1), theta)
        scale = 1.0 + np.abs(jw_fd).max()
        assert np.abs(res.jacobian_w(w, theta) - jw_fd).max() < 1e-7 * scale
        assert np.abs(res.jacobian_theta(w, theta) - jt_fd).max() < 1e-7 * scale


def test_unknown_count_is_66_for_four_contacts() -> None:
    dyn = ContactDynamics(CentroidalModel(), flat_ground(), 0.05)
    assert dyn.layout.n_w == 66
    assert N_THETA == 48
