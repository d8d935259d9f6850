"""A learned model as the prediction model of the NMPC and the real-time iteration.

:class:`LearnedPrediction` has the interface of :class:`~rodocp.control.nmpc.RodPrediction`
(rollouts over the horizon from a saved state, with the points' sensitivities to the block
tensions, and a running copy of the plant in ``sim``), so that
:class:`~rodocp.control.NonlinearMPC` and :class:`~rodocp.control.RealTimeNMPC` run on a
:class:`~rodocp.learned.model.StrainModel` unchanged: the state estimate is the model run alongside
the plant plus the measured output disturbance, as with the rod model.

The strains are linear in the block tensions, so their sensitivities are propagated through
the state-space matrices; the points' Jacobian in the strains comes from CasADi (the
kinematics differentiated symbolically and compiled to C, mapped over the horizon).
"""

from __future__ import annotations

import numpy as np

__all__ = ["LearnedPrediction", "LearnedSim"]


class LearnedSim:
    """The learned model advanced like a :class:`~rodocp.Simulator`: ``reset`` to rest,
    ``step`` by one prediction step with the input held, ``save_state``/``restore_state``.

    ``disturbance`` w (nz,) is a constant added to the strain update of every model step (an
    offset-free controller estimates it; default 0); ``drift`` is its effect on the state over
    one prediction step.

    A linear model cannot fail, so ``globalize`` (the rod's tension continuation) is only
    accepted, for the controllers that set it.
    """

    def __init__(self, model, substeps: int):
        A, B, self.C = model.state_space()
        powers = sum(np.linalg.matrix_power(A, i) for i in range(substeps))
        self.A = np.linalg.matrix_power(A, substeps)
        self.B = powers @ B
        self.E = powers @ self.C.T  # w ↦ its effect on the state over one prediction step
        self.model = model
        self.x = np.zeros(A.shape[0])
        self.disturbance = np.zeros(self.C.shape[0])
        self.globalize = False

    @property
    def drift(self) -> np.ndarray:
        return self.E @ self.disturbance

    def reset(self, tensions: np.ndarray) -> None:
        """At rest under ``tensions``."""
        self.x = self.model.steady_state(tensions)

    def step(self, tensions: np.ndarray) -> None:
        """One prediction step with ``tensions`` held."""
        self.x = self.A @ self.x + self.B @ np.asarray(tensions, float) + self.drift

    def save_state(self) -> dict:
        return {"x": self.x.copy()}

    def restore_state(self, state: dict) -> None:
        self.x = np.asarray(state["x"], float).copy()


class LearnedPrediction:
    """Rollouts of a :class:`~rodocp.learned.model.StrainModel` with exact input sensitivities.

    Parameters
    ----------
    model
        The learned model.
    dt
        Prediction step, s: a multiple of the model's step (the input is held over it).
    block_of_step
        For each prediction step, the index of the input block it uses.
    points_per_segment
        Must be the model's.
    """

    def __init__(self, model, dt: float, block_of_step: list[int], *,
                 points_per_segment: int = 10):
        kin = model.kinematics
        if points_per_segment != kin.points_per_segment:
            raise ValueError(f"the model predicts {kin.points_per_segment} points per segment, "
                             f"not {points_per_segment}")
        ratio = float(dt) / model.dt
        if not (ratio >= 1 - 1e-9 and abs(ratio - round(ratio)) < 1e-6):
            raise ValueError(f"dt ({dt!r}) must be a multiple of the model's step "
                             f"({model.dt!r})")
        self.model, self.dt = model, float(dt)
        self.sim = LearnedSim(model, int(round(ratio)))
        self.block_of_step = list(block_of_step)
        self.horizon = len(self.block_of_step)
        self.num_blocks = max(self.block_of_step) + 1
        self.m = model.num_inputs
        self.nv = self.m * self.num_blocks
        self.ny = kin.ny
        self.compile_info = kin.compile_info
        self._points_jacobian = kin.mapped("points_jacobian", self.horizon)
        self._points = kin.points
        self.last_rollout = None  # the rod model's Newton starts: nothing to keep here
        self.steps_failed = 0

    def points(self) -> np.ndarray:
        """Points of the model's current state, flattened (3P,)."""
        z = self.sim.C @ self.sim.x
        return np.asarray(self._points(z, self.model.lengths), float).ravel()

    def rollout(self, state: dict, blocks: np.ndarray, *, sensitivities: bool = True,
                previous=None) -> tuple[np.ndarray, np.ndarray | None]:
        """Points over the horizon (H·3P,) from ``state`` with the block tensions ``blocks``
        (num_blocks·m,), and their Jacobian (H·3P, num_blocks·m)."""
        A, B, C, m = self.sim.A, self.sim.B, self.sim.C, self.m
        V = np.clip(np.asarray(blocks, float), 0.0, None).reshape(self.num_blocks, m)
        x = np.asarray(state["x"], float).copy()
        drift = self.sim.drift
        Z = np.empty((self.horizon, C.shape[0]))
        Sx = np.zeros((x.size, self.nv))
        SZ = np.empty((self.horizon, C.shape[0], self.nv)) if sensitivities else None
        for k, b in enumerate(self.block_of_step):
            x = A @ x + B @ V[b] + drift
            Z[k] = C @ x
            if sensitivities:
                Sx = A @ Sx
                Sx[:, b * m:(b + 1) * m] += B
                SZ[k] = C @ Sx
        Y, J = self._points_jacobian(Z.T, self.model.lengths)
        Y = np.asarray(Y, float).T  # (H, ny)
        if not sensitivities:
            return Y.ravel(), None
        self._J = J = np.asarray(J, float).reshape(self.ny, self.horizon, -1).transpose(1, 0, 2)
        S = np.einsum("kyz,kzv->kyv", J, SZ)
        return Y.ravel(), S.reshape(-1, self.nv)

    def state_sensitivity(self) -> np.ndarray:
        """∂(points over the horizon)/∂(initial state) of the last rollout with sensitivities,
        (H·3P, nx): the strains are linear in the state, z_k = C A^(k+1) x₀ + …."""
        if not hasattr(self, "_CA"):
            A, C = self.sim.A, self.sim.C
            powers, P = [], np.eye(A.shape[0])
            for _ in range(self.horizon):
                P = A @ P
                powers.append(C @ P)
            self._CA = np.asarray(powers)  # (H, nz, nx)
        return np.einsum("kyz,kzx->kyx", self._J, self._CA).reshape(self.horizon * self.ny, -1)
