"""The NMPC's tracking cost as CasADi callbacks: value, gradient and Gauss–Newton Hessian
from one rollout of the prediction model, computed in numpy.

IPOPT gets the cost over the block tensions V, n Σ_k (y_k + d − r)ᵀ Q (y_k + d − r) (plus the
terminal cost, :mod:`rodocp.control.terminal`, when there is one), its gradient and its
Gauss–Newton Hessian from these callbacks; CasADi then handles an nv-vector and an nv × nv
matrix per IPOPT iteration instead of differentiating through the (H·3P × nv) Jacobian of the
points.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from rodocp.control.prediction import Prediction, RolloutTrace
from rodocp.control.terminal import TerminalCost

__all__ = ["TrackingCost"]


class TrackingCost(ca.Callback):
    """Block tensions V ↦ n Σ_k (y_k + d − r)ᵀ Q (y_k + d − r) over the predicted points y_k.

    Its gradient and Gauss–Newton Hessian (2n Sᵀ Q e and 2n Sᵀ Q S, S the points' sensitivities)
    are computed here in numpy and given to CasADi as the first and second derivative
    callbacks: CasADi then handles an nv-vector and an nv × nv matrix per IPOPT iteration
    instead of differentiating through the (H·3P × nv) Jacobian of the points, which took
    ~50 ms per gradient or Hessian call and ~15 s to set up on 3 segments.
    """

    def __init__(self, prediction: Prediction, q: np.ndarray, substeps: int,
                 step_weights: np.ndarray | None = None):
        ca.Callback.__init__(self)
        self.prediction = prediction
        steps = np.ones(prediction.horizon) if step_weights is None else step_weights
        # of (y + d − r)², twice
        self.step_weight = 2.0 * substeps * np.asarray(q, float)
        self.weights = np.kron(np.asarray(steps, float), self.step_weight)
        self.terminal: TerminalCost | None = None
        m = prediction.m
        last = prediction.block_of_step[-1]
        self._last_block = np.zeros((m, prediction.nv))  # V ↦ u_H, the held input
        self._last_block[:, last * m:(last + 1) * m] = np.eye(m)
        self.state: dict | None = None
        self.offset: np.ndarray | None = None  # d − r (3P,), held over the horizon
        self._cache: tuple | None = None
        self._refs: list = []  # CasADi keeps only weak references to derivative callbacks
        self.rollouts = 0
        self.construct("nmpc_tracking_cost", {})

    def start(self, state: dict, offset: np.ndarray) -> None:
        """A new solve: rollouts from ``state``, output offset d − r."""
        self.state, self.offset = state, np.asarray(offset, float)
        self._cache = None

    def terms(self, v: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """(cost, gradient, Gauss–Newton Hessian) at ``v``, from one cached rollout with
        sensitivities (IPOPT asks for the derivatives at nearly every point it evaluates)."""
        v = np.asarray(v, float).ravel()
        key = v.tobytes()
        if self._cache is None or self._cache[0] != key:
            Y, S = self.prediction.rollout(self.state, v)
            self.rollouts += 1
            e = Y + np.tile(self.offset, self.prediction.horizon)
            WS = self.weights[:, None] * S
            value, grad, hess = 0.5 * float(e @ (self.weights * e)), e @ WS, S.T @ WS
            trace = self.prediction.last_rollout
            if self.terminal is not None and trace.final_state is not None:
                Sw = self.terminal_sensitivity(trace)
                tail, g_w = self.terminal.terms(self.terminal_deviation(trace), self.offset)
                value, grad = value + tail, grad + g_w @ Sw
                hess = hess + Sw.T @ self.terminal.M @ Sw
            self._cache = (key, value, grad, hess)
        return self._cache[1:]

    def terminal_deviation(self, trace: RolloutTrace) -> np.ndarray:
        """The terminal cost's w = (z_H − z°, u_H − u°) at the end of a rollout."""
        return self.terminal.deviation(trace.terminal, trace.tensions[-1])

    def terminal_sensitivity(self, trace: RolloutTrace) -> np.ndarray:
        """∂w/∂V of a rollout with sensitivities, (nz + m, nv)."""
        return np.vstack([*trace.final_sensitivity, self._last_block])

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.prediction.nv, 1)

    def eval(self, arg):
        return [ca.DM(self.terms(np.asarray(arg[0]))[0])]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        return self._derivative(_CostGradient, name, opts)

    def _derivative(self, kind, name: str, opts: dict) -> ca.Callback:
        callback = kind(self, name, opts)
        self._refs.append(callback)
        return callback


class _CostGradient(ca.Callback):
    """(V, cost) ↦ ∂cost/∂V (1 × nv); its Jacobian is the Gauss–Newton Hessian."""

    def __init__(self, cost: TrackingCost, name: str, opts: dict):
        ca.Callback.__init__(self)
        self.cost, self.nv = cost, cost.prediction.nv
        self.construct(name, opts)

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.nv if i == 0 else 1, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, self.nv)

    def eval(self, arg):
        return [ca.DM(self.cost.terms(np.asarray(arg[0]))[1]).T]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        return self.cost._derivative(_CostHessian, name, opts)


class _CostHessian(ca.Callback):
    """(V, cost, gradient) ↦ (∂gradient/∂V = 2n Sᵀ Q S, ∂gradient/∂cost = 0); no further
    derivatives (IPOPT needs none)."""

    def __init__(self, cost: TrackingCost, name: str, opts: dict):
        ca.Callback.__init__(self)
        self.cost, self.nv = cost, cost.prediction.nv
        self.construct(name, opts)

    def get_n_in(self):
        return 3

    def get_n_out(self):
        return 2

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(*[(self.nv, 1), (1, 1), (1, self.nv)][i])

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.nv, self.nv) if i == 0 else ca.Sparsity(self.nv, 1)

    def eval(self, arg):
        return [ca.DM(self.cost.terms(np.asarray(arg[0]))[2]), ca.DM(self.nv, 1)]
