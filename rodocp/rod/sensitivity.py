"""The simulated points' sensitivity to the robot's physical parameters, from the compiled code.

A trajectory of :class:`~rodocp.Simulator` from rest is a function of the parameter vector
``P`` (:func:`~rodocp.rod.parameters.parameter_vector`) through three implicit equations, each
differentiated by the implicit function theorem:

* the rest state: the step's residual with x_t ≡ 0 (c0 = 0, no history), which is the static
  equilibrium's with zero velocities, F(x; τ₀, 0, 0, P) = 0, so ∂x/∂P = −F_x⁻¹ F_P; the
  stage quantities a = a(x, τ₀, 0, 0, P) and the history −c0 a (at rest x_t = 0);
* every BDF-α step: F(x; τ, hist, c0, P) = 0, so ∂x/∂P = −F_x⁻¹ (F_hist ∂hist/∂P + F_P);
* the history recursion hist⁺ = (c1 + c0 d1) a + c2 a_prev + d1 hist, linear in the stage
  quantities.

Forward AD of the residuals and the profile (CasADi ``jtimes``) gives the products along any
directions of ``P``, generated and compiled once per topology, m directions (one per tendon)
per call; F_x is the step's exact Jacobian, factorized once per step for all directions. This
is what the calibration's least squares need: one sensitivity pass per Jacobian instead of
one simulation per parameter.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from rodocp._buffered import BufferedFunction
from rodocp.compile import compiled_functions
from rodocp.robot import Robot
from rodocp.rod.model import AUX
from rodocp.rod.newton import dense_lu, dense_solve
from rodocp.rod.parameters import parameter_names, topology, topology_label
from rodocp.shape import subsample_matrix

__all__ = ["ParameterSensitivity", "TrajectorySensitivity"]


class TrajectorySensitivity:
    """A trajectory's points and their sensitivity (:meth:`ParameterSensitivity.trajectory`)."""

    def __init__(self, points: np.ndarray, sensitivity: np.ndarray, steps: int,
                 exact: bool):
        self.points = points
        """Points after every step, (T, P, 3); NaN after a failed step."""
        self.sensitivity = sensitivity
        """∂points/∂directions, (T, P·3, k), points flattened row by row; zero after a failed
        step."""
        self.steps = steps
        """Steps that succeeded."""
        self.exact = exact
        """False if a step needed the simulator's backward-Euler sub-steps: the sensitivity
        then follows the BDF-α step, not the sub-steps that made the state."""


