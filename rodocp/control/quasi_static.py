"""Quasi-static baseline controller: inverse statics with a Δu penalty, solved by IPOPT.

Every step it solves

    min_u  Σ_i w_i ‖p_i(u) − p_i*‖² + r ‖u − u_prev‖²   s.t.  0 ≤ u ≤ u_max,

where p_i(u) are the measured backbone points of the *static* shape at tensions u (the physics
model, :class:`~rodocp.rod.statics.StaticsSolver`), p* the target. The statics solve enters
CasADi's IPOPT as a :class:`casadi.Callback` whose Jacobian is formed from warm-started statics
solves (forward differences in u), and IPOPT uses a limited-memory Hessian. It ignores the
robot's dynamics: what the comparison with MPC shows is what a dynamic model is worth. It
also never reads the measurement (``control`` ignores it): it is feed-forward inverse statics
of the robot it was built from, which is why the tables call it "inverse statics,
feed-forward".

Note that equal tension added to all tendons of a segment does not change a straight-tendon
robot's shape (only its compression), so the tensions are determined only up to that common
mode; the Δu penalty picks the change closest to the previous input.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from rodocp.control.linear_mpc import ControlStep
from rodocp.control.targets import Measurement, Target
from rodocp.robot import Robot
from rodocp.rod.statics import StaticsError, statics_solver

__all__ = ["QuasiStaticController", "inverse_statics"]


class _StaticPoints(ca.Callback):
    """u ↦ the static shape's measured points (flattened), with a finite-difference Jacobian."""

    def __init__(self, robot: Robot, points_per_segment: int, step: float = 1e-6):
        ca.Callback.__init__(self)
        self.solver = statics_solver(robot)
        self.pps, self.step, self.m = points_per_segment, step, robot.num_tendons
        self.ny = 3 * robot.num_segments * points_per_segment
        self.guess = None
        self.solves = 0
        self._jac = None
        self.construct("static_points", {})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.m, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.ny, 1)

    def start(self) -> None:
        """Forget the warm start and the statics solver's kept Jacobian: what follows is a
        function of its inputs alone, not of what the process solved before (the
        finite-difference Jacobian turns Newton's tolerance-level differences into 1e-5
        relative differences of IPOPT's solution)."""
        self.guess = None
        self.solver.newton.forget_jacobian()

    def points(self, u: np.ndarray) -> np.ndarray:
        shape = self.solver.solve(np.clip(u, 0.0, None), initial_guess=self.guess)
        self.guess = shape
        self.solves += 1
        return shape.subsample(self.pps).ravel()

    def jacobian(self, u: np.ndarray, p0: np.ndarray) -> np.ndarray:
        J = np.empty((self.ny, self.m))
        base = self.guess
        for j in range(self.m):
            h = self.step * max(1.0, abs(u[j]))
            du = np.zeros(self.m)
            du[j] = h if u[j] + h >= 0 else -h
            self.guess = base
            J[:, j] = (self.points(u + du) - p0) / du[j]
        self.guess = base
        return J

    def eval(self, arg):
        return [ca.DM(self.points(np.asarray(arg[0]).ravel()))]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        outer = self

        class _Jac(ca.Callback):
            def __init__(self):
                ca.Callback.__init__(self)
                self.construct(name, opts)

            def get_n_in(self):
                return 2

            def get_n_out(self):
                return 1

            def get_sparsity_in(self, i):
                return ca.Sparsity.dense(outer.m if i == 0 else outer.ny, 1)

            def get_sparsity_out(self, i):
                return ca.Sparsity.dense(outer.ny, outer.m)

            def eval(self, arg):
                u, p0 = np.asarray(arg[0]).ravel(), np.asarray(arg[1]).ravel()
                return [ca.DM(outer.jacobian(u, p0))]

        self._jac = _Jac()  # CasADi keeps only a weak reference
        return self._jac


