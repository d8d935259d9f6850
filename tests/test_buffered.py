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
