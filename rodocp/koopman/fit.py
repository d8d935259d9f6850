"""Fitting the control-affine model x_{k+1} = A₁ θ_k + B₁ v_k: least squares and LASSO.

Both work on Gram matrices G = Φ Φᵀ and C = X′ Φᵀ of the (scaled) regressors Φ = [θ; v], so
memory stays O(d²) however many snapshots there are. LASSO,

    min_k  kᵀ G k − 2 cᵀ k + α ‖k‖₁      (one row k of [A₁ B₁] at a time),

is a CasADi QP with slack variables ``t ≥ |k|`` solved by a CasADi conic plugin: qpOASES (dense
active set; default) or OSQP, and every row's solution is checked against the LASSO optimality
conditions (a failed check moves to the next solver, then raises). The Gram matrices of the
delay-embedded rod states are numerically singular (condition number ~1e17–1e18): there HiGHS
returned "Optimal" for wrong points (on the 1-segment data one row came back all zero, objective
0 instead of −9.9e-3) and took ~10 min for one row of the 2-segment fit, while qpOASES took
0.05–0.2 s (1 segment) and 0.5–2 s (2 segments) per row and agreed with OSQP to 7 digits. HiGHS
stays selectable. The QP's matrices are shared by all rows, only the linear term changes.
"""

from __future__ import annotations

import contextlib
import os
import sys

import casadi as ca
import numpy as np

from rodocp.progress import Progress, progress_bar

__all__ = ["GramData", "least_squares_rows", "lasso_rows", "lasso_rows_admm", "fit_koopman"]


class GramData:
    """Accumulated Gram matrices of regressors Φ (d × T) and targets Y (n × T)."""

    def __init__(self, d: int, n: int):
        self.G = np.zeros((d, d))
        self.C = np.zeros((n, d))
        self.yy = np.zeros(n)
        self.count = 0

    def add(self, phi: np.ndarray, y: np.ndarray) -> None:
        """Add snapshots: ``phi`` (T, d), ``y`` (T, n)."""
        self.G += phi.T @ phi
        self.C += y.T @ phi
        self.yy += np.sum(y * y, axis=0)
        self.count += phi.shape[0]

    def scale(self) -> np.ndarray:
        """RMS of every regressor (features are divided by it inside the fit)."""
        rms = np.sqrt(np.diag(self.G) / max(self.count, 1))
        return np.where(rms > 1e-12, rms, 1.0)

    def scaled(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Gs, Cs, D): the Gram matrices per snapshot of the features divided by their RMS D,
        the form the LASSO is solved in (coefficients in original units are k_scaled / D)."""
        D = self.scale()
        T = max(self.count, 1)
        return self.G / np.outer(D, D) / T, self.C / D / T, D

    def residual(self, K: np.ndarray) -> float:
        """Mean squared one-step residual ‖K Φ − Y‖² / (T n) of coefficients ``K`` (n × d)."""
        r = self.yy - 2 * np.sum(K * self.C, axis=1) + np.einsum("ij,jk,ik->i", K, self.G, K)
        return float(np.sum(r) / max(self.count * K.shape[0], 1))


def least_squares_rows(gram: GramData, ridge: float = 0.0) -> np.ndarray:
    """K = C (G + ridge·T·I)⁻¹ with feature scaling; returns K (n × d) in original units."""
    D = gram.scale()
    Gs = gram.G / np.outer(D, D)
    Cs = gram.C / D
    reg = ridge * gram.count * np.eye(Gs.shape[0])
    Ks = np.linalg.lstsq(Gs + reg, Cs.T, rcond=None)[0].T
    return Ks / D


SOLVERS = ("qpoases", "osqp", "highs")
AUTO_ADMM_FEATURES = 150
"""``solver="auto"`` uses the batched ADMM above this many regressors (per-row active-set
QPs grow with d³: 0.65 s a row at d = 213, ~13 s a row at d = 573, 40 min for 5 segments)."""


@contextlib.contextmanager
def _c_stdout_silenced():
    """Silence the C-level stdout (qpOASES prints its licence banner on construction)."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):  # no usable file descriptor 1: nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def lasso_optimality_error(Gs: np.ndarray, cs: np.ndarray, k: np.ndarray, alpha: float) -> float:
    """Violation of the LASSO optimality conditions of min kᵀ Gs k − 2 csᵀ k + α ‖k‖₁ at k:
    the gradient g = 2 (Gs k − cs) must be −α sign(k_j) where k_j ≠ 0 and within [−α, α] where
    k_j = 0. Relative to the size of the gradient at k = 0."""
    g = 2 * (Gs @ k - cs)
    active = np.abs(k) > 1e-12 * max(np.abs(k).max(), 1e-300)
    err = np.where(active, np.abs(g + alpha * np.sign(k)), np.maximum(np.abs(g) - alpha, 0.0))
    return float(err.max() / max(2 * np.abs(cs).max(), alpha, 1e-300))