class QuasiStaticController:
    """Inverse statics each step (IPOPT), with the same interface as
    :class:`~rodocp.control.LinearMPC`.

    Parameters
    ----------
    robot
        The robot (its statics model is the controller's model).
    r
        Weight of ‖u − u_prev‖² relative to the point error (m² per N²).
    u_max
        Upper tension bound, N.
    points_per_segment
        Measured points per segment (as in the target).
    max_iter
        IPOPT iterations per step (each step warm-starts from the last input).
    """

    def __init__(self, robot: Robot, *, r: float = 1e-4, u_max: float = 8.0,
                 points_per_segment: int = 10, max_iter: int = 5, tol: float = 1e-10):
        if not (np.isfinite(r) and r >= 0):
            raise ValueError(f"r must be a finite number >= 0, got {r!r}")
        if not (np.isfinite(u_max) and u_max > 0):
            raise ValueError(f"u_max must be a positive number, got {u_max!r}")
        self.robot, self.r, self.u_max = robot, float(r), float(u_max)
        self.num_inputs = robot.num_tendons
        self.points_per_segment = points_per_segment
        self._points = _StaticPoints(robot, points_per_segment)
        u = ca.MX.sym("u", self.num_inputs)
        target = ca.MX.sym("target", self._points.ny)
        u_prev = ca.MX.sym("u_prev", self.num_inputs)
        n_pts = self._points.ny // 3
        J = ca.sumsqr(self._points(u) - target) / n_pts + self.r * ca.sumsqr(u - u_prev)
        self._nlp = ca.nlpsol("quasi_static", "ipopt",
                              {"x": u, "p": ca.vertcat(target, u_prev), "f": J},
                              {"ipopt.print_level": 0, "print_time": False,
                               "ipopt.hessian_approximation": "limited-memory",
                               "ipopt.max_iter": max_iter, "ipopt.tol": tol,
                               "ipopt.sb": "yes", "error_on_fail": False})
        self.target: np.ndarray | None = None

    def solve(self, target_points: np.ndarray, u_prev: np.ndarray,
              u0: np.ndarray | None = None) -> tuple[np.ndarray, bool, str]:
        """Tensions minimizing the static shape error (plus the Δu penalty); also success and
        IPOPT's status."""
        u0 = np.asarray(u_prev if u0 is None else u0, dtype=float)
        try:
            sol = self._nlp(x0=u0, p=np.concatenate([target_points.ravel(), u_prev]),
                            lbx=0.0, ubx=self.u_max)
        except (StaticsError, RuntimeError) as err:
            return u_prev.copy(), False, f"statics failed: {err}"
        stats = self._nlp.stats()
        u = np.clip(sol["x"].full().ravel(), 0.0, self.u_max)
        status = stats["return_status"]
        ok = bool(stats["success"]) or status == "Maximum_Iterations_Exceeded"
        return u, ok and np.all(np.isfinite(u)), status

    def static_error(self, u: np.ndarray, target_points: np.ndarray) -> float:
        """Mean squared distance (m²) between the static shape at ``u`` and the target."""
        diff = self._points.points(u) - np.asarray(target_points).ravel()
        return float(np.mean(np.sum(diff.reshape(-1, 3) ** 2, axis=1)))

    # -- controller interface ---------------------------------------------------------------------
    def reset(self, measurement: Measurement, target: Target,
              tensions: np.ndarray | None = None) -> None:
        """Start a run towards ``target`` from ``tensions`` (default 0)."""
        self.target = np.asarray(target.points, dtype=float)
        self._points.start()
        m = self.num_inputs
        self.u_prev = np.zeros(m) if tensions is None else np.asarray(tensions, float).copy()

    def control(self, measurement: Measurement) -> ControlStep:
        """Solve the inverse statics problem (warm-started) and return its tensions."""
        if self.target is None:
            raise RuntimeError("call reset(measurement, target) before control()")
        t0 = time.perf_counter()
        u, ok, status = self.solve(self.target, self.u_prev)
        seconds = time.perf_counter() - t0
        if not ok:
            u = self.u_prev.copy()
        self.u_prev = u
        return ControlStep(u, seconds, ok, status)


def inverse_statics(robot: Robot, target_points: np.ndarray, *, u_max: float = 8.0,
                    points_per_segment: int = 10, regularization: float = 1e-7,
                    max_iter: int = 300) -> tuple[np.ndarray, float]:
    """Tensions in [0, u_max] whose static shape is closest to ``target_points`` (P, 3), and
    the remaining mean squared point distance (m²).

    ``regularization`` (× ‖u‖²) picks the smallest tensions among those giving the same shape
    (the per-segment common mode does not change it)."""
    ctrl = QuasiStaticController(robot, r=regularization, u_max=u_max,
                                 points_per_segment=points_per_segment, max_iter=max_iter)
    zero = np.zeros(robot.num_tendons)
    target = np.asarray(target_points, float)
    ctrl._points.start()
    u, _, _ = ctrl.solve(target, zero, u0=zero)
    return u, ctrl.static_error(u, target)
