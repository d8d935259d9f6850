"""Linear MPC on a Koopman model: a condensed QP in CasADi ``Opti('conic')`` solved by OSQP.

The paper's cost (Eq. mpc_error) over a horizon H,

    Σ_{k=1..H} (C z_{k+1} − r)ᵀ Q (C z_{k+1} − r) + Δu_kᵀ R Δu_k,

with 0 ≤ u ≤ u_max and optionally ``|Δu| ≤ Δu_max``. The decision variables are the input moves
D = [Δu_0; …; Δu_{H−1}] (so u_k = u_prev + Σ_{i≤k} Δu_i); the lifted states are eliminated
numerically once (condensing), so the QP has H·m variables and H·m constraints and its Hessian
is constant: every step only the linear term and the bounds change.

Building the problem with symbolic states instead makes CasADi re-evaluate the dense QP
matrices at every call (design.md).

Move blocking keeps long horizons cheap: with ``blocks = (b_1, …, b_J)`` (Σ b_j = H) the move
Δu is constant within each block, so u is piecewise linear (like the ramps the model was trained
on), the QP has J·m variables, and the bounds 0 ≤ u ≤ u_max need checking only at block ends.

Offset-free option (``offset_free=β``, beyond the paper): the model gets a constant input
disturbance d, z_{k+1} = A z_k + B (v_k + d), estimated every step by an integrating observer
from the one-step prediction error of the measured state, d ← d + β B₁⁺ (x_k − x̂_k) with B₁
the fitted rows of B. At a steady state the estimate makes the model's one-step prediction
exact, so the controller stops chasing the model's drift (the paper's dip-then-rise) and,
for a plant whose mismatch is an input offset, the steady-state error goes to zero.

Integral option (``integral=β``, beyond the paper): offset-free tracking by integral action on
the measured shape error. The QP's reference is the target shifted by the running sum of the
errors, r_k = r + Σ_{j≤k} β (r − y_j), with y_j the measured points in the model's
coordinates. Whatever the model's gain errors, a steady state then has the measured shape at
the target; sensor noise enters only through β (it is averaged over about 1/β steps), where
the input-disturbance observer maps every noisy one-step error through B₁⁺. Measured on true
robots with 0.5 mm sensor noise (paper's dynamics, 4 targets): 2 segments, final RMS
3.9 → 1.3 mm (β = 0.03), where the observer gave 6.8 mm.

Q acts on the backbone points of x (for projected models: on the points in each segment's own
base frame, with the target projected the same way); the relative base rotations carried in the
projected state get zero weight.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from rodocp.control.estimate.lifted import InputDisturbanceObserver, IntegralAction
from rodocp.control.targets import Measurement, Target
from rodocp.koopman.model import KoopmanModel

__all__ = ["LinearMPC", "ControlStep", "q_weights", "default_blocks", "Q_PRESETS"]

Q_PRESETS = ("identity", "weighted")


def default_blocks(horizon: int) -> tuple[int, ...]:
    """Move blocks 5, 5, 10, 20, 20, … (the last one shortened) summing to ``horizon``; every
    step free for horizons ≤ 10."""
    if horizon <= 10:
        return (1,) * horizon
    blocks, lengths = [], iter([5, 5, 10])
    while sum(blocks) < horizon:
        blocks.append(min(next(lengths, 20), horizon - sum(blocks)))
    return tuple(blocks)


def q_weights(preset: str | np.ndarray, num_points: int, scale: float = 20.0) -> np.ndarray:
    """Diagonal of Q over the 3·P point coordinates of x.

    ``"identity"``: Q = 20 I. ``"weighted"`` (the paper's Eq. opt_q_matrix): Q = 20 diag(vec(
    [p̄, p̄−1, …, 1] repeated for x, y, z)) with p̄ = P, i.e. point i (counted from the base,
    i = 1 … P) weighs 20 (P − i + 1): larger near the fixed end. An array is used as given.
    """
    if isinstance(preset, str):
        if preset == "identity":
            return np.full(3 * num_points, scale)
        if preset == "weighted":
            return scale * np.repeat(np.arange(num_points, 0, -1, dtype=float), 3)
        raise ValueError(f"Q preset must be one of {Q_PRESETS} or an array, got {preset!r}")
    q = np.asarray(preset, dtype=float).ravel()
    if q.size != 3 * num_points or np.any(q < 0) or not np.all(np.isfinite(q)):
        raise ValueError(f"Q weights must be {3 * num_points} finite non-negative numbers")
    return q


@dataclass(frozen=True)
class ControlStep:
    """One controller call."""

    tensions: np.ndarray
    """Tensions to apply over the next step, (m,)."""
    seconds: float
    """Wall time of the solve."""
    success: bool
    """False when the solve failed and the last input was held."""
    status: str = ""
    preparation_seconds: float | None = None
    """Real-time iteration only: wall time of the preparation phase (model step, rollout,
    sensitivities, QP Hessian), which needs no measurement."""
    feedback_seconds: float | None = None
    """Real-time iteration only: wall time of the feedback phase (disturbance estimate, QP
    gradient and solve), from the measurement to the input."""


class LinearMPC:
    """Koopman linear MPC (condensed QP, Opti('conic') + OSQP, warm-started).

    Parameters
    ----------
    model
        A fitted :class:`~rodocp.koopman.KoopmanModel` (u or Δu input, projected or not).
    horizon
        Prediction horizon H in steps.
    q
        ``"identity"``, ``"weighted"`` or a diagonal (3·P,) for the point coordinates.
    r
        Weight of Δu: a scalar (R = r I) or a diagonal (m,).
    u_max
        Upper tension bound, N (lower bound 0: tendons only pull).
    du_max
        Optional bound on ``|Δu_k|`` per step, N.
    blocks
        Move-blocking lengths summing to ``horizon``; ``"auto"``: :func:`default_blocks`;
        None: every step free. The defaults (H = 60 = 0.6 s, about one period of the paper's
        robots' first bending mode, r = 300) were chosen on tuning targets of the 1- and
        2-segment robots: H = 10 without blocking let the controller chase the rod's fast
        response and the inputs chattered between the bounds.
    offset_free
        Gain β in (0, 1] of the input-disturbance observer; None: the paper's controller.
    integral
        Gain β in (0, 1] of the integral action on the shape error (module docstring);
        None: none.
    input_target_weight
        Weight w of an input reference: adds Σ_k w ‖u_k − u_s‖² over the horizon, with u_s set
        in ``input_target`` (e.g. the tensions of a static map's inverse: a pregain).
        None: no such term.
    solver
        CasADi conic plugin (``"osqp"`` by default; e.g. ``"qpoases"`` to cross-check).
    tol
        OSQP's absolute and relative tolerance.
    """

    def __init__(self, model: KoopmanModel, *, horizon: int = 60,
                 q: str | np.ndarray = "weighted", r: float | np.ndarray = 300.0,
                 u_max: float = 8.0, du_max: float | None = None,
                 blocks: tuple[int, ...] | str | None = "auto",
                 offset_free: float | None = None, input_target_weight: float | None = None,
                 integral: float | None = None, solver: str = "osqp", tol: float = 1e-6):
        if int(horizon) < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon!r}")
        if not (np.isfinite(u_max) and u_max > 0):
            raise ValueError(f"u_max must be a positive number, got {u_max!r}")
        if du_max is not None and not (np.isfinite(du_max) and du_max > 0):
            raise ValueError(f"du_max must be a positive number, got {du_max!r}")
        self.model, self.lifting = model, model.lifting
        self.horizon, self.u_max, self.du_max = int(horizon), float(u_max), du_max
        if isinstance(blocks, str):
            if blocks != "auto":
                raise ValueError(f"blocks must be 'auto', None or lengths, got {blocks!r}")
            blocks = default_blocks(self.horizon)
        blocks = (1,) * self.horizon if blocks is None else tuple(int(b) for b in blocks)
        if min(blocks) < 1 or sum(blocks) != self.horizon:
            raise ValueError(f"blocks must be positive lengths summing to horizon "
                             f"{self.horizon}, got {blocks}")
        self.blocks = blocks
        self.offset_free, self.integral = offset_free, integral
        # the offset-free estimates (rodocp.control.estimate.lifted), in the order they correct
        self.observer = None if offset_free is None else InputDisturbanceObserver(offset_free)
        self.integral_action = None if integral is None else IntegralAction(integral)
        self.estimators = [e for e in (self.observer, self.integral_action) if e is not None]
        if input_target_weight is not None and not (
                np.isfinite(input_target_weight) and input_target_weight > 0):
            raise ValueError(f"input_target_weight must be a positive number, "
                             f"got {input_target_weight!r}")
        self.input_target_weight = input_target_weight
        m, P = model.num_inputs, self.lifting.num_points
        self.num_inputs = m
        self.q = q_weights(q, P)
        r = np.broadcast_to(np.asarray(r, dtype=float), (m,)).copy()
        if np.any(r < 0) or not np.all(np.isfinite(r)):
            raise ValueError("R weights must be finite and non-negative")
        self.r = r
        self._condense()
        self._solver_settings = (solver, tol)
        self._build(solver, tol)
        self._history: np.ndarray | None = None
        self.input_target: np.ndarray | None = None
        self._D = np.zeros(len(self.blocks) * m)
        self._lam = np.zeros(self._num_constraints)

    # -- condensed matrices -----------------------------------------------------------------------
    def _condense(self) -> None:
        """Y = Φ z0 + Γ v over the horizon (Y: the point coordinates of x_{1..H}), then the QP
        in D: ½ Dᵀ H D + (G_z z0 + G_u u_prev + G_r r)ᵀ D."""
        H, m, ny = self.horizon, self.num_inputs, 3 * self.lifting.num_points
        Phi, Gam = self._prediction_matrices()
        T = np.kron(np.tril(np.ones((H, H))), np.eye(m))  # u_k = u_prev + Σ_{i≤k} Δu_i
        ones = np.kron(np.ones((H, 1)), np.eye(m))
        if self.lifting.input == "delta":
            S, E = np.eye(H * m), np.zeros((H * m, m))
        else:
            S, E = T, ones
        J = len(self.blocks)
        owner = np.repeat(np.arange(J), self.blocks)  # block of every step
        Bm = np.kron(np.eye(J)[owner], np.eye(m))  # full moves (H·m) from block moves (J·m)
        M = Gam @ S @ Bm
        MQ = M.T * np.tile(self.q, H)
        self.hessian = 2 * (MQ @ M + Bm.T @ (np.tile(self.r, H)[:, None] * Bm))
        Cu = T @ Bm  # u_{0..H-1} − u_prev from the block moves
        w = self.input_target_weight or 0.0
        self.hessian += 2 * w * Cu.T @ Cu
        GE = Gam @ E  # response to u_prev
        Gd = Gam @ ones  # response to a constant input offset d
        self.g_z = 2 * MQ @ Phi
        self.g_u = 2 * MQ @ GE + 2 * w * Cu.T @ ones
        self.g_r = -2 * MQ @ np.kron(np.ones((H, 1)), np.eye(ny))
        self.g_d = 2 * MQ @ Gd
        self.g_s = -2 * w * Cu.T @ ones  # linear term of the input target u_s
        ends = np.cumsum(self.blocks) - 1
        self.cumulative = Cu.reshape(H, m, -1)[ends].reshape(J * m, -1)
        self.cumulative_full = Cu
        self.prediction = (Phi, M, GE, Gd)  # Y = Φ z0 + M D + GE u_prev + Gd d

    def _prediction_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """Φ (H·3P × L) and Γ (H·3P × H·m) of Y = Φ z0 + Γ v: powers of the model's A."""
        A, B = self.model.A, self.model.B
        H, m, ny = self.horizon, self.num_inputs, 3 * self.lifting.num_points
        L = A.shape[0]
        Phi = np.empty((H * ny, L))
        Gam = np.zeros((H * ny, H * m))
        AkB = [B]  # A^j B for j = 0 … H−1
        Ak = np.eye(L)
        for k in range(H):
            Ak = A @ Ak
            Phi[k * ny:(k + 1) * ny] = Ak[:ny]
            if k:
                AkB.append(A @ AkB[-1])
            for j in range(k + 1):  # x_{k+1} depends on v_j through A^{k−j} B
                Gam[k * ny:(k + 1) * ny, j * m:(j + 1) * m] = AkB[k - j][:ny]
        return Phi, Gam

    def _build(self, solver: str, tol: float) -> None:
        m = self.num_inputs
        J = len(self.blocks)
        opti = ca.Opti("conic")
        D = opti.variable(J * m)
        # the linear term is a parameter, computed in numpy by solve(): as an MX expression of
        # (z0, u_prev, ref, d, u_s) its matrix products took ~0.15 of 0.8 ms per 5-segment call
        g, u_prev = opti.parameter(J * m), opti.parameter(m)
        self._g_matrix = np.hstack([self.g_z, self.g_u, self.g_r, self.g_d, self.g_s])
        opti.minimize(0.5 * ca.bilin(ca.DM(self.hessian), D, D) + ca.dot(g, D))
        # sparsified: a dense DM keeps its zeros as structural non-zeros, and OSQP's set-up
        # (re-run at every call) then factorizes a KKT matrix with a dense constraint block
        # (5 segments: 5 625 instead of 225 non-zeros; 1.9 ms instead of 0.64 ms per solve)
        u = ca.repmat(u_prev, J, 1) + ca.sparsify(ca.DM(self.cumulative)) @ D
        opti.subject_to(opti.bounded(0, u, self.u_max))
        if self.du_max is not None:
            opti.subject_to(opti.bounded(-self.du_max, D, self.du_max))
        if solver == "osqp":
            opts = {"osqp": {"eps_abs": tol, "eps_rel": tol, "max_iter": 4000, "verbose": False,
                             "polish": False},
                    "warm_start_primal": True, "warm_start_dual": True}
        else:
            opts = {"printLevel": "none"} if solver == "qpoases" else {}
        opti.solver(solver, dict(opts, error_on_fail=False))
        self._solve = opti.to_function("linear_mpc", [g, u_prev, D, opti.lam_g],
                                       [D, opti.lam_g])
        self._num_constraints = opti.lam_g.numel()
        self.constraint_nonzeros = ca.jacobian(opti.g, opti.x).nnz()
        """Structural non-zeros of the QP's constraint matrix (what OSQP factorizes)."""

    # -- controller interface ---------------------------------------------------------------------
    def reset(self, measurement: Measurement, target: Target,
              tensions: np.ndarray | None = None) -> None:
        """Start a run: the robot at rest in ``measurement`` with ``tensions`` (default 0).

        The QP solver is built anew (~20 ms): OSQP keeps state between calls (its adapted
        step size), so a reused controller's run would otherwise depend on the runs before it
        (1e-13 in the MSE, measured), and a study's results on which process ran what."""
        self._build(*self._solver_settings)
        lif = self.lifting
        x = lif.state(measurement.points, measurement.base_positions, measurement.base_rotations)
        self._history = np.repeat(x[None, :], lif.delays + 1, axis=0)
        tm = target.measurement
        self.reference = lif.state(tm.points, tm.base_positions, tm.base_rotations)[
            :3 * lif.num_points]
        self.target_reference = self.reference.copy()  # the integral action shifts reference
        m = self.num_inputs
        self.u_prev = np.zeros(m) if tensions is None else np.asarray(tensions, float).copy()
        self._D = np.zeros(len(self.blocks) * m)
        self._lam = np.zeros(self._num_constraints)
        self.disturbance = np.zeros(m)
        if self.observer is not None:
            self.observer.start(self.model, m)
        if self.integral_action is not None:
            self.integral_action.start(self.target_reference)

    def solve(self, z0: np.ndarray, u_prev: np.ndarray, reference: np.ndarray,
              disturbance: np.ndarray | None = None) -> tuple[np.ndarray, bool, str]:
        """The optimal block moves D (J·m,) from lifted state ``z0``; also whether they are
        valid (finite and within the tension bounds)."""
        d = np.zeros(self.num_inputs) if disturbance is None else disturbance
        u_s = self.input_target if self.input_target is not None else np.zeros(self.num_inputs)
        g = self._g_matrix @ np.concatenate([z0, u_prev, reference, d, u_s])
        D, lam = self._solve(g, u_prev, self._D, self._lam)
        D, lam = D.full().ravel(), lam.full().ravel()
        u = np.tile(u_prev, len(self.blocks)) + self.cumulative @ D
        tol = 1e-3 * max(self.u_max, 1.0)
        if not np.all(np.isfinite(D)):
            return D, False, "solver returned NaN"
        if np.any(u < -tol) or np.any(u > self.u_max + tol):
            return D, False, "solution violates the tension bounds (infeasible or not converged)"
        self._D, self._lam = D, lam
        return D, True, "ok"

    def control(self, measurement: Measurement) -> ControlStep:
        """Measure, solve, and return the tensions for the next step."""
        if self._history is None:
            raise RuntimeError("call reset(measurement, target) before control()")
        lif = self.lifting
        x = lif.state(measurement.points, measurement.base_positions, measurement.base_rotations)
        self._history = np.concatenate([x[None, :], self._history[:-1]])
        t0 = time.perf_counter()
        for estimator in self.estimators:
            estimator.correct(x)
        if self.observer is not None:
            self.disturbance = self.observer.disturbance
        if self.integral_action is not None:
            self.reference = self.integral_action.reference
        z0 = self._history.reshape(-1)
        D, ok, status = self.solve(z0, self.u_prev, self.reference, self.disturbance)
        seconds = time.perf_counter() - t0
        if ok:
            u = np.clip(self.u_prev + D[:self.num_inputs], 0.0, self.u_max)
            if self.blocks[0] == 1:  # shift the warm start by one move
                self._D = np.concatenate([D[self.num_inputs:], np.zeros(self.num_inputs)])
        else:
            u = self.u_prev.copy()
        v = u - self.u_prev if lif.input == "delta" else u
        for estimator in self.estimators:
            estimator.predict(z0, v)
        self.u_prev = u
        return ControlStep(u, seconds, ok, status)

    def planned_tensions(self, u_prev: np.ndarray, D: np.ndarray) -> np.ndarray:
        """Tensions u_0 … u_{H−1} of block moves D, (H, m)."""
        return u_prev + (self.cumulative_full @ D).reshape(self.horizon, -1)

    def predicted_points(self, z0: np.ndarray, u_prev: np.ndarray, D: np.ndarray,
                         disturbance: np.ndarray | None = None) -> np.ndarray:
        """Point coordinates of x_{1..H} the condensed model predicts for block moves D (and a
        constant input disturbance), (H, 3P)."""
        Phi, M, GE, Gd = self.prediction
        d = np.zeros(self.num_inputs) if disturbance is None else disturbance
        y = Phi @ z0 + M @ D + GE @ u_prev + Gd @ d
        return y.reshape(self.horizon, -1)
