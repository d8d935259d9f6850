"""The rod model as the NMPC's prediction: rollouts from a saved state with exact input
sensitivities, and the :class:`Prediction` protocol that a learned model follows too.

Every prediction step is the model's BDF-α boundary-value problem, solved by the compiled
Newton of :class:`~rodocp.Simulator`; the exact sensitivities of the predicted points to the
input blocks follow from the implicit function theorem through the step's residual and the
BDF-α history (forward AD of the residual and of the history quantities, generated and
compiled once; the step Jacobian is factorized once for all blocks' directions). The same
tangents linearize a step at an equilibrium (:meth:`RodPrediction.linearized_step`, the
terminal cost's model).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol

import casadi as ca
import numpy as np

from rodocp._buffered import BufferedFunction
from rodocp.compile import compiled_functions
from rodocp.control.terminal import LinearizedStep
from rodocp.robot import Robot
from rodocp.rod.model import AUX
from rodocp.rod.newton import dense_lu, dense_solve
from rodocp.rod.parameters import topology, topology_label
from rodocp.shape import subsample_matrix
from rodocp.sim import SimulationError, Simulator

__all__ = ["Prediction", "RodPrediction", "RolloutTrace", "coarse_robot", "state_vector"]


class Prediction(Protocol):
    """What the NMPC and the real-time iteration need of a prediction model: the rod's
    (:class:`RodPrediction`) or a learned one
    (:class:`~rodocp.learned.prediction.LearnedPrediction`)."""

    dt: float
    """Prediction step, s."""
    block_of_step: list[int]
    """The input block of every prediction step."""
    horizon: int
    num_blocks: int
    m: int
    """Inputs per block."""
    nv: int
    """Block tensions, num_blocks · m."""
    ny: int
    """Measured coordinates, 3P."""
    sim: object
    """The model run alongside the plant: ``reset(u)``, ``step(u)``, ``save_state()``,
    ``restore_state(state)`` and ``globalize``, as :class:`~rodocp.Simulator`."""
    steps_failed: int
    """Prediction steps that failed since construction."""
    last_rollout: RolloutTrace | None
    """What the last rollout leaves for the next one's Newton starts (None: nothing)."""

    def rollout(self, state: dict, blocks: np.ndarray, *, sensitivities: bool = True,
                previous: RolloutTrace | None = None
                ) -> tuple[np.ndarray, np.ndarray | None]:
        """Points over the horizon (H·3P,) from ``state`` with the block tensions ``blocks``,
        and their Jacobian (H·3P, nv) when ``sensitivities``; NaN where a step failed."""

    def points(self) -> np.ndarray:
        """The measured points of ``sim``'s current state, flattened (3P,)."""


def coarse_robot(robot: Robot, nodes_per_segment: int) -> Robot:
    """``robot`` with every segment discretized by ``nodes_per_segment`` spatial steps."""
    if isinstance(nodes_per_segment, bool) or int(nodes_per_segment) < 1:
        raise ValueError(f"nodes_per_segment must be an integer >= 1, got {nodes_per_segment!r}")
    segments = tuple(replace(s, nodes=int(nodes_per_segment)) for s in robot.segments)
    return robot.with_changes(segments=segments)


def state_vector(state: dict) -> np.ndarray:
    """The BDF-α step's state of a saved simulator state: its history and its stage quantities
    (``AUX`` × stage points each), column-major, as the sensitivities order them (nz,)."""
    return np.concatenate([np.asarray(state["hist"], float).ravel(order="F"),
                           np.asarray(state["aux"], float).ravel(order="F")])


@dataclass
class RolloutTrace:
    """What a rollout leaves for the Newton starts of the next one
    (:meth:`RodPrediction.rollout`), and for a terminal cost its final state."""

    states: list[np.ndarray]
    """The shooting unknowns solved at every step (as many as steps succeeded)."""
    tensions: np.ndarray
    """The tensions of every step, (H, m)."""
    final_state: dict | None = None
    """The simulator's state after the last step; None if a step failed."""
    final_sensitivity: tuple[np.ndarray, np.ndarray] | None = None
    """The sensitivities of its history and stage quantities to the block tensions (each
    (nz/2, num_blocks·m)); None without sensitivities. Kept as they are: only a terminal
    cost stacks them)."""

    @property
    def terminal(self) -> np.ndarray | None:
        """The model's state after the last step (:func:`state_vector`); None if a step
        failed."""
        return None if self.final_state is None else state_vector(self.final_state)