class ParameterSensitivity:
    """Trajectories of a robot from rest with their exact sensitivity to parameter directions.

    Parameters
    ----------
    robot
        The robot (its parameters are the point of linearization).
    dt
        Time step, s.
    points_per_segment
        Measured points per segment (:meth:`~rodocp.shape.Shape.subsample`).
    intervals_per_segment
        Shooting intervals of the simulator (None: its default).

    Examples
    --------
    >>> sens = ParameterSensitivity(robot, 0.01, points_per_segment=10)   # doctest: +SKIP
    >>> E = np.zeros((len(sens.params), 1)); E[sens.index("segment0.youngs_modulus")] = 1.0
    >>> out = sens.trajectory(tensions, E)    # out.sensitivity: ∂points/∂E, (T, 3P, 1)
    """

    def __init__(self, robot: Robot, dt: float, *, points_per_segment: int,
                 intervals_per_segment: int | None = None):
        from rodocp.sim import Simulator, default_intervals

        self.robot = robot
        per_segment = (default_intervals(robot) if intervals_per_segment is None
                       else intervals_per_segment)
        self.sim = Simulator(robot, dt=dt, intervals_per_segment=per_segment)
        self.params = self.sim.params
        self.names = parameter_names(robot)
        problem = self.sim.problem
        self.m = robot.num_tendons
        self.W = subsample_matrix(problem.node_arclength(), robot.segment_node_index,
                                  points_per_segment)
        self.ny = 3 * self.W.shape[0]
        key = {"topology": topology(robot), "kind": "parameter_tangents",
               "intervals_per_segment": per_segment, "points_per_segment": points_per_segment,
               "directions": self.m}
        funcs, self.compile_info = compiled_functions(
            key, self._build, label=topology_label("parameter_tangents", robot))
        p = self.params
        self._residual_tangent = BufferedFunction(funcs["residual_tangent"], p)
        self._output_tangent = BufferedFunction(funcs["output_tangent"], p)

    def index(self, name: str) -> int:
        """The entry of the parameter vector called ``name`` (e.g. ``"tendon2.offset"``)."""
        return self.names.index(name)

    def _build(self) -> dict[str, ca.Function]:
        """``residual_tangent`` (x, τ, hist, c0, S_h, E) ↦ F_hist S_h + F_P E and
        ``output_tangent`` (x, τ, hist, c0, S_x, S_h, E) ↦ (points, aux, ∂aux, ∂points),
        m directions each."""
        problem, m = self.sim.problem, self.m
        fn = problem.build()
        nx, nh = problem.num_unknowns, problem.num_hist
        P = ca.MX.sym("params", problem.num_params)
        E = ca.MX.sym("dparams", problem.num_params, m)
        tau = ca.MX.sym("tau", self.m)
        x, hv, c0 = ca.MX.sym("x", nx), ca.MX.sym("hist", AUX * nh), ca.MX.sym("c0")
        Sx, Sh = ca.MX.sym("dx", nx, m), ca.MX.sym("dhist", AUX * nh, m)
        hist = ca.reshape(hv, AUX, nh)
        F_dot = ca.jtimes(fn["residual"](x, tau, hist, c0, P), ca.vertcat(hv, P),
                          ca.vertcat(Sh, E))
        nodes, aux = fn["profile"](x, tau, hist, c0, P)
        pos = nodes[0:3, :][:, problem.shape_columns()]
        y = ca.vec(ca.mtimes(pos, ca.DM(self.W.T)))  # points (P, 3) flattened row by row
        out = ca.vertcat(ca.vec(aux), y)
        S_out = ca.jtimes(out, ca.vertcat(x, hv, P), ca.vertcat(Sx, Sh, E))
        na = AUX * nh
        return {
            "residual_tangent": ca.Function(
                "residual_tangent", [x, tau, hv, c0, Sh, E, P], [F_dot],
                ["x", "tau", "hist", "c0", "dhist", "dparams", "params"], ["dF"]),
            "output_tangent": ca.Function(
                "output_tangent", [x, tau, hv, c0, Sx, Sh, E, P],
                [y, aux, S_out[:na, :], S_out[na:, :]],
                ["x", "tau", "hist", "c0", "dx", "dhist", "dparams", "params"],
                ["points", "aux", "daux", "dpoints"]),
        }

    def _chunks(self, k: int):
        """Column slices of m directions covering k."""
        return [slice(j, min(j + self.m, k)) for j in range(0, k, self.m)]

    def _pad(self, a: np.ndarray) -> np.ndarray:
        """``a`` with zero columns up to m (the compiled code's directions)."""
        if a.shape[1] == self.m:
            return a
        return np.hstack([a, np.zeros((a.shape[0], self.m - a.shape[1]))])

    def trajectory(self, tensions: np.ndarray, directions: np.ndarray
                   ) -> TrajectorySensitivity:
        """Simulate from rest at ``tensions[0]`` with ``tensions[1:]`` and propagate the
        sensitivity of the points to ``directions`` of the parameter vector.

        Parameters
        ----------
        tensions
            (T + 1, m): the rest's tensions, then one row per step.
        directions
            (len(params), k): each column a direction in parameter space (e.g. the derivative
            of the parameter vector with respect to one fitted quantity).

        Returns
        -------
        TrajectorySensitivity
            Stops at the first failed step (the rest NaN / zero).
        """
        from rodocp.sim import SimulationError

        sim, bdf = self.sim, self.sim.bdf
        tensions = np.asarray(tensions, float)
        D = np.asarray(directions, float)
        if D.ndim != 2 or D.shape[0] != len(self.params):
            raise ValueError(f"directions must be ({len(self.params)}, k), got {D.shape}")
        k, T = D.shape[1], len(tensions) - 1
        chunks = self._chunks(k)
        Y = np.full((T, self.ny), np.nan)
        S = np.zeros((T, self.ny, k))
        tau0 = tensions[0]
        sim.reset(tau0)
        st = sim.save_state()
        x = st["x"]
        # the rest: the step's residual with x_t ≡ 0 (c0 = 0, no history) is the static one,
        # with zero velocities
        na = st["aux"].size
        rest = (np.zeros(na), 0.0)
        zero = np.zeros((na, self.m))
        F_dot = np.zeros((x.size, k))
        for c in chunks:
            F_dot[:, c] = self._residual_tangent(x, tau0, *rest, zero,
                                                 self._pad(D[:, c]))[0][:, :c.stop - c.start]
        J = sim.residual_jacobian(x, tau0, np.zeros_like(st["aux"]), 0.0)
        Sx = -dense_solve(*dense_lu(J), F_dot)
        Sa = np.zeros((na, k))
        for c in chunks:
            _, _, sa, _ = self._output_tangent(x, tau0, *rest, self._pad(Sx[:, c]), zero,
                                               self._pad(D[:, c]))
            Sa[:, c] = sa[:, :c.stop - c.start]
        Sh, Sa_prev = -bdf.c0 * Sa, Sa
        exact, steps = True, 0
        for j in range(T):
            before = sim.save_state()
            tau = tensions[j + 1]
            try:
                sim.advance(tau)
            except SimulationError:
                break
            exact &= sim.last_stats.substeps == 0
            x = sim.save_state()["x"]
            h = np.asarray(before["hist"], float).ravel(order="F")
            F_dot = np.zeros((x.size, k))
            for c in chunks:
                n = c.stop - c.start
                F_dot[:, c] = self._residual_tangent(x, tau, h, bdf.c0, self._pad(Sh[:, c]),
                                                     self._pad(D[:, c]))[0][:, :n]
            Sx = -dense_solve(*dense_lu(sim.residual_jacobian(x, tau, before["hist"],
                                                              bdf.c0)), F_dot)
            Sa = np.zeros_like(Sh)
            for c in chunks:
                n = c.stop - c.start
                y, _, sa, sy = self._output_tangent(x, tau, h, bdf.c0, self._pad(Sx[:, c]),
                                                    self._pad(Sh[:, c]), self._pad(D[:, c]))
                Sa[:, c], S[j][:, c] = sa[:, :n], sy[:, :n]
            Y[j] = y.ravel()
            Sh = (bdf.c1 + bdf.c0 * bdf.d1) * Sa + bdf.c2 * Sa_prev + bdf.d1 * Sh
            Sa_prev = Sa
            steps += 1
        return TrajectorySensitivity(Y.reshape(T, -1, 3), S, steps, exact)
