"""The mechanical strain model as the prediction model of the NMPC and the real-time iteration.

:class:`MechanicalPrediction` follows :class:`~rodocp.control.prediction.Prediction`, as
:class:`~rodocp.learned.prediction.LearnedPrediction` does for the linear strain model, so that
:class:`~rodocp.learned.controller.StrainRTI` runs on a
:class:`~rodocp.learned.mechanics.MechanicalStrainModel` unchanged: its state (z_k, z_{k−1}) is
measured, and a constant disturbance w of the strain update is estimated.

A rollout steps the model over the horizon (the input held over each prediction step's model
steps) and propagates the strains' sensitivities to the block tensions and to the initial
state through each step's sensitivities (:meth:`MechanicalStrainModel.step
<rodocp.learned.mechanics.MechanicalStrainModel.step>`); the points' Jacobian in the strains is
the compiled kinematics', mapped over the horizon.
"""

from __future__ import annotations

import numpy as np

from rodocp.learned.prediction import LearnedPrediction
from rodocp.sim import SimulationError

__all__ = ["MechanicalPrediction", "MechanicalSim"]


class MechanicalSim:
    """The mechanical strain model advanced like a :class:`~rodocp.Simulator` by one
    prediction step (``substeps`` model steps, the input held); its state ``x`` is
    (z_k, z_{k−1}), ``disturbance`` w (nz,) is added to every model step's strains, and ``E``
    (2 nz, nz) is w's effect on the state over one prediction step, linearized at rest."""

    def __init__(self, model, substeps: int):
        self.model, self.substeps = model, int(substeps)
        nz = model.kinematics.nz
        self.nz = nz
        self.C = np.eye(nz, 2 * nz)
        self.disturbance = np.zeros(nz)
        self.globalize = False
        self.x = np.zeros(2 * nz)
        z = model.steady_strain(np.zeros(model.num_inputs))
        _, (S0, Sm, _) = model.step(z, z, np.zeros(model.num_inputs))
        Phi = np.block([[S0, Sm], [np.eye(nz), np.zeros((nz, nz))]])
        inject = np.vstack([np.eye(nz), np.zeros((nz, nz))])
        self.E = sum(np.linalg.matrix_power(Phi, i) for i in range(self.substeps)) @ inject

    def reset(self, tensions: np.ndarray) -> None:
        """At rest under ``tensions``."""
        z = self.model.steady_strain(np.asarray(tensions, float))
        self.x = np.concatenate([z, z])

    def step(self, tensions: np.ndarray) -> None:
        """One prediction step with ``tensions`` held; raises
        :class:`~rodocp.learned.mechanics.StepFailed` (a
        :class:`~rodocp.sim.SimulationError`) and keeps the state if a step fails."""
        z0, zm = self.x[:self.nz], self.x[self.nz:]
        u = np.asarray(tensions, float)
        M_prev = None
        for _ in range(self.substeps):
            z1, _ = self.model.step(z0, zm, u, self.disturbance, previous_inertia=M_prev)
            M_prev = self.model.last_inertia
            z0, zm = z1, z0
        self.x = np.concatenate([z0, zm])

    def save_state(self) -> dict:
        return {"x": self.x.copy()}

    def restore_state(self, state: dict) -> None:
        self.x = np.asarray(state["x"], float).copy()


class MechanicalPrediction(LearnedPrediction):
    """Rollouts of a :class:`~rodocp.learned.mechanics.MechanicalStrainModel` with input and
    state sensitivities (parameters and checks as
    :class:`~rodocp.learned.prediction.LearnedPrediction`, whose construction it shares)."""

    def __init__(self, model, dt: float, block_of_step: list[int], *,
                 points_per_segment: int = 10):
        super().__init__(model, dt, block_of_step, points_per_segment=points_per_segment)
        self._J = self._SX = None

    @staticmethod
    def _make_sim(model, substeps: int) -> MechanicalSim:
        return MechanicalSim(model, substeps)

    def rollout(self, state: dict, blocks: np.ndarray, *, sensitivities: bool = True,
                previous=None) -> tuple[np.ndarray, np.ndarray | None]:
        """Points over the horizon (H·3P,) from ``state`` with the block tensions ``blocks``
        (num_blocks·m,), and their Jacobian (H·3P, num_blocks·m); NaN if a step fails."""
        nz, m, s = self.sim.nz, self.m, self.sim.substeps
        V = np.clip(np.asarray(blocks, float), 0.0, None).reshape(self.num_blocks, m)
        x = np.asarray(state["x"], float)
        z0, zm = x[:nz].copy(), x[nz:].copy()
        w = self.sim.disturbance
        Z = np.zeros((self.horizon, nz))
        # sensitivities of (z_k, z_{k−1}) to the blocks and to the initial state
        Su0, Sum = np.zeros((nz, self.nv)), np.zeros((nz, self.nv))
        Sx0, Sxm = np.eye(nz, 2 * nz), np.eye(nz, 2 * nz, nz)
        SU = np.zeros((self.horizon, nz, self.nv))
        SX = np.zeros((self.horizon, nz, 2 * nz))
        M_prev = None  # M(z_{k−1}), known from the step before
        try:
            for k, b in enumerate(self.block_of_step):
                cols = slice(b * m, (b + 1) * m)
                for _ in range(s):
                    z1, (A0, Am, Bu) = self.model.step(z0, zm, V[b], w,
                                                       previous_inertia=M_prev)
                    M_prev = self.model.last_inertia
                    if sensitivities:
                        Su1 = A0 @ Su0 + Am @ Sum
                        Su1[:, cols] += Bu
                        Sx1 = A0 @ Sx0 + Am @ Sxm
                        Su0, Sum, Sx0, Sxm = Su1, Su0, Sx1, Sx0
                    z0, zm = z1, z0
                Z[k] = z0
                if sensitivities:
                    SU[k], SX[k] = Su0, Sx0
        except SimulationError:  # the model's StepFailed
            self.steps_failed += 1
            nan = np.full(self.horizon * self.ny, np.nan)
            return nan, (np.zeros((nan.size, self.nv)) if sensitivities else None)
        if not sensitivities:
            return self._points_only(Z.T)[0].T.ravel(), None
        Y, J = self._points_jacobian(Z.T)
        J = J.reshape(self.ny, self.horizon, nz).transpose(1, 0, 2)
        self._J, self._SX = J, SX
        return Y.T.ravel(), (J @ SU).reshape(-1, self.nv)

    def state_sensitivity(self) -> np.ndarray:
        """∂(points over the horizon)/∂(initial state) of the last rollout with sensitivities,
        (H·3P, 2 nz)."""
        if self._J is None:
            raise RuntimeError("no rollout with sensitivities yet")
        return (self._J @ self._SX).reshape(self.horizon * self.ny, -1)
