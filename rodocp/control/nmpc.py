"""Nonlinear MPC on the rod physics: a coarse copy of the robot's BDF-α dynamics as prediction.

The prediction model is the same symbolic rod (:mod:`rodocp.rod`) at a coarser resolution
(``nodes_per_segment``) and a longer time step (``dt``). Each solve minimizes the linear MPC's
cost (:class:`~rodocp.control.LinearMPC`: Q-weighted point errors over the horizon plus
R-weighted input moves) over the input blocks, subject to 0 ≤ u ≤ u_max (and optionally
``|Δu| ≤ Δu_max``), with CasADi ``Opti`` + IPOPT.

Transcription: single shooting over the inputs. The rollouts and their exact input
sensitivities are :class:`~rodocp.control.prediction.RodPrediction`'s; IPOPT gets the tracking
cost, its gradient and its Gauss–Newton Hessian from the callbacks of
:mod:`rodocp.control.tracking_cost`, and optionally a terminal cost
(:mod:`rodocp.control.terminal`).
A multiple-shooting transcription with the BDF-α history as NLP variables was built and
measured first (a 10-node, 10-step horizon: 8 220 variables, 5·10⁵ Jacobian non-zeros, 190 s per
solve with the exact Hessian): the history of a rod is a field along the arclength, which makes
the sparse NLP large; the single-shooting problem has only m × blocks variables. IPOPT's
variables are the block *moves* with ``|Δu| ≤ du_max`` as simple bounds, which IPOPT keeps at every
trial point: the coarse model's Newton cannot follow arbitrary tension jumps, and with the
tensions themselves as variables most trial points of a 2-segment solve made it fail.

State estimation: the controller runs its model alongside the plant, driven by the inputs it
applied (it starts from the static equilibrium at the initial tensions, as the plant does), and
adds the measured difference between the plant's points and the model's (an output disturbance,
held constant over the horizon) to the prediction: the coarse model's static error is removed.
The controller re-plans every ``dt`` (a multiple of the plant's time step) and holds the input
in between.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from rodocp.control.estimate import Estimator, make_estimator
from rodocp.control.linear_mpc import ControlStep, q_weights
from rodocp.control.prediction import (  # noqa: F401  (coarse_robot: also imported from here)
    RodPrediction,
    RolloutTrace,
    coarse_robot,
)
from rodocp.control.targets import Measurement, Target
from rodocp.control.terminal import LinearizedStep, TerminalCost
from rodocp.control.tracking_cost import TrackingCost
from rodocp.robot import Robot
from rodocp.rod.statics import StaticsError
from rodocp.sim import SimulationError, default_intervals

__all__ = ["NonlinearMPC", "nmpc_blocks"]

CUT_SHORT = ("Maximum_Iterations_Exceeded", "Maximum_WallTime_Exceeded",
             "Maximum_CpuTime_Exceeded")


def nmpc_blocks(horizon: int) -> tuple[int, ...]:
    """Default move blocks: the first 5 prediction steps free, then blocks of 5 (the last one
    shortened), e.g. 1, 1, 1, 1, 1, 5, 5, 5, 5 for H = 25."""
    free = min(5, horizon)
    rest = [5] * ((horizon - free) // 5) + ([(horizon - free) % 5] if (horizon - free) % 5 else [])
    return (1,) * free + tuple(rest)


class NonlinearMPC:
    """NMPC on a coarse copy of the rod dynamics (Opti + IPOPT, Gauss–Newton Hessian), with the
    interface of :class:`~rodocp.control.LinearMPC`.

    Parameters
    ----------
    robot
        The plant's robot; the prediction model is
        :func:`~rodocp.control.prediction.coarse_robot` of it.
    nodes_per_segment
        Spatial steps per segment of the prediction model.
    dt
        Prediction (and re-planning) time step, s: a multiple of ``plant_dt``. 0.02 s, not
        0.05: at 0.05 s the coarse 2-segment model's Newton fails on fast motions (a ramp to
        tensions at the bounds failed after 0.55 s; at 0.02 s it ran through 1.5 s, with ~7
        instead of ~12 Newton iterations per step).
    plant_dt
        The closed loop's time step, s.
    horizon
        Prediction steps H (the horizon is H·dt seconds; default 25 × 0.02 = 0.5 s).
    blocks
        Move-blocking lengths (prediction steps per input block) summing to ``horizon``;
        ``"auto"``: :func:`nmpc_blocks` (5 free steps, then blocks of 5); None: every step free.
    q, r, u_max, du_max
        As in :class:`~rodocp.control.LinearMPC` (Q preset or diagonal, R = r I, tension bound,
        ``|Δu|`` bound per block change), with Q and R per plant step.
        r = 30 (not the linear MPC's 300): on target seed 0 of the 1-segment robot
        r = 300 reached a 1.7e3× reduction in 200 steps, r = 30 5.2e3×. The moves are IPOPT's
        variables and du_max (default 1 N per prediction step) their simple bounds, which IPOPT
        keeps at every trial point: without it most trial points of the 2-segment problem
        asked the model for jumps its Newton could not follow (NaN rollouts; IPOPT then
        backtracked 130–150 rollouts per solve instead of ~10).
    max_iter, max_seconds
        IPOPT's iteration and wall-time caps per solve; a solve cut short by them still applies
        its last iterate (within the bounds) and is counted in ``cut_short``.
    intervals_per_segment
        Shooting intervals per segment of the model's boundary-value problem; None: the
        plant's (:func:`rodocp.sim.default_intervals`: 4 on the full physics, 2 on the
        paper's dynamics). With one, the coarse 2-segment model's Newton failed in 6, 2 and 5
        of 6 random input walks (±2 N per 0.05 s step) at 5, 10 and 20 nodes per segment; with
        two in none. On the full physics, 3 segments, the RTI's 5-node model with two failed
        14, 14 and 67 of 100 re-plans on targets 0–2, with four none (its prediction steps
        that failed, each then retried: 140, 88, 173 → 37, 10, 41), at a 12–65 % longer
        preparation (medians 248, 200, 147 → 279, 250, 241 ms).
    disturbance_gain
        Gain β in (0, 1] of the output-disturbance filter d ← d + β (y − y_model − d) (1: the
        latest difference), the default estimator's.
    estimator
        The state estimate (:mod:`rodocp.control.estimate`): ``"offset"`` (default: the
        output disturbance above, the model's state never corrected), ``"modal-kalman"`` (a
        Kalman filter on the model's slowest modes beside the disturbance; only on the rod
        model), or an estimator object.
    step_weights
        A factor of Q per prediction step, (horizon,) (e.g. the last steps weighted up, so that
        a plan aims at the final error); default 1 at every step.
    terminal_seconds
        Length of the terminal cost's tail, s (:mod:`rodocp.control.terminal`: the tracking
        cost of holding the plan's last input that long after the horizon, on the model
        linearized at its inverse statics of the target, built at every :meth:`reset`); 0: no
        terminal cost. Only on the rod model.
    terminal_stride
        Prediction steps per tail step of the terminal cost (its error sampled every that many
        steps: a cheaper build for long tails).
    ipopt_options
        IPOPT options that replace the defaults (e.g. ``{"acceptable_iter": 15}``: by default
        2 acceptable iterations end a solve, enough for a warm-started re-plan).
    model
        A learned prediction model (:class:`~rodocp.learned.model.StrainModel`, or anything
        whose ``prediction(dt, block_of_step, points_per_segment=…)`` returns a
        :class:`~rodocp.control.prediction.Prediction`) instead of the rod's: the controller
        is then data-driven, and ``nodes_per_segment`` and ``intervals_per_segment`` do not apply.
        ``robot`` may be None with it.
    """

    def __init__(self, robot: Robot, *, nodes_per_segment: int = 10, dt: float = 0.02,
                 plant_dt: float = 0.01, horizon: int = 25,
                 blocks: tuple[int, ...] | str | None = "auto",
                 q: str | np.ndarray = "weighted", r: float = 30.0, u_max: float = 8.0,
                 du_max: float | None = 1.0,
                 points_per_segment: int = 10, max_iter: int = 10,
                 max_seconds: float | None = None, intervals_per_segment: int | None = None,
                 disturbance_gain: float = 1.0, tol: float = 1e-5, model=None,
                 step_weights: np.ndarray | None = None, ipopt_options: dict | None = None,
                 terminal_seconds: float = 0.0, terminal_stride: int = 1,
                 estimator: str | Estimator = "offset"):
        ratio = dt / plant_dt
        if not (np.isfinite(ratio) and ratio >= 1 - 1e-9 and abs(ratio - round(ratio)) < 1e-6):
            raise ValueError(f"dt ({dt!r}) must be a positive multiple of plant_dt ({plant_dt!r})")
        if int(horizon) < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon!r}")
        if isinstance(max_iter, bool) or int(max_iter) < 1:
            raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
        if isinstance(estimator, str):
            options = {"gain": disturbance_gain} if estimator == "offset" else {}
            estimator = make_estimator(estimator, **options)
        if estimator.needs_linearization and model is not None:
            raise ValueError("this estimator linearizes the rod model: not with a learned model")
        self.estimator = estimator
        if not (np.isfinite(u_max) and u_max > 0):
            raise ValueError(f"u_max must be a positive number, got {u_max!r}")
        if not (np.isfinite(r) and r >= 0):
            raise ValueError(f"r must be a finite number >= 0, got {r!r}")
        if isinstance(blocks, str):
            if blocks != "auto":
                raise ValueError(f"blocks must be 'auto', None or lengths, got {blocks!r}")
            blocks = nmpc_blocks(int(horizon))
        blocks = (1,) * int(horizon) if blocks is None else tuple(int(b) for b in blocks)
        if min(blocks) < 1 or sum(blocks) != int(horizon):
            raise ValueError(f"blocks must be positive lengths summing to horizon {horizon}, "
                             f"got {blocks}")
        if robot is None and model is None:
            raise ValueError("give the robot, or a learned model to predict with")
        if not (np.isfinite(terminal_seconds) and terminal_seconds >= 0):
            raise ValueError(f"terminal_seconds must be a number >= 0, got {terminal_seconds!r}")
        if isinstance(terminal_stride, bool) or int(terminal_stride) < 1:
            raise ValueError(f"terminal_stride must be an integer >= 1, got {terminal_stride!r}")
        if terminal_seconds > 0 and model is not None:
            raise ValueError("the terminal cost linearizes the rod model: not with a learned "
                             "model")
        self.terminal_stride = int(terminal_stride)
        self.terminal_steps = int(round(terminal_seconds / dt / self.terminal_stride))
        if terminal_seconds > 0 and self.terminal_steps < 1:
            raise ValueError(f"terminal_seconds ({terminal_seconds!r}) is shorter than one tail "
                             f"step ({terminal_stride} × {dt!r} s)")
        self.points_per_segment = int(points_per_segment)
        self.terminal: TerminalCost | None = None
        self.terminal_build_seconds = 0.0
        self.dt, self.plant_dt, self.substeps = float(dt), float(plant_dt), int(round(ratio))
        self.horizon, self.blocks, self.u_max = int(horizon), blocks, float(u_max)
        self.block_of_step = block_of_step = [b for b, n in enumerate(blocks) for _ in range(n)]
        self.robot = robot
        if model is not None:
            # the model makes its own prediction: this module imports no learned model, so
            # that the rod model's compiled code does not depend on their source
            self.model_robot = None
            self.num_inputs = model.num_inputs
            self.prediction = model.prediction(dt, block_of_step,
                                               points_per_segment=points_per_segment)
        else:
            self.model_robot = coarse_robot(robot, nodes_per_segment)
            self.num_inputs = robot.num_tendons
            if intervals_per_segment is None:
                intervals_per_segment = default_intervals(robot)
            self.prediction = RodPrediction(self.model_robot, dt, block_of_step,
                                            points_per_segment=points_per_segment,
                                            intervals_per_segment=intervals_per_segment)
        P = self.prediction.ny // 3
        self.q = q_weights(q, P)
        if step_weights is not None:
            step_weights = np.asarray(step_weights, float)
            if step_weights.shape != (self.horizon,) or not np.all(step_weights >= 0):
                raise ValueError(f"step_weights must be {self.horizon} numbers >= 0 (one per "
                                 f"prediction step), got shape {step_weights.shape}")
        self._cost = TrackingCost(self.prediction, self.q, self.substeps, step_weights)
        self.du_max = None if du_max is None else float(du_max)
        if self.du_max is not None and not (np.isfinite(self.du_max) and self.du_max > 0):
            raise ValueError(f"du_max must be a positive number, got {du_max!r}")
        self.r = float(r)
        self._build_solver(block_of_step, tol=tol, max_iter=int(max_iter),
                           max_seconds=max_seconds, options=ipopt_options or {})
        self.cut_short = self.failed = self.model_resets = self.model_stalls = 0
        self.solve_seconds: list[float] = []
        self.reference: np.ndarray | None = None

    def _build_solver(self, block_of_step: list[int], *, tol: float, max_iter: int,
                      max_seconds: float | None, options: dict) -> None:
        """The NLP over the block moves, as a CasADi Opti problem for IPOPT."""
        m, nb, r = self.num_inputs, len(self.blocks), self.r
        opti = ca.Opti()
        # decision variables: the block moves; IPOPT keeps every trial point inside their
        # (simple) bounds, so no trial asks the model for a larger jump than du_max
        dV = opti.variable(m * nb)
        u_prev = opti.parameter(m)
        V = ca.repmat(u_prev, nb, 1) + ca.DM(np.kron(np.tril(np.ones((nb, nb))), np.eye(m))) @ dV
        U = ca.horzcat(*[V[b * m:(b + 1) * m] for b in block_of_step])
        dU = U - ca.horzcat(u_prev, U[:, :-1])
        # weights per plant step, as in LinearMPC: one prediction step stands for `substeps`
        # plant steps (Q·n, in the tracking cost), and a move spread over them costs r·Δu²/n
        opti.minimize(self._cost(V) + r / self.substeps * ca.sumsqr(dU))
        opti.subject_to(opti.bounded(0.0, V, self.u_max))
        if self.du_max is not None:
            opti.subject_to(opti.bounded(-self.du_max, dV, self.du_max))
        ipopt = {"print_level": 0, "sb": "yes", "max_iter": max_iter, "tol": tol,
                 "acceptable_tol": 100 * tol, "acceptable_iter": 2,
                 "mu_strategy": "adaptive", "warm_start_init_point": "yes"}
        if max_seconds is not None:
            ipopt["max_wall_time"] = float(max_seconds)
        ipopt.update(options)
        opti.solver("ipopt", {"print_time": False, "show_eval_warnings": False,
                              "detect_simple_bounds": True}, ipopt)
        self._opti, self._dV, self._V, self._u_prev = opti, dV, V, u_prev

    # -- controller interface ---------------------------------------------------------------------
    def reset(self, measurement: Measurement, target: Target,
              tensions: np.ndarray | None = None) -> None:
        """Start a run: the plant at rest in the static equilibrium of ``tensions`` (default 0)."""
        m = self.num_inputs
        self.u_prev = np.zeros(m) if tensions is None else np.asarray(tensions, float).copy()
        self.prediction.sim.reset(self.u_prev)
        self.reference = np.asarray(target.points, float).ravel()
        self.terminal_build_seconds = 0.0
        lin = (self._target_linearization(target)
               if self.terminal_steps or self.estimator.needs_linearization else None)
        if self.terminal_steps:
            self._cost.terminal = self.terminal = self._terminal_cost(lin)
        self.estimator.start(self.prediction, lin)
        self._V0 = np.tile(self.u_prev, len(self.blocks))
        self._lam: np.ndarray | None = None
        self._calls = 0
        self.cut_short = self.failed = self.model_resets = self.model_stalls = 0
        self.solve_seconds = []
        self.last_plan: np.ndarray | None = None
        self.disturbance: np.ndarray | None = None

    def _target_linearization(self, target: Target) -> LinearizedStep:
        """The prediction model linearized at its inverse statics of the target
        (:func:`~rodocp.control.quasi_static.inverse_statics`, on the prediction model), for
        the terminal cost and the estimator; its time counts in ``terminal_build_seconds``."""
        from rodocp.control.quasi_static import inverse_statics

        t0 = time.perf_counter()
        tensions, _ = inverse_statics(self.model_robot, target.points, u_max=self.u_max,
                                      points_per_segment=self.points_per_segment)
        lin = self.prediction.linearized_step(tensions)
        self.terminal_build_seconds += time.perf_counter() - t0
        return lin

    def _terminal_cost(self, lin: LinearizedStep) -> TerminalCost:
        """The terminal cost on the linearization ``lin`` (:meth:`_target_linearization`)."""
        t0 = time.perf_counter()
        terminal = TerminalCost.from_linearization(lin, self._cost.step_weight,
                                                   self.terminal_steps, self.terminal_stride)
        self.terminal_build_seconds += time.perf_counter() - t0
        return terminal

    def solve(self, state: dict, u_prev: np.ndarray, disturbance: np.ndarray
              ) -> tuple[np.ndarray, bool, str]:
        """Optimal block tensions (num_blocks·m,) from a model state; also whether to use them
        and IPOPT's status."""
        opti = self._opti
        self._cost.start(state, disturbance - self.reference)
        opti.set_value(self._u_prev, u_prev)
        V0 = np.asarray(self._V0, float).reshape(-1, self.num_inputs)
        dV0 = np.diff(np.vstack([u_prev, V0]), axis=0).ravel()
        if self.du_max is not None:
            dV0 = np.clip(dV0, -self.du_max, self.du_max)
        status = self._ipopt(dV0, self._lam)
        if status == "Invalid_Number_Detected":
            # the model failed on the warm start itself: start again from holding u_prev
            # (the cost's rollout cache stays valid: a rollout depends on the state and v only)
            status = self._ipopt(np.zeros_like(dV0), None)
        self.last_stats = {"status": status, "iterations": opti.stats()["iter_count"]}
        if status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level", *CUT_SHORT):
            return u_prev.copy(), False, status
        V = np.asarray(opti.debug.value(self._V), float).ravel()
        if not np.all(np.isfinite(V)):
            return u_prev.copy(), False, "solver returned NaN"
        self._lam = np.asarray(opti.debug.value(opti.lam_g), float).ravel()
        if status in CUT_SHORT:
            self.cut_short += 1
        return np.clip(V, 0.0, self.u_max), True, status

    def _advance_model(self) -> None:
        """Step the model with the applied input (no sensitivities needed here, so with the
        tension continuation); if even that fails, restart it at the static equilibrium of the input
        (counted in :attr:`model_resets`). If no equilibrium is found either, the model stays at
        its last converged state, one step behind (counted in :attr:`model_stalls`): the output
        disturbance absorbs the lag, and the run goes on."""
        model = self.prediction.sim
        self.estimator.apply(self.prediction)  # the last measurement's state correction
        model.globalize = True
        try:
            model.step(self.u_prev)
        except SimulationError:
            self.model_resets += 1
            try:
                model.reset(self.u_prev)
            except StaticsError:
                self.model_stalls += 1
        finally:
            model.globalize = False

    def _ipopt(self, dV0: np.ndarray, lam: np.ndarray | None) -> str:
        opti = self._opti
        opti.set_initial(self._dV, dV0)
        opti.set_initial(opti.lam_g, 0.0 if lam is None else lam)
        try:
            opti.solve()
        except RuntimeError:
            pass
        return opti.stats()["return_status"]

    def control(self, measurement: Measurement) -> ControlStep:
        """Re-plan every ``dt`` (advancing the model with the input applied since), else hold."""
        t0 = time.perf_counter()
        hold = self._hold_or_advance(t0)
        if hold is not None:
            return hold
        model = self.prediction.sim
        self._update_disturbance(measurement)
        V, ok, status = self.solve(model.save_state(), self.u_prev, self.disturbance)
        u = self._accept(V, ok)
        seconds = time.perf_counter() - t0
        self.solve_seconds.append(seconds)
        return ControlStep(u, seconds, ok, status)

    def _hold_or_advance(self, t0: float) -> ControlStep | None:
        """Between re-plans the held input; at a re-plan None, after advancing the model with
        the input applied since the last one (not at the first call)."""
        if self.reference is None:
            raise RuntimeError("call reset(measurement, target) before control()")
        k, self._calls = self._calls, self._calls + 1
        if k % self.substeps:
            return ControlStep(self.u_prev.copy(), time.perf_counter() - t0, True, "hold")
        if k > 0:
            self._advance_model()
        return None

    def _update_disturbance(self, measurement: Measurement,
                            model_points: np.ndarray | None = None) -> None:
        """Filter the output disturbance: the measured points minus the model's (its current
        points, or ``model_points`` when the model runs elsewhere)."""
        if model_points is None:
            model_points = self.prediction.points()
        self.estimator.correct(np.asarray(measurement.points, float).ravel(), model_points)
        self.disturbance = self.estimator.disturbance

    def _accept(self, V: np.ndarray, ok: bool) -> np.ndarray:
        """The input to apply: the plan's first block (the plan, shifted by one step, is the
        next warm start), or the held input when the solve failed (counted)."""
        m = self.num_inputs
        if ok:
            u = V[:m].copy()
            self.last_plan = V
            self._V0 = np.concatenate([V[m:], V[-m:]]) if self.blocks[0] == 1 else V
        else:
            self.failed += 1
            u = self.u_prev.copy()
        self.u_prev = u
        return u

    @property
    def rollouts(self) -> int:
        """Prediction rollouts (with sensitivities) since construction: IPOPT's function
        evaluations."""
        return self._cost.rollouts

    def planned_tensions(self, V: np.ndarray) -> np.ndarray:
        """Tensions of the prediction steps for block tensions V, (H, m)."""
        V = np.asarray(V, float).reshape(len(self.blocks), self.num_inputs)
        return V[self.prediction.block_of_step]

    def predicted_points(self, V: np.ndarray) -> np.ndarray:
        """The model's points over the horizon for block tensions V from its current state
        (without the output disturbance), (H, P, 3)."""
        Y, _ = self.prediction.rollout(self.prediction.sim.save_state(), V,
                                       sensitivities=False)
        return Y.reshape(self.horizon, -1, 3)
