"""Calling a CasADi Function on preallocated numpy buffers (``Function.buffer``).

Passing numpy arrays to a CasADi Function and converting the DM results back costs more than
the compiled code itself for the small, frequent calls of a time step: a sparse 78 × 78
Jacobian's ``DM.full()`` took 0.37 ms against 0.24 ms for computing it (2-segment model), and a
1008 × 6 dense result 0.45 ms. Here the arguments are copied into fixed buffers, the function
writes its non-zeros into fixed buffers, and sparse results are scattered into dense arrays by
precomputed indices (and sparse arguments gathered from dense arrays by the same means).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["BufferedFunction", "newton_functions"]


class BufferedFunction:
    """``f(*args)`` for a CasADi Function with numpy in and dense numpy out.

    Parameters
    ----------
    function
        The CasADi Function (compiled or not).
    *bound
        Values of its last inputs, fixed once (e.g. a robot's parameter vector): calls then
        pass only the inputs before them.

    Notes
    -----
    Results are fresh arrays (safe to keep). Matrix arguments are read column-major, as CasADi
    stores them: pass ``a`` for a dense (n, m) argument as a numpy array of that shape. A
    sparse argument is passed as its dense (n, m) array; only its structural non-zeros are
    read.
    """

    def __init__(self, function: ca.Function, *bound):
        self.function = f = function
        self._gather = []
        for i in range(f.n_in()):
            sp = f.sparsity_in(i)
            self._gather.append(None if sp.is_dense() else
                                (np.asarray(sp.row()), np.asarray(sp.get_col())))
        self._in = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self._out = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        self._scatter = []
        for i in range(f.n_out()):
            sp = f.sparsity_out(i)
            rows, cols = np.asarray(sp.row()), np.asarray(sp.get_col())
            self._scatter.append((sp.size(), None if sp.is_dense() else (rows, cols)))
        self._buffer, self._eval = f.buffer()
        for i, a in enumerate(self._in):
            self._buffer.set_arg(i, memoryview(a))
        for i, a in enumerate(self._out):
            self._buffer.set_res(i, memoryview(a))
        self._free = f.n_in() - len(bound)
        for i, value in enumerate(bound, start=self._free):
            value = self._nonzeros(i, value)
            if value.size != self._in[i].size:
                raise ValueError(f"{f.name()}: a bound input of size {value.size}, "
                                 f"expected {self._in[i].size}")
            self._in[i][:] = value

    def _nonzeros(self, i: int, a) -> np.ndarray:
        """Argument ``i``'s non-zeros in CasADi's (column-major) order."""
        if self._gather[i] is None:
            return np.asarray(a, float).ravel(order="F")
        rows, cols = self._gather[i]
        return np.asarray(a, float).reshape(self.function.size_in(i))[rows, cols]

    def named(self, **arguments) -> dict[str, np.ndarray]:
        """Call with arguments by name, the others at the function's defaults (``default_in``;
        a conic's bounds: ±inf); the results by name."""
        f = self.function
        unknown = set(arguments) - set(f.name_in()[:self._free])
        if unknown:
            raise TypeError(f"{f.name()}: no free inputs {sorted(unknown)}")
        for i, name in enumerate(f.name_in()[:self._free]):
            if name in arguments:
                self._in[i][:] = self._nonzeros(i, arguments[name])
            else:
                self._in[i][:] = f.default_in(i)
        return dict(zip(f.name_out(), self._evaluate(), strict=True))

    def stats(self) -> dict:
        """The statistics of the last call (``Function.stats`` of the buffer's memory)."""
        return self._buffer.stats()

    def bandwidths(self, i: int) -> tuple[int, int]:
        """Structural (lower, upper) bandwidths of output ``i`` (a square matrix)."""
        sp = self.function.sparsity_out(i)
        offsets = np.asarray(sp.row()) - np.asarray(sp.get_col())
        return (max(0, int(offsets.max(initial=0))), max(0, -int(offsets.min(initial=0))))

    def __call__(self, *args) -> list[np.ndarray]:
        if len(args) != self._free:
            raise TypeError(f"{self.function.name()} takes {self._free} arguments, "
                            f"got {len(args)}")
        for i, a in enumerate(args):
            self._in[i][:] = self._nonzeros(i, a)
        return self._evaluate()

    def _evaluate(self) -> list[np.ndarray]:
        self._eval()
        results = []
        for out, (shape, nz) in zip(self._out, self._scatter, strict=True):
            if nz is None:
                results.append(out.reshape(shape, order="F").copy())
            else:
                dense = np.zeros(shape)
                dense[nz] = out
                results.append(dense)
        return results


def newton_functions(residual: BufferedFunction, residual_jacobian: BufferedFunction,
                     *params) -> tuple:
    """``x ↦ F`` and ``x ↦ (F, ∂F/∂x)`` (numpy) of residual functions ``(x, *params)``, as
    :class:`~rodocp.rod.newton.NewtonSolver` takes them; ``params`` are converted once."""
    params = tuple(np.asarray(p, float) for p in params)

    def f(x):
        return residual(x, *params)[0].ravel()

    def f_jac(x):
        F, J = residual_jacobian(x, *params)
        return F.ravel(), J

    return f, f_jac
