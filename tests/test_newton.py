"""Newton's method: banded factorization, and the bandwidths of a CasADi Jacobian."""

import casadi as ca
import numpy as np

from rodocp._buffered import BufferedFunction
from rodocp.rod.newton import NewtonSolver


def bratu(n=60, lam=3.0):
    """Residual and Jacobian of the 1-D Bratu problem u'' + λ eʸ = 0 (tridiagonal J)."""
    h2 = (1.0 / (n + 1)) ** 2

    def residual(x):
        xp = np.concatenate([[0.0], x, [0.0]])
        return xp[:-2] - 2 * x + xp[2:] + h2 * lam * np.exp(x)

    def residual_jacobian(x):
        J = np.diag(-2 + h2 * lam * np.exp(x)) + np.eye(n, k=1) + np.eye(n, k=-1)
        return residual(x), J

    return residual, residual_jacobian


def test_banded_newton_takes_the_dense_newton_steps():
    residual, residual_jacobian = bratu()
    x0 = np.full(60, 0.5)
    results = [NewtonSolver(tol=1e-12, reuse=False, bandwidths=b).solve(
        x0, residual, residual_jacobian) for b in (None, (1, 1))]
    dense, band = results
    assert dense.converged and band.converged and dense.iterations == band.iterations
    np.testing.assert_allclose(band.x, dense.x, atol=1e-13)
    assert np.abs(residual(band.x)).max() <= 1e-12


def test_singular_banded_jacobian_ends_the_solve_without_raising():
    def residual_jacobian(x):
        return x + 1.0, np.zeros((30, 30))

    result = NewtonSolver(bandwidths=(1, 1)).solve(np.zeros(30), lambda x: x + 1.0,
                                                  residual_jacobian)
    assert not result.converged and result.jacobian_evaluations == 1


def test_bandwidths_of_a_casadi_jacobian():
    x = ca.SX.sym("x", 8)
    f = ca.vertcat(x[0] * x[2], *[x[i - 1] + x[i] ** 2 for i in range(1, 8)])
    jac = BufferedFunction(ca.Function("j", [x], [f, ca.jacobian(f, x)]))
    assert jac.bandwidths(1) == (1, 2)
