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
from rodocp.rod.newton import NewtonSolver, max_norm
from rodocp.rod.parameters import parameter_vector, topology, topology_label
from rodocp.rod.relaxation import relaxation_start
from rodocp.rod.shooting import ShootingProblem
from rodocp.rod.statics import statics_solver
from rodocp.shape import Shape, shape_from_nodes

__all__ = ["BDFAlpha", "SimulationError", "Simulator", "StepStats", "default_intervals"]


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
    """Newton iterations (over every continuation stage, when one was needed)."""
    jacobian_evaluations: int
    residual: float
    seconds: float
    start: str = "extrapolation"
    """Newton's start: ``"extrapolation"``, ``"relaxation"``, ``"compression"`` or
    ``"guess"`` (see :meth:`Simulator.advance`)."""
    retried: bool = False
    """Whether the first Newton failed and exact Newton from the same start ran (the first
    fallback)."""
    substeps: int = 0
    """Backward-Euler sub-steps of the last resort (0: the step is the BDF-α step)."""


def default_intervals(robot: Robot) -> int:
    """Shooting intervals per segment of a :class:`Simulator` by default.

    The full physics: 4. Its step's arclength ODE carries the tendons' compression (up to
    24 N on a rod whose Euler load is ~0.4 N) and the inertia c0²ρA, whose modes grow along
    an interval like exp(λ L) with λ ≈ 8–12 /m; on half-metre intervals Newton's basin
    after a jump in tensions was too small (3-segment bang-bang: 17 of 20 runs failed with 2
    intervals per segment, 0 of 20 with 4; ramp-and-hold 1.09× / 1.10× the time per step on 1 /
    3 segments in ``benchmarks/intervals.py``, the same solution to 2e-10 m). The paper's
    dynamics: 2 (its failures came from the start, not the conditioning: 5 or 10 intervals did
    not help)."""
    return 4 if robot.translational_inertia else 2


