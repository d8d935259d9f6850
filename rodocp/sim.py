"""The :class:`Simulator`: stateful BDF-α stepping of the compiled rod dynamics.

Each time step is a boundary-value problem in arclength (the same multiple-shooting residual as
statics, with velocities and the BDF-α history), solved by Newton with Jacobian reuse across
iterations and steps. Time derivatives are x_t ≈ c0·x + x_h with (Till, Aloi & Rucker 2019)

    c0 = (1.5 + α) / (dt (1 + α)),  c1 = −2/dt,  c2 = (0.5 + α) / (dt (1 + α)),  d1 = α / (1 + α),
    x_h ← (c1 + c0 d1) x + c2 x_prev + d1 x_h.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from rodocp._buffered import BufferedFunction, newton_functions
from rodocp.compile import compiled_functions
from rodocp.robot import Robot
from rodocp.rod.model import AUX, DYNAMIC_STATE, STATIC_STATE
from rodocp.rod.newton import NewtonResult, NewtonSolver
from rodocp.rod.shooting import ShootingProblem
from rodocp.rod.statics import StaticsError, statics_solver
from rodocp.shape import Shape, shape_from_nodes

__all__ = ["BDFAlpha", "SimulationError", "Simulator", "StepStats"]


class SimulationError(RuntimeError):
    """A time step did not converge; the simulator stays at its last good state."""


@dataclass(frozen=True)
class BDFAlpha:
    """BDF-α coefficients for a time step ``dt`` and parameter ``alpha`` (−0.5 ≤ α ≤ 0)."""

    dt: float
    alpha: float

    @property
    def c0(self) -> float:
        return (1.5 + self.alpha) / (self.dt * (1.0 + self.alpha))

    @property
    def c1(self) -> float:
        return -2.0 / self.dt

    @property
    def c2(self) -> float:
        return (0.5 + self.alpha) / (self.dt * (1.0 + self.alpha))

    @property
    def d1(self) -> float:
        return self.alpha / (1.0 + self.alpha)

    def next_history(self, x: np.ndarray, x_prev: np.ndarray, x_h: np.ndarray) -> np.ndarray:
        """History for the next step after solving ``x``."""
        return (self.c1 + self.c0 * self.d1) * x + self.c2 * x_prev + self.d1 * x_h


@dataclass(frozen=True)
class StepStats:
    """Solver statistics of the last step."""

    iterations: int
    jacobian_evaluations: int
    residual: float
    seconds: float
    substeps: int = 0
    """Backward-Euler sub-steps used by the fallback (0: a normal BDF-α step)."""
    continuation: int = 0
    """Tension-continuation stages used to reach this (exact BDF-α) step (0: none needed)."""


class Simulator:
    """Time-stepping simulator of a tendon robot (the plant of every later experiment).

    Parameters
    ----------
    robot
        The robot.
    dt
        Time step in s (the paper: 0.01).
    intervals_per_segment
        Shooting intervals per segment.
    tol
        Newton tolerance on the max-norm of the residual.
    max_iter
        Newton iterations per step before the step is declared failed.
    reuse_jacobian
        Reuse the Jacobian across Newton iterations and steps (fallback: full Newton).
    substep_fallback
        When Newton and tension continuation fail, try 2, 4, 8 backward-Euler sub-steps before
        raising (off: fail fast, e.g. inside an optimizer that can shorten its step instead).
    newton_steps
        Newton's Jacobian comes from arclength sensitivities integrated with about this many
        RK4 steps per segment instead of one per node (None: the exact Jacobian). The solution
        is the same, since the residual decides convergence; the Jacobian costs a fraction.
        A step that fails with it is retried with exact Jacobians before any fallback.

    A step whose Newton fails from the predicted start, from the last solution and from the
    static equilibrium of the new tensions (at rest) is retried by continuation in the
    tensions: the same BDF-α step (same history and c0) is solved for
    tensions moved 1/n, 2/n, … of the way (n = 2, 4, 8), each from the solution before. Only
    the start changes, so the accepted solution is the exact BDF-α step.

    Examples
    --------
    >>> sim = Simulator(load_robot("tendon_1seg"), dt=0.01)   # doctest: +SKIP
    >>> sim.reset()
    >>> shape = sim.step([2.0, 0.0, 0.0])
    """

    def __init__(self, robot: Robot, dt: float = 0.01, *, intervals_per_segment: int = 2,
                 tol: float = 1e-9, max_iter: int = 25, reuse_jacobian: bool = True,
                 substep_fallback: bool = True, newton_steps: int | None = 10):
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite number > 0 s, got {dt!r}")
        self.robot, self.dt = robot, float(dt)
        self.bdf = BDFAlpha(self.dt, robot.alpha)
        self.problem = ShootingProblem(robot, dynamic=True, per_segment=intervals_per_segment,
                                       newton_steps=newton_steps)
        key = {"robot": robot.describe(), "kind": "dynamics",
               "intervals_per_segment": intervals_per_segment, "newton_steps": newton_steps}
        self.functions, self.compile_info = compiled_functions(
            key, self.problem.build, label=f"dynamics_{robot.name}")
        self._residual = BufferedFunction(self.functions["residual"])
        self._residual_jacobian = BufferedFunction(self.functions["residual_jacobian"])
        self._newton_jacobian = BufferedFunction(
            self.functions.get("newton_jacobian", self.functions["residual_jacobian"]))
        self._profile_function = BufferedFunction(self.functions["profile"])
        self.statics = statics_solver(robot)  # shared, compiled once per robot
        self._static_layout = ShootingProblem(robot, dynamic=False,
                                              per_segment=intervals_per_segment)
        bands = [f.bandwidths(1) for f in (self._residual_jacobian, self._newton_jacobian)]
        # a cheap approximate Jacobian is worth refreshing sooner than an exact one (measured)
        cheap = "newton_jacobian" in self.functions
        self.newton = NewtonSolver(tol=tol, max_iter=max_iter, reuse=reuse_jacobian,
                                   chord_contraction=0.1 if cheap else 0.3,
                                   bandwidths=tuple(np.max(bands, axis=0).tolist()))
        self.substep_fallback = substep_fallback
        self._cols = self.problem.shape_columns()
        self._aux_cols = self.problem.aux_node_columns()
        self._node_s = self.problem.node_arclength()
        self.last_stats: StepStats | None = None
        self._state: dict[str, Any] | None = None

    # -- state ---------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulation time in s."""
        return self._require()["t"]

    @property
    def step_count(self) -> int:
        """Steps taken since the last reset."""
        return self._require()["k"]

    @property
    def shape(self) -> Shape:
        """The current Shape."""
        st = self._require()
        if st["shape"] is None:  # built on first use: a rollout needs only the positions
            st["shape"] = self._shape(st["nodes"], st["aux"], st["tau"], st["t"])
        return st["shape"]

    @property
    def positions(self) -> np.ndarray:
        """Node positions of the current state, (N, 3) (``shape.positions`` without building
        the Shape)."""
        return self._require()["nodes"][0:3, self._cols].T

    def _require(self) -> dict[str, Any]:
        if self._state is None:
            raise RuntimeError("call Simulator.reset() before stepping")
        return self._state

    def save_state(self) -> dict[str, Any]:
        """An opaque copy of the simulator's state (solution, history, time) for
        :meth:`restore_state`: branch rollouts from one state, e.g. in a predictive controller."""
        return dict(self._require())

    def restore_state(self, state: dict[str, Any]) -> None:
        """Continue from a state saved by :meth:`save_state` (of this simulator)."""
        if state.get("x") is None or np.shape(state["x"]) != (self.problem.num_unknowns,):
            raise ValueError("state was not saved by this simulator")
        self._state = dict(state)

    def _dynamic_unknowns(self, x_static: np.ndarray) -> np.ndarray:
        """Append zero velocities to every interval start of a static solution."""
        parts = [x_static[0:6]]
        for i in range(1, len(self.problem.intervals)):
            off = 6 + STATIC_STATE * (i - 1)
            parts += [x_static[off:off + STATIC_STATE], np.zeros(DYNAMIC_STATE - STATIC_STATE)]
        return np.concatenate(parts)

    def _profile(self, x, tau, hist, c0) -> tuple[np.ndarray, np.ndarray]:
        """Node states and the BDF-α quantities at every stage point (AUX × num_hist)."""
        nodes, aux = self._profile_function(x, tau, hist, c0)
        return nodes, aux

    def _shape(self, nodes, aux, tau, t) -> Shape:
        u = aux[6:9, self._aux_cols]
        return shape_from_nodes(nodes[:, self._cols], u, self._node_s,
                                tau, self.robot.segment_node_index, time=t)

    def reset(self, tensions: Any = None) -> Shape:
        """Start at rest in the static equilibrium of ``tensions`` (default: all zero)."""
        tau = self.robot.check_tensions(
            np.zeros(self.robot.num_tendons) if tensions is None else tensions)
        self.statics.newton.forget_jacobian()  # reproducible: no state from earlier solves
        static = self.statics.solve(tau)
        x = self._dynamic_unknowns(self._static_layout.unknowns_from_shape(static))
        zero_hist = np.zeros((AUX, self.problem.num_hist))
        nodes, aux = self._profile(x, tau, zero_hist, 0.0)
        self.newton.forget_jacobian()
        shape = self._shape(nodes, aux, tau, 0.0)
        self._state = {
            "t": 0.0, "k": 0, "x": x, "tau": tau, "past": [(x, tau)] * 3,
            "aux": aux, "hist": -self.bdf.c0 * aux,  # at rest: x_t = c0 x + x_h = 0
            "nodes": nodes, "shape": shape,
        }
        return shape

    def _predict(self, st: dict[str, Any], tau: np.ndarray) -> np.ndarray:
        """Quadratic extrapolation of the last three solutions (and tensions); the deviation of
        the new tensions from their extrapolation moves the tendon compression and moment."""
        (x0, t0), (x1, t1), (x2, t2) = st["past"]
        x_ex = 3.0 * x0 - 3.0 * x1 + x2
        tau_ex = 3.0 * t0 - 3.0 * t1 + t2
        return self.problem.predict_for_tensions(x_ex, tau_ex, tau)

    def step(self, tensions: Any, guess: np.ndarray | None = None) -> Shape:
        """Advance one ``dt`` with the given tendon tensions and return the new Shape.

        ``guess``: a start for Newton (the step's shooting unknowns, e.g. from an earlier
        rollout of similar inputs); default: the extrapolation of the last steps. Only the
        start changes, not the solution.

        Raises
        ------
        SimulationError
            If Newton does not converge; the simulator keeps its last good state.
        """
        self.advance(tensions, guess)
        return self.shape

    def advance(self, tensions: Any, guess: np.ndarray | None = None) -> None:
        """:meth:`step` without building the new Shape (read :attr:`positions`, or
        :attr:`shape` when needed): the inner loop of predictive controllers."""
        st = self._require()
        tau = self.robot.check_tensions(tensions)
        c0 = self.bdf.c0
        hist = st["hist"]
        residual, residual_jacobian = self._newton_functions(tau, hist, c0)
        t0 = time.perf_counter()
        guess = self._predict(st, tau) if guess is None else np.asarray(guess, float)
        # the extrapolation is consistent (pose gaps ~1e-2): aligning it costs more Newton
        # iterations than it saves; only a far-off guess is aligned
        guess, F_guess = self.problem.aligned_start(guess, residual, max_gap=0.1)
        result = self.newton.solve(guess, residual, residual_jacobian, F0=F_guess)
        # fallbacks, with fresh exact Jacobians: from the last solution itself, and from the
        # static equilibrium of the new tensions at rest. After a large tension step the last
        # solution carries the jump's velocities (~1e2 in the unknowns), far from the next
        # step's, while the paper's quasi-static rod is near its static shape (measured:
        # 3-segment steps to U(0, 8) N that failed from the last solution converged from the
        # static start in 5 iterations): that start goes first for the paper's dynamics
        starts = [lambda: st["x"], lambda: self._static_start(tau)]
        if not self.robot.translational_inertia:
            starts.reverse()
        for start in starts:
            if result.converged:
                break
            result = self._solve_step(start(), tau, hist, c0)
        substeps, used = 0, (hist, c0)  # the (history, c0) the accepted solution solved
        stages = 0
        if not result.converged:
            result, stages = self._tension_continuation(st, tau, hist, c0)
        if not result.converged and self.substep_fallback:
            result, used, substeps = self._substep_fallback(st, tau)
        if not result.converged:
            self.newton.forget_jacobian()
            raise SimulationError(
                f"{self.robot.name}: step {st['k'] + 1} (t = {st['t'] + self.dt:.4f} s) did not "
                f"converge: residual {result.residual:.3g} after {result.iterations} Newton "
                f"iterations; the simulator stays at t = {st['t']:.4f} s")
        nodes, aux = self._profile(result.x, tau, *used)
        self._state = {
            "t": st["t"] + self.dt, "k": st["k"] + 1, "x": result.x, "tau": tau,
            "past": [(result.x, tau)] + st["past"][:2], "aux": aux,
            "hist": self.bdf.next_history(aux, st["aux"], hist), "nodes": nodes,
            "shape": None,
        }
        self.last_stats = StepStats(result.iterations, result.jacobian_evaluations,
                                    result.residual, time.perf_counter() - t0, substeps,
                                    stages)

    def _static_start(self, tau: np.ndarray) -> np.ndarray:
        """Unknowns of the static equilibrium at tensions ``tau`` with zero velocities (the
        statics solver's own continuation makes this start robust)."""
        try:
            static = self.statics.solve(tau, self.shape)
        except StaticsError:  # a start, not a result: then the last solution
            return self._require()["x"]
        return self._dynamic_unknowns(self._static_layout.unknowns_from_shape(static))

    def _solve_step(self, x0: np.ndarray, tau: np.ndarray, hist, c0) -> NewtonResult:
        """Newton on this step's residual at tensions ``tau`` (history ``hist``, ``c0``) from
        ``x0``, with a fresh Jacobian."""
        self.newton.forget_jacobian()
        return self.newton.solve(x0, *self._newton_functions(tau, hist, c0, exact=True))

    def residual_jacobian(self, x: np.ndarray, tau: np.ndarray, hist, c0: float) -> np.ndarray:
        """∂F/∂x (dense) of the step residual F(x; τ, hist, c0) that :meth:`step` solves."""
        return self._residual_jacobian(x, tau, hist, c0)[1]

    def _newton_functions(self, tau: np.ndarray, hist, c0: float, exact: bool = False):
        """The step's residual x ↦ F and x ↦ (F, ∂F/∂x) as numpy, for the Newton solver
        (∂F/∂x approximate unless ``exact``)."""
        jacobian = self._residual_jacobian if exact else self._newton_jacobian
        return newton_functions(self._residual, jacobian, tau, hist, c0)

    def _tension_continuation(self, st: dict[str, Any], tau: np.ndarray, hist, c0):
        """Solve this BDF-α step for tensions moved towards ``tau`` in 2, 4, 8 stages, each
        from the solution before (a better start, the same discrete step)."""
        result = None
        for n in (2, 4, 8):
            x = st["x"]
            for j in range(n):
                tau_j = st["tau"] + (j + 1) / n * (tau - st["tau"])
                result = self._solve_step(x, tau_j, hist, c0)
                if not result.converged:
                    break
                x = result.x
            if result.converged:
                self.newton.forget_jacobian()
                return result, n
        return result, 0

    def _substep_fallback(self, st: dict[str, Any], tau: np.ndarray):
        """Reach t + dt by 2, 4, … backward-Euler sub-steps when the BDF-α step fails.

        Each sub-step is the same residual with c0 = 1/h and history −x_j/h (backward Euler
        from the sub-step's start), with tensions interpolated linearly; no extra compiled code.
        The BDF-α history then continues from the state reached, as after a normal step. The
        step is first-order accurate instead of second, which is the price of not failing.
        """
        result = None
        for n in (2, 4, 8):
            x, aux = st["x"], st["aux"]
            h = self.dt / n
            ok = True
            for j in range(n):
                tau_j = st["tau"] + (j + 1) / n * (tau - st["tau"])
                hist_j = -aux / h
                result = self._solve_step(x, tau_j, hist_j, 1 / h)
                if not result.converged:
                    ok = False
                    break
                x = result.x
                _, aux = self._profile(x, tau_j, hist_j, 1 / h)
            if ok:
                self.newton.forget_jacobian()
                return result, (hist_j, 1 / h), n
        return result, None, 0
