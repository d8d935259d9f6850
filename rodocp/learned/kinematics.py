"""Strain coordinates of a measured backbone: curvature-field forward kinematics and its inverse.

A learned model of the rod predicts *strains*, not points. The measured points of a lightly
damped rod that curls by more than 180° are far from any linear function of the inputs (a
static polynomial map from tensions to the points of the 2-segment demo robot left 565–690 mm
RMS), while the bending curvatures, which the tendons' moments set, are close to one. The
points follow from the curvatures by exact kinematics, which this module writes as CasADi
expressions, so that an MPC can differentiate and compile them.

The backbone of every segment is clamped at the previous segment's tip (the first at the
origin, along +z, as :class:`~rodocp.robot.Robot`). Along segment i its body-frame curvature
(κx, κy) is a Legendre series in the normalized arclength σ ∈ [−1, 1], ``modes`` coefficients
per direction: the strain vector z holds them segment by segment, (κx coefficients, κy
coefficients). The curvature is taken constant over ``substeps`` sub-intervals between two
measured points and every sub-interval is integrated exactly (Rodrigues' formula, with its
coefficients as Taylor series in θ² so that z = 0 is smooth): an arc is reproduced to
round-off.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from rodocp._buffered import BufferedFunction
from rodocp.compile import compiled_functions

__all__ = ["StrainKinematics"]


def _series(t, coefficients):
    """Σ c_j t^j by Horner's rule (t = θ²)."""
    out = coefficients[-1]
    for c in reversed(coefficients[:-1]):
        out = out * t + c
    return out


# sin θ/θ, (1 − cos θ)/θ², (θ − sin θ)/θ³ as series in t = θ², to θ⁸ (error < 3e-8 at θ = 1)
_SIN = [1.0, -1 / 6, 1 / 120, -1 / 5040, 1 / 362880]
_COS = [1 / 2, -1 / 24, 1 / 720, -1 / 40320, 1 / 3628800]
_REM = [1 / 6, -1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800]


def _arc_coefficients(t):
    """sin θ/θ, (1 − cos θ)/θ² and (θ − sin θ)/θ³ of t = θ²: the series below θ = 1 (no 0/0),
    the closed forms above it. The series alone diverge from them beyond θ ≈ 2 (a step of a
    strongly curled frame: at θ = 3 the frames stop being rotations, and a diverged loop's
    points' Jacobian reached 1e61)."""
    theta = ca.sqrt(ca.fmax(t, 1.0))  # the closed forms' argument, never 0
    exact = (ca.sin(theta) / theta, (1 - ca.cos(theta)) / theta ** 2,
             (theta - ca.sin(theta)) / theta ** 3)
    return tuple(ca.if_else(t < 1.0, _series(t, c), e)
                 for c, e in zip((_SIN, _COS, _REM), exact, strict=True))


def _arc_step(R, p, kx, ky, h):
    """Frame (R, p) after an arc of length h with body curvature (kx, ky, 0)."""
    phi = ca.vertcat(kx * h, ky * h, 0)
    t = kx ** 2 * h ** 2 + ky ** 2 * h ** 2
    K = ca.skew(phi)
    K2 = K @ K
    sin_c, cos_c, rem_c = _arc_coefficients(t)
    E = ca.DM.eye(3) + sin_c * K + cos_c * K2
    V = ca.DM.eye(3) + cos_c * K + rem_c * K2
    return R @ E, p + h * (R @ V[:, 2])


