"""Newton's method with Jacobian reuse (chord steps), backtracking and honest convergence checks.

CasADi's own rootfinders can report success on a diverged (NaN) iterate, so this loop checks
the residual itself after every step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

Residual = Callable[[np.ndarray], np.ndarray]
ResidualJacobian = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass
class NewtonResult:
    """Outcome of one Newton solve."""

    x: np.ndarray
    """Last iterate (the solution when ``converged``)."""
    converged: bool
    """Whether max |F| ≤ tol was reached."""
    residual: float
    """max |F| at ``x``."""
    iterations: int
    """Newton (or chord) steps taken."""
    jacobian_evaluations: int
    """Fresh Jacobians evaluated and factorized."""


class NewtonSolver:
    """Damped Newton iteration that keeps (and Broyden-updates) its last inverse Jacobian.

    A reused inverse Jacobian H is kept as long as each quasi-Newton step x ← x − H F reduces
    the residual by at least ``chord_contraction``; after every accepted step H receives a
    "good" Broyden rank-one update, so reuse converges superlinearly instead of linearly. When a
    step does not contract enough, a fresh Jacobian is computed at the current iterate and a
    full, backtracked Newton step is taken.

    Parameters
    ----------
    tol
        Convergence tolerance on max |F|.
    max_iter
        Maximum number of steps per solve.
    reuse
        Reuse the factorized Jacobian across iterations and across solves.
    chord_contraction
        Required residual ratio for accepting a quasi-Newton step.
    broyden
        Apply Broyden updates to the reused inverse Jacobian.
    max_uphill
        Non-monotone steps allowed per solve when backtracking finds no descent.
    bandwidths
        (lower, upper) bandwidths of the Jacobian when it is banded (a multiple-shooting
        Jacobian is): it is then factorized by LAPACK's banded LU (``gbtrf``), an order of
        magnitude cheaper than the dense one (used when kl + ku ≤ n/3). None: dense.

    A solve also counts as converged when the exact Newton step is below rounding (relative
    1e-12 of max |x|, or 1e-10 of each |x_i| where max |F| ≤ 1000·tol) and max |F| ≤ 1000·tol:
    the residual's floor on ill-conditioned steps.
    """

    def __init__(self, *, tol: float = 1e-9, max_iter: int = 30, reuse: bool = True,
                 chord_contraction: float = 0.3, broyden: bool = False, max_uphill: int = 0,
                 bandwidths: tuple[int, int] | None = None):
        self.tol, self.max_iter, self.reuse = tol, max_iter, reuse
        self.bandwidths = bandwidths
        self._band_index: tuple | None = None
        self.max_uphill = max_uphill
        self.chord_contraction, self.broyden = chord_contraction, broyden
        # the stored Jacobian: LU factors, or (Broyden) an explicit inverse to update
        self._lu: tuple | None = None
        self._H: np.ndarray | None = None

    def forget_jacobian(self) -> None:
        """Drop the stored Jacobian (e.g. after a change of parameters)."""
        self._lu = self._H = None

    def _factorize(self, J: np.ndarray) -> tuple:
        """LU factors of J (banded when ``bandwidths`` is set); LinAlgError if singular."""
        n = J.shape[0]
        if self.bandwidths is None or sum(self.bandwidths) > n // 3:  # too wide to pay off
            return ("dense", *dense_lu(J))
        kl, ku = self.bandwidths
        if self._band_index is None or self._band_index[0] != n:
            d = np.arange(-ku, kl + 1)[:, None]  # row − column of each stored diagonal
            cols = np.broadcast_to(np.arange(n), (d.size, n))
            rows = cols + d
            keep = (rows >= 0) & (rows < n)
            self._band_index = (n, (kl + ku + d + 0 * cols)[keep], cols[keep], rows[keep])
        _, ab_rows, cols, rows = self._band_index
        ab = np.zeros((2 * kl + ku + 1, n))
        ab[ab_rows, cols] = J[rows, cols]
        lu, piv, info = lapack.dgbtrf(ab, kl, ku, overwrite_ab=True)
        if info != 0:
            raise np.linalg.LinAlgError(f"banded LU failed (info {info})")
        return ("band", lu, piv)

    def _solve_factored(self, lu: tuple, F: np.ndarray) -> np.ndarray:
        if lu[0] == "dense":
            return dense_solve(lu[1], lu[2], F)
        kl, ku = self.bandwidths
        x, _ = lapack.dgbtrs(lu[1], kl, ku, F, lu[2])
        return x

    def _newton_step(self, F: np.ndarray) -> np.ndarray:
        if self._H is not None:
            return self._H @ F
        return self._solve_factored(self._lu, F)

    def _update(self, dx: np.ndarray, dF: np.ndarray) -> None:
        if not self.broyden or self._H is None:
            return
        Hy = self._H @ dF
        denom = float(dx @ Hy)
        if abs(denom) > 1e-300 and np.isfinite(denom):
            self._H += np.outer(dx - Hy, dx @ self._H) / denom

    def solve(self, x0: np.ndarray, residual: Residual, residual_jacobian: ResidualJacobian,
              F0: np.ndarray | None = None, scale: np.ndarray | None = None,
              merit_scale: np.ndarray | None = None) -> NewtonResult:
        """Solve F(x) = 0 from ``x0`` (``F0``: F(x0) when the caller has it already).

        ``scale``: per-row scales of F (≥ 1) for rows whose quantities are large: the
        convergence test is max |F_i| / scale_i ≤ tol (their rounding floor is above tol),
        and the backtracking merit ½ Σ (F_i / scale_i)², for which the Newton direction is a
        descent direction as well (unscaled, the largest rows decide every step length).
        ``merit_scale`` (default ``scale``): other scales for the merit alone, e.g. to keep
        rows of a subsystem that feeds nothing back from shortening every step."""
        x = np.array(x0, dtype=float)
        F = residual(x) if F0 is None else np.asarray(F0, dtype=float)

        def _norm(F):
            return max_norm(F if scale is None else F / scale)

        weights = scale if merit_scale is None else merit_scale

        def _merit(F):
            return _half_square(F if weights is None else F / weights)

        norm = _norm(F)
        iters = jacs = uphill = 0
        fresh = roundoff = False
        if not self.reuse:
            self.forget_jacobian()
        while norm > self.tol and iters < self.max_iter:
            iters += 1
            if self._lu is not None and not fresh:
                x_try = x - self._newton_step(F)
                F_try = residual(x_try)
                n_try = _norm(F_try)
                if n_try < self.chord_contraction * norm:
                    self._update(x_try - x, F_try - F)
                    x, F, norm = x_try, F_try, n_try
                    continue
            F, J = residual_jacobian(x)
            jacs += 1
            if not np.all(np.isfinite(J)):
                break
            try:
                lu = self._factorize(J)
            except (ValueError, np.linalg.LinAlgError):
                break
            # the inverse only for Broyden's updates: it costs 3× the factorization
            self._lu = lu
            self._H = self._solve_factored(lu, np.eye(J.shape[0])) if self.broyden else None
            fresh = True
            dx = self._newton_step(F)
            if (np.max(np.abs(dx)) <= 1e-12 * (1.0 + np.max(np.abs(x)))
                    or (norm <= 1e3 * self.tol
                        and np.max(np.abs(dx) / (1.0 + np.abs(x))) <= 1e-10)):
                roundoff = True  # the exact Newton step is below rounding: x is the solution
                break
            step, merit = 1.0, _merit(F)
            best = None
            for _ in range(12):  # backtracking on ½‖F‖², for which dx is a descent direction
                x_try = x - step * dx
                F_try = residual(x_try)
                n_try = _norm(F_try)
                m_try = _merit(F_try)
                if m_try <= (1.0 - 1e-4 * step) * merit:
                    break
                if best is None or m_try < best[3]:
                    best = (x_try, F_try, n_try, m_try)
                step *= 0.5
            else:
                # No descent: on this stiff residual Newton often climbs before it converges,
                # so a few non-monotone steps (the least bad trial) are allowed.
                uphill += 1
                if best is None or not np.isfinite(best[3]) or uphill > self.max_uphill:
                    break
                x_try, F_try, n_try, _ = best
            self._update(x_try - x, F_try - F)
            x, F, norm = x_try, F_try, n_try
            fresh = step < 1.0  # after a damped step keep using fresh Jacobians
        converged = bool(norm <= self.tol or (roundoff and norm <= 1e3 * self.tol))
        return NewtonResult(x, converged, norm, iters, jacs)


def dense_lu(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """LU factors (LAPACK ``getrf``) of a dense square matrix; LinAlgError if singular.

    LAPACK directly: scipy's ``lu_factor``/``lu_solve`` wrappers cost ~20 µs per call, more
    than the factorization of the small step Jacobians they are called on in every Newton
    iteration."""
    lu, piv, info = lapack.dgetrf(J)
    if info != 0:
        raise np.linalg.LinAlgError(f"LU failed (info {info})")
    return lu, piv


def dense_solve(lu: np.ndarray, piv: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve J x = b from the factors of :func:`dense_lu` (b: a vector or a matrix)."""
    x, info = lapack.dgetrs(lu, piv, b)
    if info != 0:
        raise ValueError(f"LU solve failed (info {info})")
    return x


def max_norm(F: np.ndarray) -> float:
    """max |F_i| (inf when any entry is not finite; 0 for an empty F)."""
    n = float(np.max(np.abs(F))) if F.size else 0.0
    return n if np.isfinite(n) else np.inf


def _half_square(F: np.ndarray) -> float:
    with np.errstate(over="ignore", invalid="ignore"):
        m = 0.5 * float(F @ F)
    return m if np.isfinite(m) else np.inf
