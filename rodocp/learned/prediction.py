"""A learned model as the prediction model of the NMPC and the real-time iteration.

:class:`LearnedPrediction` follows :class:`~rodocp.control.prediction.Prediction`, as the rod
model does (rollouts over the horizon from a saved state, with the points' sensitivities to
the block tensions, and a running copy of the plant in ``sim``), so that
:class:`~rodocp.control.NonlinearMPC` and :class:`~rodocp.control.RealTimeNMPC` run on a
:class:`~rodocp.learned.model.StrainModel` unchanged: the state estimate is the model run alongside
the plant plus the measured output disturbance, as with the rod model.

The strains are linear in the block tensions, so their sensitivities are propagated through
the ARX recursion itself (na strain and nb input lags per model step: a few small products
instead of the dense state matrix, whose state grows with the lags: 276 states on 4
segments); the points' Jacobian in the strains comes from CasADi (the kinematics
differentiated symbolically and compiled to C, mapped over the horizon).
"""

from __future__ import annotations

import numpy as np

from rodocp._buffered import BufferedFunction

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
        self.model, self.substeps = model, int(substeps)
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
        self.sim = self._make_sim(model, int(round(ratio)))
        self.block_of_step = list(block_of_step)
        self.horizon = len(self.block_of_step)
        self.num_blocks = max(self.block_of_step) + 1
        self.m = model.num_inputs
        self.nv = self.m * self.num_blocks
        self.ny = kin.ny
        self.compile_info = kin.compile_info
        # on numpy buffers: converting the (ny, H·nz) Jacobian from a DM cost more than the rest
        # of the rollout (7 ms of 27 on 4 segments)
        lengths = np.repeat(np.asarray(model.lengths, float)[:, None], self.horizon, axis=1)
        self._points_jacobian = BufferedFunction(kin.mapped("points_jacobian", self.horizon),
                                                 lengths)
        self._points_only = BufferedFunction(kin.mapped("points", self.horizon), lengths)
        self.last_rollout = None  # the rod model's Newton starts: nothing to keep here
        self.steps_failed = 0

    @staticmethod
    def _make_sim(model, substeps: int) -> LearnedSim:
        """The model run alongside the plant, one prediction step of ``substeps`` model steps
        per ``step``."""
        return LearnedSim(model, substeps)

    def points(self) -> np.ndarray:
        """Points of the model's current state, flattened (3P,)."""
        return self.model.kinematics.evaluate(self.sim.C @ self.sim.x, self.model.lengths)

    def rollout(self, state: dict, blocks: np.ndarray, *, sensitivities: bool = True,
                previous=None) -> tuple[np.ndarray, np.ndarray | None]:
        """Points over the horizon (H·3P,) from ``state`` with the block tensions ``blocks``
        (num_blocks·m,), and their Jacobian (H·3P, num_blocks·m)."""
        m, nb_ = self.m, self.num_blocks
        A_z, B_u = self.model.A_z, self.model.B_u
        na, nb = A_z.shape[0], B_u.shape[0]
        nz = A_z.shape[1]
        V = np.clip(np.asarray(blocks, float), 0.0, None).reshape(nb_, m)
        x = np.asarray(state["x"], float)
        T = self.horizon * self.sim.substeps  # model steps
        block = np.repeat(self.block_of_step, self.sim.substeps)  # the block of each
        # time-ordered histories: z_t at index t + na − 1, u_t at index t + nb − 1 (t = 0 now)
        Zh = np.empty((na + T, nz))
        Zh[:na] = x[:na * nz].reshape(na, nz)[::-1]
        Uh = np.empty((nb - 1 + T, m))
        Uh[:nb - 1] = x[na * nz:].reshape(nb - 1, m)[::-1]
        Uh[nb - 1:] = V[block]
        A_rev, B_rev = np.hstack(A_z[::-1]), np.hstack(B_u[::-1])
        w = self.sim.disturbance
        for t in range(T):  # z_{t+1} = Σ A_i z_{t−i} + Σ B_j u_{t−j} + w
            Zh[t + na] = A_rev @ Zh[t:t + na].ravel() + B_rev @ Uh[t:t + nb].ravel() + w
        out = na - 1 + self.sim.substeps * np.arange(1, self.horizon + 1)
        Z = Zh[out]
        if not sensitivities:  # the points alone: no Jacobian to compute
            return self._points_only(Z.T)[0].T.ravel(), None
        # ∂(Σ_j B_j u_{t−j})/∂V: B_j in the columns of the block of step t − j
        G = np.zeros((T, nb_, nz, m))
        for j in range(min(nb, T)):
            G[np.arange(j, T), block[:T - j]] += B_u[j]
        G = G.transpose(0, 2, 1, 3).reshape(T, nz, self.nv)
        SZh = np.zeros((na + T, nz, self.nv))
        for t in range(T):
            SZh[t + na] = A_rev @ SZh[t:t + na].reshape(na * nz, -1) + G[t]
        SZ = SZh[out]
        Y, J = self._points_jacobian(Z.T)
        Y = Y.T  # (H, ny)
        self._J = J = J.reshape(self.ny, self.horizon, -1).transpose(1, 0, 2)
        S = J @ SZ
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
        return (self._J @ self._CA).reshape(self.horizon * self.ny, -1)
