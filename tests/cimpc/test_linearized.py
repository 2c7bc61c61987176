"""Structured (Schur-complement, batched) linearized solve against the dense eq. 3.28 system."""

import numpy as np

from quadcal.cimpc import interior_point as ip
from quadcal.cimpc.linearized import LCPOptions, dense_jacobian, dense_residual, linearize_knot
from quadcal.cimpc.reference import Reference

KAPPA = 1e-2
TIGHT = LCPOptions(kappa=KAPPA, residual_tol=1e-11, central_rel_tol=1e-9, max_iterations=60)


def _perturbed_theta(ref: Reference, knot: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    theta = ref.theta(knot)
    theta[:36] += 0.005 * rng.standard_normal(36)
    theta[36:] += rng.normal(0.0, 5.0, 12)
    return theta


def test_structured_solution_equals_dense_solve(trot: Reference) -> None:
    dyn = trot.dynamics()
    lin = trot.linearize()
    lay = dyn.layout
    knots = np.array([3, 7, 12])
    thetas = np.stack([_perturbed_theta(trot, k, int(k)) for k in knots])
    x0, z0 = lin.reference_start(knots, 1.0)
    batch = lin.solve(knots, thetas, x0, z0, TIGHT)
    assert batch.converged
    for i, k in enumerate(knots):
        knot = linearize_knot(dyn, trot.w[k], trot.theta(k))
        problem = ip.ComplementarityProblem(
            residual=lambda w, kappa: dense_residual(knot, dyn, w, thetas[i], kappa),
            jacobian=lambda w: dense_jacobian(knot, dyn, w),
            x_index=lay.x, z_index=lay.z, central_rows=lay.central_rows)
        dense = ip.solve(problem, dyn.initial_guess(trot.q[k], trot.q[k + 1]),
                         ip.IPOptions(kappa_target=KAPPA, residual_tol=1e-10, central_tol=1e-9 * KAPPA))
        assert dense.converged
        np.testing.assert_allclose(batch.q2[i], dense.w[lay.q2], atol=1e-9)
        np.testing.assert_allclose(batch.x[i], dense.w[lay.x], atol=1e-7)
        np.testing.assert_allclose(batch.z[i], dense.w[lay.z], atol=1e-7)


def test_structured_newton_step_equals_dense_step(trot: Reference) -> None:
    """One Newton step of the reduced system, lifted back, is the dense 66 × 66 Newton step."""
    dyn = trot.dynamics()
    lay = dyn.layout
    k = 5
    knot = linearize_knot(dyn, trot.w[k], trot.theta(k))
    theta = _perturbed_theta(trot, k, 1)
    rng = np.random.default_rng(2)
    w = np.concatenate([trot.q[k + 2], rng.uniform(0.5, 2.0, 2 * lay.n_pairs)])
    w[lay.q2] = knot.e_x @ w[lay.x] + knot.e_theta @ theta + knot.q_offset  # on the linear manifold
    r = dense_residual(knot, dyn, w, theta, KAPPA)
    dense_step = np.linalg.solve(dense_jacobian(knot, dyn, w), -r)
    x, z = w[lay.x], w[lay.z]
    r_z = z - knot.s_matrix @ x - knot.k_theta @ theta - knot.c_offset
    r_c = x * z - KAPPA
    dx = np.linalg.solve(np.diag(z / x) + knot.s_matrix, r_z - r_c / x)
    dz = knot.s_matrix @ dx - r_z
    dq = knot.e_x @ dx
    np.testing.assert_allclose(np.concatenate([dq, dx, dz]), dense_step, atol=1e-8 * (1 + np.abs(dense_step).max()))


def test_batched_sensitivities_match_finite_differences(trot: Reference) -> None:
    lin = trot.linearize()
    knots = np.array([2, 9])
    thetas = np.stack([_perturbed_theta(trot, k, 10 + int(k)) for k in knots])
    x0, z0 = lin.reference_start(knots, 1.0)
    base = lin.solve(knots, thetas, x0, z0, TIGHT)
    eps = 1e-6
    for k in range(thetas.shape[1]):
        plus, minus = thetas.copy(), thetas.copy()
        plus[:, k] += eps
        minus[:, k] -= eps
        sp = lin.solve(knots, plus, base.x, base.z, TIGHT)
        sm = lin.solve(knots, minus, base.x, base.z, TIGHT)
        np.testing.assert_allclose(base.dq2_dtheta[:, :, k], (sp.q2 - sm.q2) / (2 * eps), atol=1e-5)
        np.testing.assert_allclose(base.dslacks_dtheta[:, :, k], (sp.slacks - sm.slacks) / (2 * eps), atol=1e-3)


def test_tangent_prediction_starts_near_the_new_solution(trot: Reference) -> None:
    """x + ∂x/∂θ Δθ is first-order accurate (error ∝ |Δθ|², not |Δθ|), stays interior, and the solve
    from it needs fewer Newton iterations than from the old solution."""
    lin = trot.linearize()
    knots = np.array([2, 9])
    thetas = np.stack([_perturbed_theta(trot, k, 20 + int(k)) for k in knots])
    x0, z0 = lin.reference_start(knots, 1.0)
    window = lin.window(knots)
    base = window.solve(thetas, x0, z0, TIGHT)
    direction = np.random.default_rng(3).standard_normal(thetas.shape) * np.r_[np.full(36, 1e-3), np.full(12, 1.0)]
    errors = []
    for scale in (1.0, 0.5):
        target = window.solve(thetas + scale * direction, base.x, base.z, TIGHT)
        x_pred, z_pred = window.predict(base.x, base.z, base.dx_dtheta, scale * direction)
        assert np.all(x_pred > 0.0) and np.all(z_pred > 0.0)
        errors.append(np.abs(x_pred - target.x).max())
        assert errors[-1] < 0.1 * np.abs(base.x - target.x).max()
        from_prediction = window.solve(thetas + scale * direction, x_pred, z_pred, TIGHT)
        assert from_prediction.converged and from_prediction.iterations < target.iterations
    assert errors[1] < 0.35 * errors[0]  # halving Δθ cuts the error about fourfold


def test_central_path_start_for_a_knot_without_a_previous_solution(trot: Reference) -> None:
    lin = trot.linearize()
    central = lin.central_path(LCPOptions(kappa=KAPPA))
    assert central.converged
    np.testing.assert_allclose(central.x * central.z, KAPPA, rtol=2e-2)
    knots = np.array([4, 11])
    x_same, _ = lin.predict(knots, central, lin.theta_ref[knots])
    np.testing.assert_array_equal(x_same, central.x[knots])
    thetas = np.stack([_perturbed_theta(trot, k, 30 + int(k)) for k in knots])
    options = LCPOptions(kappa=KAPPA)
    from_prediction = lin.solve(knots, thetas, *lin.predict(knots, central, thetas), options)
    from_reference = lin.solve(knots, thetas, *lin.reference_start(knots, 1.0), options)
    assert from_prediction.converged and from_reference.converged
    assert from_prediction.iterations < from_reference.iterations
