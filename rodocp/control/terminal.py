"""A terminal cost for the rod NMPC: the cost of the seconds after the horizon, on the model
linearized at the target's equilibrium.

A short horizon ends mid-swing: the rod's first bending period is 0.7 s on one segment and
several seconds on three, and a 0.5 s prediction cannot see where the swing it starts will
end. The terminal cost adds the tracking cost of ``T`` more prediction steps that hold the
last input u_H, predicted by the model linearized at a static equilibrium (z°, u°)
(:class:`LinearizedStep`, computed once per target):

    δz_{H+j} = δz_eq + A^j ξ,   ξ = δz_H − δz_eq,   δz_eq = (I − A)⁻¹ B δu_H,
    e_j = a + C A^{j−1} ξ,       a = y° + K δu_H + d − r,   K = C (I − A)⁻¹ B + D,

so that Σ_{j=1..T} ½ e_jᵀ W e_j is a quadratic in w = (z_H, u_H). a is the steady error the
held input leaves; ξ the swing still to come. The tail may be sampled every s prediction
steps (``stride``; the error of a tail step weighted s×): its T products of the points' map
C A^j with A^s are most of the cost of building it. The output offset d − r
enters linearly, as in the tracking cost. With the exact Gauss–Newton Hessian of the whole
problem this is the held-input cost-to-go of the linearization, not LQR's optimal one: a
feedback controller re-plans anyway, and holding is what its plan's last block says.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LinearizedStep", "TerminalCost"]


@dataclass(frozen=True)
class LinearizedStep:
    """One prediction step linearized at a static equilibrium (z°, u°):
    δz⁺ = A δz + B δu, and the points of the step's end δy = C δz + D δu.

    The state z is the BDF-α step's (``RodPrediction.state_vector``: the history and the stage
    quantities, velocities included); the Newton unknowns and the points follow from it and
    the tensions. Made by :meth:`rodocp.control.prediction.RodPrediction.linearized_step`."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state: np.ndarray
    """z° (nz,)."""
    tensions: np.ndarray
    """u° (m,)."""
    points: np.ndarray
    """y° (3P,), the equilibrium's measured points."""


@dataclass(frozen=True)
class TerminalCost:
    """½ wᵀ M w + (B_d a₀)ᵀ w + ½ T s a₀ᵀ W a₀ in w = (z_H − z°, u_H − u°), a₀ = y° + d − r:
    the held-input tracking cost of ``steps`` tail steps of ``stride`` prediction steps each
    after the horizon (the module's docstring). Build it with :meth:`from_linearization`."""

    linearization: LinearizedStep
    steps: int
    """Tail steps T."""
    stride: int
    """Prediction steps s per tail step (its error is sampled at its first, weighted s×)."""
    M: np.ndarray
    """Hessian in w, (nz + m)²."""
    Bd: np.ndarray
    """The gradient per unit a₀ at w = 0, (nz + m, 3P)."""
    weight: np.ndarray
    """The point weights W of one prediction step (3P,), as the tracking cost's."""

    @classmethod
    def from_linearization(cls, lin: LinearizedStep, weight: np.ndarray, steps: int,
                           stride: int = 1) -> TerminalCost:
        """The terminal cost of ``steps`` × ``stride`` held-input prediction steps of ``lin``,
        each with point weights ``weight`` (of ½ eᵀ W e).

        The tail's errors are e_i = a₀ + R_i w, R_i = [C_i, K − C_i E] with
        C_i = C A^{(i−1)s} and E = (I − A)⁻¹ B, so that M = Σ R_iᵀ sW R_i and
        B_d = Σ R_iᵀ sW: T products of the (3P × nz) C_i with A^s."""
        for name, value in (("steps", steps), ("stride", stride)):
            if isinstance(value, bool) or int(value) < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        A, B, C, D = lin.A, lin.B, lin.C, lin.D
        nz = A.shape[0]
        sW = int(stride) * np.asarray(weight, float)
        E = np.linalg.solve(np.eye(nz) - A, B)  # δz_eq per δu: the state's static gain
        K = C @ E + D  # ... and the points'
        As = np.linalg.matrix_power(A, int(stride))
        M = np.zeros((nz + B.shape[1],) * 2)
        Bd = np.zeros((nz + B.shape[1], C.shape[0]))
        Ci = C
        for _ in range(int(steps)):
            R = np.hstack([Ci, K - Ci @ E])
            WR = sW[:, None] * R
            M += R.T @ WR
            Bd += WR.T
            Ci = Ci @ As
        return cls(lin, int(steps), int(stride), 0.5 * (M + M.T), Bd,
                   np.asarray(weight, float))

    @property
    def static_gain(self) -> np.ndarray:
        """K = ∂y/∂u at the equilibrium, (3P, m): the points' static response to tensions."""
        lin = self.linearization
        E = np.linalg.solve(np.eye(lin.A.shape[0]) - lin.A, lin.B)
        return lin.C @ E + lin.D

    def deviation(self, terminal_state: np.ndarray, last_tensions: np.ndarray) -> np.ndarray:
        """w = (z_H − z°, u_H − u°)."""
        lin = self.linearization
        return np.concatenate([np.asarray(terminal_state, float) - lin.state,
                               np.asarray(last_tensions, float) - lin.tensions])

    def terms(self, w: np.ndarray, offset: np.ndarray) -> tuple[float, np.ndarray]:
        """(cost, gradient in w) at the deviation ``w`` for the output offset d − r (3P,)."""
        a0 = self.linearization.points + np.asarray(offset, float)
        b = self.Bd @ a0
        value = 0.5 * w @ (self.M @ w) + b @ w + 0.5 * self.steps * self.stride * a0 @ (
            self.weight * a0)
        return float(value), self.M @ w + b