def lasso_rows(gram: GramData, alpha: float, *, solver: str = "auto", tol: float = 1e-10,
               max_iter: int = 200_000, optimality_tol: float = 1e-5,
               progress: Progress = False) -> np.ndarray:
    """LASSO rows (scaled features; α relative to the number of snapshots).

    Parameters
    ----------
    gram
        Gram matrices of the data.
    alpha
        L1 weight per snapshot: the objective is ‖K Φ − Y‖²/T + α ‖K_scaled‖₁.
    solver
        ``"auto"`` (default): ``"admm"`` for more than ``AUTO_ADMM_FEATURES`` regressors,
        else ``"qpoases"``. ``"admm"``: all rows at once by :func:`lasso_rows_admm`, rows that
        fail the optimality check then go to the CasADi QPs. Otherwise the CasADi conic
        plugin tried first: ``"qpoases"``, ``"osqp"`` or ``"highs"``; the others follow (in
        that order) for a row whose solution fails the optimality check.
    tol
        OSQP tolerance.
    optimality_tol
        Accepted violation of the optimality conditions (``lasso_optimality_error``).
    progress
        Progress report (see :func:`rodocp.progress.progress_bar`): a bar on a terminal,
        a line per 10 % into a file, ``"bar"`` to force the bar.

    Raises
    ------
    ValueError
        For an unknown solver or a negative or non-finite α.
    RuntimeError
        If a row fails the optimality check with every solver.
    """
    if solver not in (*SOLVERS, "auto", "admm"):
        raise ValueError(f"solver must be one of {('auto', 'admm', *SOLVERS)}, got {solver!r}")
    if not (np.isfinite(alpha) and alpha >= 0):
        raise ValueError(f"alpha must be a finite number >= 0, got {alpha!r}")
    Gs, Cs, D = gram.scaled()
    d = Gs.shape[0]
    if solver == "auto":
        solver = "admm" if d > AUTO_ADMM_FEATURES else "qpoases"
    K = np.zeros_like(Cs)
    rows = np.arange(Cs.shape[0])
    if solver == "admm":
        K = lasso_rows_admm(Gs, Cs, alpha)
        errors = [lasso_optimality_error(Gs, Cs[i], K[i], alpha) for i in rows]
        rows = rows[np.array(errors) > optimality_tol]  # left to the QPs
        solver = "qpoases"
        if rows.size == 0:
            return K / D
    H = ca.DM(np.block([[2 * Gs, np.zeros((d, d))], [np.zeros((d, d)), np.zeros((d, d))]]))
    eye = np.eye(d)
    A = ca.DM(np.block([[eye, -eye], [eye, eye]]))

    def make(name: str):
        if name == "osqp":
            opts = {"osqp": {"eps_abs": tol, "eps_rel": tol, "max_iter": max_iter,
                             "polish": True, "verbose": False}, "warm_start_primal": True}
        elif name == "qpoases":
            opts = {"printLevel": "none", "sparse": False}
        else:
            opts = {"highs": {"output_flag": False}}
        with _c_stdout_silenced():
            return ca.conic(f"lasso_{name}", name, {"h": H.sparsity(), "a": A.sparsity()},
                            dict(opts, error_on_fail=False))

    order = [solver] + [s for s in SOLVERS if s != solver]
    qps: dict[str, ca.Function] = {}
    lba = np.concatenate([np.full(d, -np.inf), np.zeros(d)])
    uba = np.concatenate([np.zeros(d), np.full(d, np.inf)])
    x0 = np.zeros(2 * d)
    rows = progress_bar(rows, desc=f"LASSO rows (alpha={alpha:.3g})", unit="row",
                        progress=progress, leave=False)
    for i in rows:
        g = np.concatenate([-2 * Cs[i], np.full(d, alpha)])
        tried = []
        for name in order:  # never accept a failed or non-optimal solve silently
            if name not in qps:
                qps[name] = make(name)
            qp = qps[name]
            x = qp(h=H, g=g, a=A, lba=lba, uba=uba, x0=x0)["x"].full().ravel()
            err = lasso_optimality_error(Gs, Cs[i], x[:d], alpha)
            if qp.stats()["success"] and err <= optimality_tol:
                break
            tried.append(f"{name}: {qp.stats()['return_status']}, optimality error {err:.2g}")
        else:
            raise RuntimeError(f"LASSO QP of row {i} failed with every solver ({'; '.join(tried)})")
        x0 = x
        K[i] = x[:d]
    return K / D


