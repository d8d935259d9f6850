"""Fitting the control-affine model x_{k+1} = A₁ θ_k + B₁ v_k: least squares and LASSO.

Both work on Gram matrices G = Φ Φᵀ and C = X′ Φᵀ of the (scaled) regressors Φ = [θ; v], so
memory stays O(d²) however many snapshots there are. LASSO,

    min_k  kᵀ G k − 2 cᵀ k + α ‖k‖₁      (one row k of [A₁ B₁] at a time),

is a CasADi QP with slack variables t ≥ |k| solved by a CasADi conic plugin: HiGHS (active
set; default, ~10× faster than OSQP on these ill-conditioned Gram matrices, measured on the
1-segment data) or OSQP. The QP's matrices are shared by all rows, only the linear term changes.
"""

from __future__ import annotations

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


SOLVERS = ("highs", "osqp")


def lasso_rows(gram: GramData, alpha: float, *, solver: str = "highs", tol: float = 1e-10,
               max_iter: int = 200_000, progress: bool = False) -> np.ndarray:
    """LASSO rows (scaled features; α relative to the number of snapshots) via CasADi + OSQP.

    Parameters
    ----------
    gram
        Gram matrices of the data.
    alpha
        L1 weight per snapshot: the objective is ‖K Φ − Y‖²/T + α ‖K_scaled‖₁.
    solver
        CasADi conic plugin: ``"highs"`` or ``"osqp"``.
    tol
        OSQP tolerance (HiGHS solves to its own optimality tolerances).
    progress
        Show a progress bar over the rows (one QP each).
    """
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    if not (np.isfinite(alpha) and alpha >= 0):
        raise ValueError(f"alpha must be a finite number >= 0, got {alpha!r}")
    D = gram.scale()
    T = max(gram.count, 1)
    Gs = gram.G / np.outer(D, D) / T
    Cs = gram.C / D / T
    d = Gs.shape[0]
    H = ca.DM(np.block([[2 * Gs, np.zeros((d, d))], [np.zeros((d, d)), np.zeros((d, d))]]))
    eye = np.eye(d)
    A = ca.DM(np.block([[eye, -eye], [eye, eye]]))
    def make(name: str):
        if name == "osqp":
            opts = {"osqp": {"eps_abs": tol, "eps_rel": tol, "max_iter": max_iter,
                             "polish": False, "verbose": False}, "warm_start_primal": True}
        else:
            opts = {"highs": {"output_flag": False}}
        return ca.conic(f"lasso_{name}", name, {"h": H.sparsity(), "a": A.sparsity()},
                        dict(opts, error_on_fail=False))

    qp, fallback = make(solver), None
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
        sol = qp(h=H, g=g, a=A, lba=lba, uba=uba, x0=x0)
        if not qp.stats()["success"]:  # never accept a failed solve silently
            fallback = fallback or make("osqp")
            sol = fallback(h=H, g=g, a=A, lba=lba, uba=uba, x0=x0)
            if not fallback.stats()["success"]:
                raise RuntimeError(f"LASSO QP of row {i} failed with {solver} and osqp "
                                   f"({fallback.stats()['return_status']})")
        x0 = sol["x"].full().ravel()
        K[i] = x0[:d]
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
