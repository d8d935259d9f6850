"""Fitting the control-affine model x_{k+1} = A₁ θ_k + B₁ v_k: least squares and LASSO.

Both work on Gram matrices G = Φ Φᵀ and C = X′ Φᵀ of the (scaled) regressors Φ = [θ; v], so
memory stays O(d²) however many snapshots there are. LASSO,

    min_k  kᵀ G k − 2 cᵀ k + α ‖k‖₁      (one row k of [A₁ B₁] at a time),

is a CasADi QP with slack variables t ≥ |k| solved by a CasADi conic plugin: qpOASES (dense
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

__all__ = ["GramData", "least_squares_rows", "lasso_rows", "fit_koopman"]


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


def lasso_rows(gram: GramData, alpha: float, *, solver: str = "qpoases", tol: float = 1e-10,
               max_iter: int = 200_000, optimality_tol: float = 1e-5,
               progress: bool = False) -> np.ndarray:
    """LASSO rows (scaled features; α relative to the number of snapshots) via CasADi QPs.

    Parameters
    ----------
    gram
        Gram matrices of the data.
    alpha
        L1 weight per snapshot: the objective is ‖K Φ − Y‖²/T + α ‖K_scaled‖₁.
    solver
        CasADi conic plugin tried first: ``"qpoases"``, ``"osqp"`` or ``"highs"``; the others
        follow (in that order) for a row whose solution fails the optimality check.
    tol
        OSQP tolerance.
    optimality_tol
        Accepted violation of the optimality conditions (:func:`lasso_optimality_error`).
    progress
        Show a progress bar over the rows (one QP each).
    """
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    if not (np.isfinite(alpha) and alpha >= 0):
        raise ValueError(f"alpha must be a finite number >= 0, got {alpha!r}")
    Gs, Cs, D = gram.scaled()
    d = Gs.shape[0]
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
    K = np.zeros_like(Cs)
    x0 = np.zeros(2 * d)
    rows = range(Cs.shape[0])
    if progress:
        from tqdm import tqdm

        rows = tqdm(rows, desc=f"LASSO rows (alpha={alpha:.3g})", unit="row", leave=False)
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


def fit_koopman(gram: GramData, *, alpha: float | None = 0.0, ridge: float = 0.0,
                validation: GramData | None = None, alphas: np.ndarray | None = None,
                progress: bool = False) -> tuple[np.ndarray, dict]:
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
