"""Static equilibrium of a tendon robot: compiled multiple shooting + Newton + continuation."""

from __future__ import annotations

from typing import Any

import numpy as np

from rodocp._buffered import BufferedFunction, newton_functions
from rodocp.compile import compiled_functions
from rodocp.robot import Robot
from rodocp.rod.newton import NewtonResult, NewtonSolver
from rodocp.rod.parameters import parameter_vector, topology, topology_label
from rodocp.rod.shooting import ShootingProblem
from rodocp.shape import Shape, shape_from_nodes

__all__ = ["StaticsSolver", "StaticsError", "solve_statics"]


class StaticsError(RuntimeError):
    """The static equilibrium could not be found."""


class StaticsSolver:
    """Compiled static solver of one robot (each solve starts from a fresh Jacobian, so that
    its solution depends on its arguments only).

    Parameters
    ----------
    robot
        The robot.
    intervals_per_segment
        Shooting intervals per segment (≥ 1).
    tol
        Newton tolerance on the max-norm of the shooting residual.
    """

    def __init__(self, robot: Robot, *, intervals_per_segment: int = 1, tol: float = 1e-9):
        self.robot = robot
        self.problem = ShootingProblem(robot, dynamic=False, per_segment=intervals_per_segment)
        # statics is the same for both rod dynamics: one compiled solver serves both
        # keyed by the topology: a robot differing only in its parameters reuses the code
        key = {"topology": topology(robot.for_statics()), "kind": "statics",
               "intervals_per_segment": intervals_per_segment}
        self.functions, self.compile_info = compiled_functions(
            key, self.problem.build, label=topology_label("statics", robot))
        self.params = parameter_vector(robot)
        self._residual = BufferedFunction(self.functions["residual"], self.params)
        self._residual_jacobian = BufferedFunction(self.functions["residual_jacobian"],
                                                   self.params)
        self._profile = BufferedFunction(self.functions["profile"], self.params)
        self.newton = NewtonSolver(tol=tol, max_iter=40,
                                   bandwidths=self._residual_jacobian.bandwidths(1))
        self._node_s = self.problem.node_arclength()
        self._cols = self.problem.shape_columns()
        self._aux_cols = self.problem.aux_node_columns()
        self.last_result: NewtonResult | None = None

    # -- numeric wrappers ----------------------------------------------------------------------
    def _newton(self, x0: np.ndarray, tau: np.ndarray) -> NewtonResult:
        residual, residual_jacobian = newton_functions(self._residual,
                                                       self._residual_jacobian, tau)
        x0, F0 = self.problem.aligned_start(x0, residual)
        return self.newton.solve(x0, residual, residual_jacobian, F0=F0)

    def unknowns_from_shape(self, shape: Shape) -> np.ndarray:
        """Shooting unknowns of a Shape of this robot (for warm starts)."""
        return self.problem.unknowns_from_shape(shape)

    def shape(self, x: np.ndarray, tau: np.ndarray) -> Shape:
        """The Shape of the shooting solution ``x``."""
        nodes, aux = self._profile(x, tau)
        return shape_from_nodes(nodes[:, self._cols], aux[6:9, self._aux_cols], self._node_s,
                                tau, self.robot.segment_node_index)

    # -- solving -------------------------------------------------------------------------------
    def solve_unknowns(self, tensions: Any, x0: np.ndarray | None = None) -> np.ndarray:
        """Shooting unknowns of the equilibrium, with continuation in tension as fallback."""
        tau = self.robot.check_tensions(tensions)
        x_start = self.problem.curvature_guess(tau) if x0 is None else np.asarray(x0, float)
        # a fresh Jacobian every solve: the one kept from an earlier solve made the solution
        # depend, to the tolerance, on what this process solved before (a comparison's runs
        # differed by 1e-9 with the order of their targets), and it could lead Newton astray
        # (a 50 g tip payload: 10 iterations fresh, 92 without convergence after a reset)
        self.newton.forget_jacobian()
        result = self._newton(x_start, tau)
        if not result.converged:
            result = self._continuation(tau)
        self.last_result = result
        if not result.converged:
            raise StaticsError(
                f"statics of {self.robot.name!r} did not converge for tensions {tau.tolist()} "
                f"(residual {result.residual:.3g} after {result.iterations} iterations)")
        return result.x

    def _continuation(self, tau: np.ndarray) -> NewtonResult:
        """Follow λ·τ from λ = 0 (external loads only) to λ = 1 with adaptive steps."""
        self.newton.forget_jacobian()
        res = self._newton(self.problem.straight_guess(), 0.0 * tau)
        if not res.converged:
            return res
        lam, dlam, total_iters = 0.0, 0.25, res.iterations
        x, prev = res.x, None  # prev: (λ, x) of the solution before, for a secant predictor
        while lam < 1.0 and dlam > 1e-4 and total_iters < 5000:
            nxt = min(1.0, lam + dlam)
            guess = x if prev is None else x + (x - prev[1]) * (nxt - lam) / (lam - prev[0])
            self.newton.forget_jacobian()
            res = self._newton(guess, nxt * tau)
            total_iters += res.iterations
            if res.converged:
                prev, lam, x = (lam, x), nxt, res.x
                dlam *= 1.5
            else:
                dlam *= 0.5
        res.iterations = total_iters
        # a path that stopped short converged at λ < 1: a solution for other tensions
        res.converged = lam == 1.0
        return res

    def solve(self, tensions: Any, initial_guess: Shape | None = None) -> Shape:
        """Static Shape for ``tensions`` (N), optionally warm-started from a previous Shape."""
        tau = self.robot.check_tensions(tensions)
        x0 = None
        if initial_guess is not None:
            x0 = self.problem.predict_for_tensions(self.unknowns_from_shape(initial_guess),
                                                   initial_guess.tensions, tau)
        return self.shape(self.solve_unknowns(tau, x0), tau)


_SOLVERS: dict[str, StaticsSolver] = {}
_STATICS_KEY: dict[str, str] = {}  # robot's spec hash → its statics variant's


def statics_solver(robot: Robot) -> StaticsSolver:
    """The (process-wide, cached) default StaticsSolver of a robot."""
    spec = robot.spec_hash()
    key = _STATICS_KEY.get(spec)
    if key is None:  # building the statics variant and hashing it cost ~1 ms: once per robot
        key = _STATICS_KEY[spec] = robot.for_statics().spec_hash()
    if key not in _SOLVERS:
        _SOLVERS[key] = StaticsSolver(robot)
    return _SOLVERS[key]


def solve_statics(robot: Robot, tensions: Any, *, initial_guess: Shape | None = None) -> Shape:
    """Static equilibrium shape of ``robot`` under tendon ``tensions``.

    Parameters
    ----------
    robot
        The robot (see :func:`rodocp.load_robot`).
    tensions
        Tendon tensions in N, ordered by segment then tendon, all ≥ 0.
    initial_guess
        A previous Shape of the same robot to start Newton from (warm start).

    Returns
    -------
    Shape
        Backbone positions, rotations, internal force/moment and curvature at every node.

    Raises
    ------
    ValueError
        For a tension vector of the wrong length, negative or non-finite tensions.
    StaticsError
        If neither Newton nor continuation in tension converges.
    """
    return statics_solver(robot).solve(tensions, initial_guess)