class Simulator:
    """Time-stepping simulator of a tendon robot (the plant of every later experiment).

    Parameters
    ----------
    robot
        The robot.
    dt
        Time step in s (the paper: 0.01).
    intervals_per_segment
        Shooting intervals per segment; None: :func:`default_intervals` (4 on the full physics,
        2 on the paper's dynamics). The solution does not depend on it (the RK4 grid is the
        nodes'), only the conditioning of Newton's problem does.
    tol
        Newton tolerance on the max-norm of the residual.
    max_iter
        Newton iterations per step before the step is declared failed.
    reuse_jacobian
        Reuse the Jacobian across Newton iterations and steps (fallback: full Newton).
    globalize
        When Newton from the start fails, retry with exact Newton and then reach t + dt by
        backward-Euler sub-steps before raising (off: fail fast, e.g. inside an optimizer
        that can shorten its step instead).
    newton_steps
        Newton's Jacobian comes from arclength sensitivities integrated with about this many
        RK4 steps per segment instead of one per node (None: the exact Jacobian). The solution
        is the same, since the residual decides convergence; the Jacobian costs a fraction.
        A step that fails with it is retried with exact Jacobians before any fallback.

    Every step solves the same discrete BDF-α problem; what makes it robust is where Newton
    starts (see :meth:`advance`), which does not change the answer. Should Newton from there
    fail, exact Newton retries from the same start, and the last resort reaches t + dt by
    backward-Euler sub-steps at the applied tensions (first-order for that step, counted in
    :attr:`StepStats.substeps`). An accepted step always solves its residual at the tensions
    it was given (:meth:`step_residual`).

    Examples
    --------
    >>> sim = Simulator(load_robot("tendon_1seg"), dt=0.01)   # doctest: +SKIP
    >>> sim.reset()
    >>> shape = sim.step([2.0, 0.0, 0.0])
    """

    def __init__(self, robot: Robot, dt: float = 0.01, *, intervals_per_segment: int | None = None,
                 tol: float = 1e-9, max_iter: int = 25, reuse_jacobian: bool = True,
                 globalize: bool = True, newton_steps: int | None = 10):
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite number > 0 s, got {dt!r}")
        self.robot, self.dt = robot, float(dt)
        if intervals_per_segment is None:
            intervals_per_segment = default_intervals(robot)
        self.bdf = BDFAlpha(self.dt, robot.alpha)
        self.problem = ShootingProblem(robot, dynamic=True, per_segment=intervals_per_segment,
                                       newton_steps=newton_steps)
        # keyed by the topology: a robot differing only in its parameters reuses the code
        key = {"topology": topology(robot), "kind": "dynamics",
               "intervals_per_segment": intervals_per_segment, "newton_steps": newton_steps}
        self.functions, self.compile_info = compiled_functions(
            key, self._build, label=topology_label("dynamics", robot))
        self.params = parameter_vector(robot)
        fn, p = self.functions, self.params
        self._residual = BufferedFunction(fn["residual"], p)
        self._residual_jacobian = BufferedFunction(fn["residual_jacobian"], p)
        self._newton_jacobian = BufferedFunction(
            fn.get("newton_jacobian", fn["residual_jacobian"]), p)
        self._profile_function = BufferedFunction(fn["profile"], p)
        self._relaxation = (BufferedFunction(fn["relaxation_start"], p)
                            if "relaxation_start" in fn else None)
        self.statics = statics_solver(robot)  # shared, compiled once per robot
        self._static_layout = ShootingProblem(robot, dynamic=False,
                                              per_segment=intervals_per_segment)
        bands = [f.bandwidths(1) for f in (self._residual_jacobian, self._newton_jacobian)]
        # a cheap approximate Jacobian is worth refreshing sooner than an exact one (measured)
        cheap = "newton_jacobian" in self.functions
        self.newton = NewtonSolver(tol=tol, max_iter=max_iter, reuse=reuse_jacobian,
                                   chord_contraction=0.1 if cheap else 0.3,
                                   bandwidths=tuple(np.max(bands, axis=0).tolist()))
        self.globalize = globalize
        # the fallbacks' Newton: exact Jacobians, fresh at every iteration, a longer budget
        self._stage_newton = NewtonSolver(tol=tol, max_iter=max(60, max_iter), reuse=False,
                                          bandwidths=self.newton.bandwidths)
        self._cols = self.problem.shape_columns()
        self._aux_cols = self.problem.aux_node_columns()
        self._node_s = self.problem.node_arclength()
        self.last_stats: StepStats | None = None
        self._state: dict[str, Any] | None = None

    def _build(self) -> dict:
        """The step's compiled functions; the paper's dynamics adds its relaxation start."""
        functions = self.problem.build()
        if not self.robot.translational_inertia:
            functions["relaxation_start"] = relaxation_start(self.problem)
        return functions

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
        :attr:`shape` when needed): the inner loop of predictive controllers.

        Newton starts from the start nearest the step's solution, by what the dynamics says:

        * the paper's dynamics (quasi-static with the Kelvin–Voigt lag): the relaxation start
          (``rodocp.rod.relaxation``), the curvature the step's own moment law gives for
          the new tensions and history; the rod moves up to a metre in a step after a jump
          in tensions, and this start follows it;
        * the full physics: the extrapolation of the last three solutions (smooth inputs), or,
          when the tensions jumped (its residual is large), the last solution with the
          backbone's compression moved to the new tensions, which an inextensible backbone
          and massless tendons carry at once while inertia holds the pose and the moments;
        * ``guess``, when given (e.g. a rollout of similar inputs), replaces both.

        If Newton fails from there, the fallbacks take over (unless ``globalize`` is off):
        exact Newton from the same start, then backward-Euler sub-steps.
        """
        st = self._require()
        tau = self.robot.check_tensions(tensions)
        c0, hist = self.bdf.c0, st["hist"]
        t0 = time.perf_counter()
        residual, residual_jacobian = self._newton_functions(tau, hist, c0)
        starts = self._starts(st, tau, hist, c0, guess, residual)
        name, x0, F0 = starts[0]
        # the full physics' first attempt unscaled, as before the row scales existed: its rows
        # stay O(1–10) on smooth inputs, and the hot path keeps its cost; the fallbacks scale
        scales = None if self.robot.translational_inertia else self._row_scales(x0)
        result = self.newton.solve(x0, residual, residual_jacobian, F0=F0,
                                   scale=scales[0] if scales else None,
                                   merit_scale=scales[1] if scales else None)
        retried, substeps = False, 0
        used = (hist, c0)  # the (history, c0) the accepted solution solved
        if not result.converged and self.globalize:
            self.newton.forget_jacobian()
            effort = [result.iterations, result.jacobian_evaluations]
            # exact Jacobians and a longer budget from the same start (5-segment bang-bang:
            # 26 damped iterations where the chord steps' 25 did not converge), then sub-steps
            scale, merit = scales or self._row_scales(x0)
            exact = self._newton_functions(tau, hist, c0, exact=True)
            result = self._stage_newton.solve(x0, *exact, F0=F0, scale=scale, merit_scale=merit)
            retried = True
            effort[0] += result.iterations
            effort[1] += result.jacobian_evaluations
            if not result.converged:
                result, sub_used, substeps = self._substep_fallback(st, tau, scale, merit)
                effort[0] += result.iterations
                effort[1] += result.jacobian_evaluations
                used = sub_used if result.converged else used
            result.iterations, result.jacobian_evaluations = effort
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
            "shape": None, "solved": used,
        }
        self.last_stats = StepStats(result.iterations, result.jacobian_evaluations,
                                    result.residual, time.perf_counter() - t0, name, retried,
                                    substeps)

    def step_residual(self, tensions: Any = None) -> float:
        """The last step's residual at ``tensions`` (default: the tensions it was given), in
        Newton's convergence norm ``max_i |F_i| / max(1, |x_i|)``, with the history and c0 that
        step solved (the BDF-α step's, or the last backward-Euler sub-step's).

        An accepted step is ≤ the tolerance (≤ 1000× it where Newton's step fell below
        rounding); a larger value at the applied tensions would be a wrong step. The
        hostile-input battery (``benchmarks/robustness.py``) checks every step with it.
        """
        st = self._require()
        if "solved" not in st:
            raise RuntimeError("no step taken since the last reset")
        tau = st["tau"] if tensions is None else self.robot.check_tensions(tensions)
        F = self._residual(st["x"], tau, *st["solved"])[0].ravel()
        return max_norm(F / self._row_scales(st["x"])[0])

    def _starts(self, st: dict[str, Any], tau: np.ndarray, hist, c0: float,
                guess: np.ndarray | None, residual) -> list[tuple]:
        """Newton's starts (name, x, F(x)) for this step, the one to use first in front."""
        if guess is not None:
            x, F = self.problem.aligned_start(np.asarray(guess, float), residual, max_gap=0.1)
            return [("guess", x, residual(x) if F is None else F)]
        if self._relaxation is not None:  # the paper's dynamics
            x = self._relaxation(tau, hist, c0)[0].ravel()
            return [("relaxation", x, residual(x))]
        x = self._predict(st, tau)
        # the extrapolation is consistent (pose gaps ~1e-2): aligning it costs more Newton
        # iterations than it saves; only a far-off guess is aligned
        x, F = self.problem.aligned_start(x, residual, max_gap=0.1)
        F = residual(x) if F is None else F
        # ramps: the extrapolation's max |F| is ~0.1 (3 segments, median); after a jump in
        # tensions ~1e2, where the compression start gives ~30 and converges (measured)
        if max_norm(F) <= 1.0:
            return [("extrapolation", x, F)]
        x_c = self.problem.compression_for_tensions(st["x"], st["tau"], tau)
        return sorted([("extrapolation", x, F), ("compression", x_c, residual(x_c))],
                      key=lambda s: max_norm(s[2]))

    def _row_scales(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Scales of the residual's rows for Newton's convergence test and for its merit.

        Convergence: max(1, |x_i|) for the continuity rows (row i of them matches unknown
        6 + i), 1 for the free-end rows. On the paper's dynamics the velocities reach hundreds
        of m/s and rad/s along the 5-segment rod under bang-bang tensions (the shape moves
        that fast); their rows' rounding floor is then above an absolute 1e-9, and Newton
        stalled at 1e-8–1e-7 (8 of 20 bang-bang runs).

        Merit: the same, with the velocity rows weighted 1e-3 on the paper's dynamics. There
        q feeds nothing back and ω only through the rotary inertia, so the velocities follow
        the pose; their bilinear terms (u × ω with |ω| ~ 1e2) otherwise cut every line-search
        step of the pose to a few per cent (measured: 40 damped iterations not converged
        against 19 converged)."""
        rows = np.ones(self.problem.num_unknowns)
        rows[:-6] = np.maximum(1.0, np.abs(x[6:]))
        if self.robot.translational_inertia:
            return rows, rows
        merit = rows.copy()
        velocities = merit[:-6].reshape(-1, self.problem.nx)[:, STATIC_STATE:]
        velocities *= 1e3
        return rows, merit

    def _substep_fallback(self, st: dict[str, Any], tau: np.ndarray, scale: np.ndarray,
                          merit: np.ndarray):
        """Reach t + dt by 2, 4, … backward-Euler sub-steps when the BDF-α step fails.

        Each sub-step is the same residual with c0 = 1/h and history −x_j/h (backward Euler
        from the sub-step's start), with tensions interpolated linearly; no extra compiled code.
        The BDF-α history then continues from the state reached, as after a normal step. The
        step is first-order accurate instead of second, and L-stable: the last resort of the
        full physics, whose rod can be whipped to metres per second by tensions that jump every
        step, where the BDF-α step's Newton basin then shrinks below any start.
        """
        result, iters, jacs = None, 0, 0
        for n in (2, 4, 8):
            x, aux = st["x"], st["aux"]
            h = self.dt / n
            ok = True
            for j in range(n):
                tau_j = st["tau"] + (j + 1) / n * (tau - st["tau"])
                hist_j = -aux / h
                functions = self._newton_functions(tau_j, hist_j, 1 / h, exact=True)
                if self._relaxation is not None:  # the paper's dynamics: its own start
                    x = self._relaxation(tau_j, hist_j, 1 / h)[0].ravel()
                result = self._stage_newton.solve(x, *functions, scale=scale,
                                                  merit_scale=merit)
                iters += result.iterations
                jacs += result.jacobian_evaluations
                if not result.converged:
                    ok = False
                    break
                x = result.x
                _, aux = self._profile(x, tau_j, hist_j, 1 / h)
            if ok:
                break
        # the effort of every sub-step tried, not only of the last solve
        result.iterations, result.jacobian_evaluations = iters, jacs
        return (result, (hist_j, 1 / h), n) if ok else (result, None, 0)

    def residual_jacobian(self, x: np.ndarray, tau: np.ndarray, hist, c0: float) -> np.ndarray:
        """∂F/∂x (dense) of the step residual F(x; τ, hist, c0) that :meth:`step` solves."""
        return self._residual_jacobian(x, tau, hist, c0)[1]

    def _newton_functions(self, tau: np.ndarray, hist, c0: float, exact: bool = False):
        """The step's residual x ↦ F and x ↦ (F, ∂F/∂x) as numpy, for the Newton solver
        (∂F/∂x approximate unless ``exact``)."""
        jacobian = self._residual_jacobian if exact else self._newton_jacobian
        return newton_functions(self._residual, jacobian, tau, hist, c0)