def lasso_rows_admm(Gs: np.ndarray, Cs: np.ndarray, alpha: float, *, max_iter: int = 3000,
                    tol: float = 1e-9, polish_rounds: int = 20) -> np.ndarray:
    """All LASSO rows min kᵀ Gs k − 2 cᵀ k + α ‖k‖₁ at once (rows of ``Cs``), scaled units.

    ADMM on the split k = z (Boyd et al. 2011, §6.4) shares one eigendecomposition
    Gs = V Λ Vᵀ across rows, iterations and penalties: the k-update is
    K = (2 C + ρ (Z − W)) V (2Λ + ρ)⁻¹ Vᵀ, a matrix product for all rows, and ρ adapts to
    balance the primal and dual residuals. Each row's support and signs from ADMM are then
    polished by an active-set refinement: solve the stationarity conditions on the support,
    2 Gs_SS k_S = 2 c_S − α sign(k_S), add the inactive coordinates whose gradient exceeds α,
    drop those whose sign flipped, repeat. A polished row satisfies the optimality conditions
    exactly up to round-off; :func:`lasso_rows` checks every row and hands any that do not to
    the CasADi QPs.
    """
    lam, V = np.linalg.eigh(Gs)
    lam = np.maximum(lam, 0.0)
    n, d = Cs.shape
    rho = max(2.0 * float(np.median(lam)), 1e-12)
    Z = np.zeros((n, d))
    W = np.zeros((n, d))
    C2 = 2.0 * Cs
    scale = max(float(np.abs(C2).max()), 1e-300)
    for _ in range(max_iter):
        K = ((C2 + rho * (Z - W)) @ V) / (2.0 * lam + rho) @ V.T
        Z_old = Z
        Z = np.sign(K + W) * np.maximum(np.abs(K + W) - alpha / rho, 0.0)
        W += K - Z
        primal = float(np.abs(K - Z).max())
        dual = rho * float(np.abs(Z - Z_old).max())
        if primal < tol * max(float(np.abs(Z).max()), 1.0) and dual < tol * scale:
            break
        if primal > 10 * dual:  # residual balancing (Boyd et al. §3.4.1)
            rho *= 2.0
            W /= 2.0
        elif dual > 10 * primal:
            rho /= 2.0
            W *= 2.0
    return np.array([_polish_row(Gs, Cs[i], Z[i], alpha, polish_rounds) for i in range(n)])


def _polish_row(Gs: np.ndarray, c: np.ndarray, z: np.ndarray, alpha: float,
                rounds: int) -> np.ndarray:
    """Active-set refinement of one LASSO row from an approximate solution ``z``."""
    active = np.abs(z) > 0
    sign = np.sign(z)
    best, best_err = z, lasso_optimality_error(Gs, c, z, alpha)
    for _ in range(rounds):
        k = np.zeros_like(z)
        if active.any():
            S = np.flatnonzero(active)
            rhs = c[S] - 0.5 * alpha * sign[S]
            k[S] = np.linalg.lstsq(Gs[np.ix_(S, S)], rhs, rcond=None)[0]
        err = lasso_optimality_error(Gs, c, k, alpha)
        if err < best_err:
            best, best_err = k, err
        if err == 0.0:
            break
        g = 2.0 * (Gs @ k - c)
        flipped = active & (np.sign(k) != sign)
        entering = ~active & (np.abs(g) > alpha)
        if not flipped.any() and not entering.any():
            break
        active = (active & ~flipped) | entering
        sign = np.where(entering, -np.sign(g), np.where(active, np.sign(k), 0.0))
    return best


def fit_koopman(gram: GramData, *, alpha: float | None = 0.0, ridge: float = 0.0,
                validation: GramData | None = None, alphas: np.ndarray | None = None,
                progress: Progress = False) -> tuple[np.ndarray, dict]:
    """Fit K = [A₁ B₁] by least squares (α = 0) or LASSO; choose α on ``validation`` if None.

    Returns
    -------
    K, info
        Coefficients (n × d) and ``{"alpha", "train_mse", "validation_mse", "candidates"}``.
    """
    info: dict = {}
    if alpha is None:
        if validation is None:
            raise ValueError("choosing alpha needs validation data")
        grid = np.logspace(-8, -4, 3) if alphas is None else np.asarray(alphas, float)
        scores = []
        for a in grid:
            K = lasso_rows(gram, float(a), progress=progress)
            scores.append(validation.residual(K))
        alpha = float(grid[int(np.argmin(scores))])
        info["candidates"] = {f"{a:.3g}": s for a, s in zip(grid, scores, strict=True)}
    K = (least_squares_rows(gram, ridge) if alpha == 0
         else lasso_rows(gram, alpha, progress=progress))
    info.update(alpha=float(alpha), ridge=float(ridge), train_mse=gram.residual(K))
    if validation is not None:
        info["validation_mse"] = validation.residual(K)
    return K, info