class StrainKinematics:
    """Points of a backbone from its strain vector z, as CasADi functions.

    Parameters
    ----------
    num_segments
        Segments from base to tip.
    points_per_segment
        Measured points per segment, at the fractions j/P (j = 1..P) of its arclength (as
        :class:`~rodocp.control.Measurement`).
    modes
        Legendre coefficients per curvature direction and segment (3: constant, linear and
        quadratic curvature along the segment).
    substeps
        Constant-curvature sub-intervals between two measured points.

    Attributes
    ----------
    nz : int
        Length of z, 2 · modes · num_segments.
    ny : int
        Length of the flattened points, 3 · P · num_segments.
    points : casadi.Function
        (z, lengths) ↦ the points (P·S, 3) flattened row by row (as ``Measurement.points``).
    points_jacobian : casadi.Function
        (z, lengths) ↦ (points, ∂points/∂z).
    gauss_newton_step : casadi.Function
        (z, lengths, points, damping, ridge) ↦ (cost, step): the squared point residual at z
        and the damped Gauss–Newton step towards the measured ``points``, (JᵀJ + (λ·s + ridge)
        I) step = −Jᵀr with s the mean of diag(JᵀJ), for :meth:`fit` of one frame.

    The functions are compiled to C once per layout (:func:`rodocp.compile.compiled_functions`).
    """

    def __init__(self, num_segments: int, points_per_segment: int = 10, *, modes: int = 3,
                 substeps: int = 2):
        for name, v in (("num_segments", num_segments), ("points_per_segment",
                        points_per_segment), ("modes", modes), ("substeps", substeps)):
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        self.num_segments, self.points_per_segment = int(num_segments), int(points_per_segment)
        self.modes, self.substeps = int(modes), int(substeps)
        self.nz = 2 * self.modes * self.num_segments
        self.ny = 3 * self.points_per_segment * self.num_segments
        n = self.points_per_segment * self.substeps
        sigma = -1.0 + (2.0 * np.arange(n) + 1.0) / n  # sub-interval midpoints in [-1, 1]
        self.basis = np.polynomial.legendre.legvander(sigma, self.modes - 1)  # (n, modes)
        key = {"kind": "strain_kinematics", "num_segments": self.num_segments,
               "points_per_segment": self.points_per_segment, "modes": self.modes,
               "substeps": self.substeps}
        funcs, self.compile_info = compiled_functions(
            key, self._build, label=f"strain_kinematics_{self.num_segments}seg")
        self.points = funcs["strain_points"]
        self.points_jacobian = funcs["strain_points_jacobian"]
        self.points_length_jacobian = funcs["strain_points_length_jacobian"]
        self.gauss_newton_step = funcs["strain_gauss_newton_step"]

    def _build(self) -> dict[str, ca.Function]:
        z, lengths = ca.SX.sym("z", self.nz), ca.SX.sym("lengths", self.num_segments)
        Y = self._expression(z, lengths)
        points_jacobian = ca.Function("strain_points_jacobian", [z, lengths],
                                      [Y, ca.jacobian(Y, z)], ["z", "lengths"],
                                      ["points", "dpoints_dz"])
        return {
            "strain_points": ca.Function("strain_points", [z, lengths], [Y],
                                         ["z", "lengths"], ["points"]),
            "strain_points_jacobian": points_jacobian,
            "strain_gauss_newton_step": self._gauss_newton_step(points_jacobian),
            "strain_points_length_jacobian": ca.Function(
                "strain_points_length_jacobian", [z, lengths],
                [Y, ca.jacobian(Y, ca.vertcat(z, lengths))],
                ["z", "lengths"], ["points", "dpoints"])}

    def _gauss_newton_step(self, points_jacobian: ca.Function) -> ca.Function:
        # MX over the SX Jacobian: the normal equations and their solve compiled, for the
        # one-frame fits of a closed loop, where numpy's many small-array calls cost about as
        # much as the Jacobian itself
        z, lengths = ca.MX.sym("z", self.nz), ca.MX.sym("lengths", self.num_segments)
        points, damping, ridge = ca.MX.sym("points", self.ny), ca.MX.sym("damping"), \
            ca.MX.sym("ridge")
        Y, J = points_jacobian(z, lengths)
        r = Y - points
        JtJ = ca.mtimes(J.T, J)
        A = JtJ + (damping * ca.trace(JtJ) / self.nz + ridge) * ca.MX.eye(self.nz)
        step = -ca.solve(A, ca.mtimes(J.T, r), "qr")
        return ca.Function("strain_gauss_newton_step", [z, lengths, points, damping, ridge],
                           [ca.sumsqr(r), step],
                           ["z", "lengths", "points", "damping", "ridge"], ["cost", "step"])

    def _expression(self, z, lengths):
        M, P, d = self.modes, self.points_per_segment, self.substeps
        R, p = ca.SX.eye(3), ca.SX.zeros(3, 1)
        out = []
        for i in range(self.num_segments):
            zi = z[2 * M * i:2 * M * (i + 1)]
            kx, ky = ca.DM(self.basis) @ zi[:M], ca.DM(self.basis) @ zi[M:]
            h = lengths[i] / (P * d)
            for k in range(P * d):
                R, p = _arc_step(R, p, kx[k], ky[k], h)
                if (k + 1) % d == 0:
                    out.append(p.T)
        return ca.vec(ca.vertcat(*out).T)

    # -- numpy helpers ----------------------------------------------------------------------------
    def mapped(self, name: str, n: int) -> ca.Function:
        """``name`` mapped over n frames (built once per n)."""
        cache = self.__dict__.setdefault("_maps", {})
        if (name, n) not in cache:
            f = getattr(self, name)
            cache[name, n] = f if n == 1 else f.map(n)
        return cache[name, n]

    def _buffered(self, name: str, n: int) -> BufferedFunction:
        """:meth:`mapped` on numpy buffers (the lengths passed per frame, (S, n)): for the
        frequent calls, where converting CasADi's results costs more than computing them."""
        cache = self.__dict__.setdefault("_buffers", {})
        if (name, n) not in cache:
            cache[name, n] = BufferedFunction(self.mapped(name, n))
        return cache[name, n]

    def evaluate(self, z: np.ndarray, lengths: np.ndarray) -> np.ndarray:
        """Points of the strains ``z`` (nz,) or (N, nz): (ny,) or (N, ny)."""
        z = np.asarray(z, float)
        Z = np.atleast_2d(z)
        L = np.repeat(np.asarray(lengths, float)[:, None], Z.shape[0], axis=1)
        Y = self._buffered("points", Z.shape[0])(Z.T, L)[0].T
        return Y[0] if z.ndim == 1 else Y

    def fit(self, points: np.ndarray, lengths: np.ndarray, z0: np.ndarray | None = None, *,
            iterations: int = 20, tol: float = 1e-10, ridge: float = 1e-9
            ) -> tuple[np.ndarray, np.ndarray]:
        """Strains of measured points by damped Gauss–Newton, many frames at once.

        Parameters
        ----------
        points
            Measured points, (N, ny) or (N, P·S, 3).
        lengths
            Segment lengths, (S,).
        z0
            Start, (N, nz) (default 0: the straight rod).
        iterations, tol
            Gauss–Newton iterations at most; stop when every frame's step is below ``tol``.
        ridge
            Tikhonov term on the step (keeps the normal equations regular).

        Returns
        -------
        z : (N, nz)
        rms : (N,)
            Each frame's RMS point residual, m.
        """
        Y = np.asarray(points, float).reshape(len(points), -1)
        N = Y.shape[0]
        Z = np.zeros((N, self.nz)) if z0 is None else np.array(z0, float).reshape(N, self.nz)
        gauss_newton = self._gauss_newton(Y, lengths, ridge)
        lam = np.full(N, 1e-6)
        cost, step = None, np.zeros_like(Z)
        for _ in range(iterations):
            before = lam
            lam = lam if cost is None else np.maximum(lam / 3.0, 1e-9)
            c, s = gauss_newton(Z, lam)
            if cost is not None:  # undo the steps that raised the cost, with more damping
                worse = c > cost
                if np.any(worse):
                    Z[worse] -= step[worse]
                    lam = np.where(worse, before * 10.0, lam)
                    c, s = gauss_newton(Z, lam)
            step = s
            Z += step
            cost = c
            if np.max(np.abs(step)) < tol:
                break
        rms = np.sqrt(np.mean((self.evaluate(Z, lengths) - Y) ** 2, axis=1) * 3.0)
        return Z, rms

    def _gauss_newton(self, Y: np.ndarray, lengths: np.ndarray, ridge: float):
        """(Z, damping) ↦ (cost, step) of every frame towards its measured points Y (N, ny).

        One frame (a closed loop's) takes the compiled step; many take numpy's batched normal
        equations, whose matrix products beat N compiled ones."""
        N = Y.shape[0]
        L = np.repeat(np.asarray(lengths, float)[:, None], N, axis=1)
        if N == 1:
            step_function, ridges = self._buffered("gauss_newton_step", 1), np.array([ridge])

            def compiled(Z, lam):
                c, s = step_function(Z.T, L, Y.T, lam, ridges)
                return c.ravel(), s.T
            return compiled
        f = self._buffered("points_jacobian", N)

        def batched(Z, lam):
            y, J = f(Z.T, L)
            r = y.T - Y
            J = J.reshape(self.ny, N, self.nz).transpose(1, 0, 2)
            Jt = J.transpose(0, 2, 1)
            JtJ = Jt @ J
            scale = np.diagonal(JtJ, axis1=1, axis2=2).mean(axis=1)
            A = JtJ + (lam * scale + ridge)[:, None, None] * np.eye(self.nz)
            step = -np.linalg.solve(A, (Jt @ r[..., None]))[..., 0]
            return np.sum(r ** 2, axis=1), step
        return batched

    def fit_lengths(self, points: np.ndarray, guess: np.ndarray, z0: np.ndarray, *,
                    iterations: int = 30) -> np.ndarray:
        """Segment lengths that best explain measured frames (N, ny): one Gauss–Newton fit of
        (z, lengths) per frame from the strains ``z0`` (N, nz) fitted at the ``guess``, and the
        median of the frames' lengths."""
        Y = np.asarray(points, float).reshape(len(points), -1)
        S, N, nz = self.num_segments, Y.shape[0], self.nz
        Z = np.array(z0, float)
        L = np.tile(np.asarray(guess, float), (N, 1))
        for _ in range(iterations):
            y, J = self.mapped("points_length_jacobian", N)(Z.T, L.T)
            r = np.asarray(y, float).T - Y
            J = np.asarray(J, float).reshape(self.ny, N, nz + S).transpose(1, 0, 2)
            JtJ = np.einsum("nia,nib->nab", J, J)
            g = np.einsum("nia,ni->na", J, r)
            damping = 1e-6 * np.einsum("naa->na", JtJ).mean(axis=1) + 1e-12
            step = -np.linalg.solve(JtJ + damping[:, None, None] * np.eye(nz + S),
                                    g[..., None])[..., 0]
            Z += step[:, :nz]
            L += step[:, nz:]
        return np.median(L, axis=0)