class RodPrediction:
    """Rollouts of a (coarse) rod model from a saved state, with exact input sensitivities.

    Parameters
    ----------
    robot
        The prediction model (e.g. :func:`coarse_robot` of the plant).
    dt
        Prediction time step, s.
    block_of_step
        For each prediction step, the index of the input block it uses; the sensitivities are
        taken with respect to the block values (m per block).
    points_per_segment
        Measured points per segment (as in :class:`~rodocp.control.Measurement`).
    intervals_per_segment
        Shooting intervals per segment of the model's boundary-value problem.
    """

    def __init__(self, robot: Robot, dt: float, block_of_step: list[int], *,
                 points_per_segment: int = 10, intervals_per_segment: int = 1):
        self.robot, self.dt = robot, float(dt)
        # tight Newton: IPOPT needs the rollout's gradient consistent with its value
        # (no continuation: a failed step makes the rollout NaN and IPOPT backtracks)
        self.sim = Simulator(robot, dt=dt, intervals_per_segment=intervals_per_segment,
                             tol=1e-11, globalize=False)
        self.block_of_step = list(block_of_step)
        self.horizon = len(self.block_of_step)
        self.num_blocks = max(self.block_of_step) + 1
        self.m = robot.num_tendons
        self.nv = self.m * self.num_blocks
        problem = self.sim.problem
        s = problem.node_arclength()
        self.W = subsample_matrix(s, robot.segment_node_index, points_per_segment)
        self.ny = 3 * self.W.shape[0]
        # sensitivities are propagated m directions (one input block) per call: the compiled
        # code then does not depend on the horizon (its size grows with the directions)
        key = {"topology": topology(robot), "kind": "nmpc_tangents",
               "intervals_per_segment": intervals_per_segment,
               "points_per_segment": points_per_segment, "directions": self.m}
        funcs, self.compile_info = compiled_functions(
            key, self._build_tangents, label=topology_label("nmpc_tangents", robot))
        # on numpy buffers: DM conversions of their (AUX·num_hist × m) arguments and results
        # cost ~0.5 ms per call, a quarter of a rollout
        self._residual_tangent = BufferedFunction(funcs["residual_tangent"], self.sim.params)
        self._output_tangent = BufferedFunction(funcs["output_tangent"], self.sim.params)
        self.steps_failed = 0

    def _build_tangents(self) -> dict[str, ca.Function]:
        """Forward derivatives, m directions, at a converged step (x, τ, hist, c0):

        - ``residual_tangent``: (∂τ/∂v, ∂hist/∂v) ↦ F_τ ∂τ/∂v + F_hist ∂hist/∂v, so that
          ∂x/∂v = −F_x⁻¹ · that (the implicit function theorem; F_x is factorized once per
          step, in :meth:`rollout`, for all blocks' directions);
        - ``output_tangent``: (∂x/∂v, ∂τ/∂v, ∂hist/∂v) ↦ (points, aux, ∂aux/∂v, ∂points/∂v),
          one forward sweep through the profile for both outputs.
        """
        problem = self.sim.problem
        fn = problem.build()
        nx, nh, m = problem.num_unknowns, problem.num_hist, self.m
        x, tau = ca.MX.sym("x", nx), ca.MX.sym("tau", m)
        hv, c0 = ca.MX.sym("hist", AUX * nh), ca.MX.sym("c0")
        Sx, Eu = ca.MX.sym("dx", nx, m), ca.MX.sym("dtau", m, m)
        Sh = ca.MX.sym("dhist", AUX * nh, m)
        P = ca.MX.sym("params", problem.num_params)
        hist = ca.reshape(hv, AUX, nh)
        F_dot = ca.jtimes(fn["residual"](x, tau, hist, c0, P), ca.vertcat(tau, hv),
                          ca.vertcat(Eu, Sh))
        nodes, aux = fn["profile"](x, tau, hist, c0, P)
        pos = nodes[0:3, :][:, problem.shape_columns()]
        y = ca.vec(ca.mtimes(pos, ca.DM(self.W.T)))  # points (P, 3) flattened row by row
        out = ca.vertcat(ca.vec(aux), y)
        S_out = ca.jtimes(out, ca.vertcat(x, tau, hv), ca.vertcat(Sx, Eu, Sh))
        na = AUX * nh
        return {
            "residual_tangent": ca.Function(
                "residual_tangent", [x, tau, hv, c0, Eu, Sh, P], [F_dot],
                ["x", "tau", "hist", "c0", "dtau", "dhist", "params"], ["dF"]),
            "output_tangent": ca.Function(
                "output_tangent", [x, tau, hv, c0, Sx, Eu, Sh, P],
                [y, aux, S_out[:na, :], S_out[na:, :]],
                ["x", "tau", "hist", "c0", "dx", "dtau", "dhist", "params"],
                ["points", "aux", "daux", "dpoints"]),
        }

    def _newton_start(self, k: int, before: dict, tau: np.ndarray, previous: RolloutTrace
                      ) -> np.ndarray | None:
        """Newton's start for step k at tensions ``tau`` (see :meth:`rollout`)."""
        n = len(previous.states)
        if n < 2:
            return None
        j = min(k + 1, n - 1)
        base = before["x"] + (previous.states[j] - previous.states[j - 1])
        tau_base = before["tau"] + (previous.tensions[j] - previous.tensions[j - 1])
        return self.sim.problem.predict_for_tensions(base, tau_base, tau)

    state_vector = staticmethod(state_vector)

    def add_to_state(self, dz: np.ndarray) -> None:
        """Add ``dz`` (nz,) to the BDF-α state (:meth:`state_vector`) of ``sim``'s current
        state: a state estimator's correction, carried forward by the model's next step."""
        state = self.sim.save_state()
        na = np.size(state["hist"])
        shape = np.shape(state["hist"])
        dz = np.asarray(dz, float)
        state["hist"] = np.asarray(state["hist"], float) + dz[:na].reshape(shape, order="F")
        state["aux"] = np.asarray(state["aux"], float) + dz[na:].reshape(shape, order="F")
        self.sim.restore_state(state)

    def linearized_step(self, tensions: np.ndarray) -> LinearizedStep:
        """The prediction step linearized at the static equilibrium of ``tensions``, from the
        step's exact tangents (the implicit function theorem through its residual, as in
        :meth:`rollout`), m directions per call of the compiled code."""
        sim, bdf, m = self.sim, self.sim.bdf, self.m
        try:
            saved = sim.save_state()
        except RuntimeError:  # not started: nothing to keep
            saved = None
        u0 = np.asarray(tensions, float)
        sim.reset(u0)
        sim.globalize = True
        try:
            sim.advance(u0)  # at rest: the step's own solution of the equilibrium
        finally:
            sim.globalize = False
        rest, y0 = sim.save_state(), self.points()
        if saved is not None:
            sim.restore_state(saved)
        na = AUX * sim.problem.num_hist
        nz = 2 * na
        x, h, c0 = rest["x"], np.asarray(rest["hist"], float), bdf.c0
        J = dense_lu(sim.residual_jacobian(x, u0, h, c0))
        Z, Y = np.zeros((nz, nz + m)), np.zeros((self.ny, nz + m))
        # the stage quantities of the step before enter only the next history, by c2
        Z[:na, na:nz] = bdf.c2 * np.eye(na)
        # the history's and the tensions' directions through the step's tangents
        active = np.r_[0:na, nz:nz + m]
        for j in range(0, active.size, m):
            cols = active[j:j + m]
            E = np.zeros((nz + m, m))
            E[cols, np.arange(cols.size)] = 1.0  # the last chunk padded with zeros
            dh, du = E[:na], E[nz:]
            F_dot = self._residual_tangent(x, u0, h, c0, du, dh)[0]
            Sx = -dense_solve(*J, F_dot)
            _, _, Sa, Sy = self._output_tangent(x, u0, h, c0, Sx, du, dh)
            k = cols.size
            Z[:na, cols] = ((bdf.c1 + c0 * bdf.d1) * Sa + bdf.d1 * dh)[:, :k]
            Z[na:, cols] = Sa[:, :k]
            Y[:, cols] = Sy[:, :k]
        return LinearizedStep(Z[:, :nz], Z[:, nz:], Y[:, :nz], Y[:, nz:],
                              self.state_vector(rest), u0.copy(), y0)

    def points(self) -> np.ndarray:
        """Measured points of the model's current state, flattened (3P,)."""
        return (self.W @ self.sim.positions).ravel()

    def rollout(self, state: dict, blocks: np.ndarray, *, sensitivities: bool = True,
                previous: RolloutTrace | None = None
                ) -> tuple[np.ndarray, np.ndarray | None]:
        """Points over the horizon (H·3P,) from ``state`` with the block tensions ``blocks``
        (num_blocks·m,), and their Jacobian (H·3P, num_blocks·m); NaN if a step fails.

        ``previous``: the ``last_rollout`` of a rollout that started one prediction step
        earlier, along a similar plan. Newton then starts step k from this rollout's last
        solution plus that rollout's increment from its step k to k + 1 (which carries the
        motion over the step while staying on this trajectory), with the internal forces moved
        for the difference in tensions
        (``ShootingProblem.predict_for_tensions``). Only the start
        changes, not the solution. Measured on 3 segments: 85 % of the steps' first Newton
        solves converge from it, 59 % from that rollout's states themselves and 77 % from the
        simulator's own extrapolation; the first-order prediction of those states from their
        input sensitivities was worse still (a residual of 20–50 at the first steps against
        ~10). The trace of this rollout is kept in ``last_rollout``."""
        bdf, sim, m = self.sim.bdf, self.sim, self.m
        # IPOPT's iterates may cross the bounds by round-off; tendons cannot push
        V = np.clip(np.asarray(blocks, float), 0.0, None).reshape(self.num_blocks, m)
        sim.restore_state(state)
        sim.newton.forget_jacobian()  # a rollout is a function of (state, blocks) alone
        Y = np.full((self.horizon, self.ny), np.nan)
        S = np.zeros((self.horizon, self.ny, self.nv)) if sensitivities else None
        Sh = np.zeros((AUX * sim.problem.num_hist, self.nv))
        Sa_prev = np.zeros_like(Sh)
        states: list[np.ndarray] = []
        steps = V[self.block_of_step]
        self.last_rollout = RolloutTrace(states, steps)
        try:
            for k, b in enumerate(self.block_of_step):
                before = sim.save_state()
                guess = None if previous is None else self._newton_start(
                    k, before, steps[k], previous)
                sim.advance(V[b], guess)
                x = sim.save_state()["x"]
                states.append(x)
                if not sensitivities:
                    Y[k] = self.points()
                    continue
                h = np.asarray(before["hist"], float)
                # later blocks have no effect yet (causal): directions of blocks 0..b only
                cols = (b + 1) * m
                eye, zero = np.eye(m), np.zeros((m, m))
                Eu = [eye if c == b * m else zero for c in range(0, cols, m)]
                F_dot = np.hstack([self._residual_tangent(x, V[b], h, bdf.c0, E, Sh[:, c:c + m])[0]
                                   for E, c in zip(Eu, range(0, cols, m), strict=True)])
                J = sim.residual_jacobian(x, V[b], h, bdf.c0)
                Sx = -dense_solve(*dense_lu(J), F_dot)
                Sa = np.zeros_like(Sh)
                for E, c in zip(Eu, range(0, cols, m), strict=True):
                    y, _, sa, sy = self._output_tangent(x, V[b], h, bdf.c0, Sx[:, c:c + m], E,
                                                        Sh[:, c:c + m])
                    Sa[:, c:c + m], S[k][:, c:c + m] = sa, sy
                Y[k] = y.ravel()
                Sh = (bdf.c1 + bdf.c0 * bdf.d1) * Sa + bdf.c2 * Sa_prev + bdf.d1 * Sh
                Sa_prev = Sa
            self.last_rollout.final_state = sim.save_state()
            if sensitivities:
                self.last_rollout.final_sensitivity = (Sh, Sa_prev)
        except (SimulationError, np.linalg.LinAlgError):
            self.steps_failed += 1
            Y[:] = np.nan
        sim.restore_state(state)
        return Y.ravel(), (None if S is None else S.reshape(-1, self.nv))
