"""BufferedFunction evaluates a CasADi Function on numpy buffers exactly as a direct call."""

import casadi as ca
import numpy as np
import pytest

from rodocp._buffered import BufferedFunction


def test_buffered_call_matches_direct_call_with_sparse_and_matrix_results():
    x, M = ca.SX.sym("x", 3), ca.SX.sym("M", 3, 2)
    J = ca.jacobian(ca.vertcat(x[0] * x[1], ca.sin(x[2]), x[0]), x)  # structurally sparse
    f = ca.Function("f", [x, M], [ca.mtimes(M.T, x), J, M * 2])
    assert not f.sparsity_out(1).is_dense()
    buffered = BufferedFunction(f)
    rng = np.random.default_rng(0)
    for _ in range(3):  # the buffers are reused: results must not alias
        a, B = rng.normal(size=3), rng.normal(size=(3, 2))
        got = buffered(a, B)
        for g, want in zip(got, f(a, B), strict=True):
            np.testing.assert_array_equal(g, want.full())
    first = buffered(np.ones(3), np.ones((3, 2)))[2]
    buffered(np.zeros(3), np.zeros((3, 2)))
    assert np.all(first == 2.0)
    with pytest.raises(TypeError):
        buffered(np.ones(3))


def test_sparse_arguments_are_read_at_their_structural_non_zeros():
    # a lower-triangular argument: the buffered call reads the dense array's triangle only
    A = ca.MX.sym("A", ca.Sparsity.lower(3))
    v = ca.MX.sym("v", 3)
    f = ca.Function("f", [A, v], [ca.mtimes(A, v)])
    L = np.tril(np.arange(1.0, 10.0).reshape(3, 3))
    junk = L + np.triu(np.full((3, 3), 100.0), 1)  # entries outside the structure are ignored
    got = BufferedFunction(f)(junk, np.array([1.0, -2.0, 0.5]))[0].ravel()
    np.testing.assert_allclose(got, L @ np.array([1.0, -2.0, 0.5]), rtol=1e-15)


def test_a_conic_by_name_takes_its_defaults_and_reports_its_stats():
    # min ½|x|² − x₀  s.t.  x₀ + x₁ ≥ 2: the bounds left out are CasADi's (±inf)
    qp = ca.conic("qp", "qpoases", {"h": ca.Sparsity.dense(2, 2), "a": ca.Sparsity.dense(1, 2)},
                  {"printLevel": "none", "error_on_fail": False})
    buffered = BufferedFunction(qp)
    sol = buffered.named(h=np.eye(2), g=np.array([-1.0, 0.0]), a=np.ones((1, 2)), lba=[2.0])
    np.testing.assert_allclose(sol["x"].ravel(), [1.5, 0.5], atol=1e-12)
    assert buffered.stats()["success"]
    with pytest.raises(TypeError, match="no free inputs"):
        buffered.named(hessian=np.eye(2))
