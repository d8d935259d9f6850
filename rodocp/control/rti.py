"""Real-time nonlinear MPC on the rod physics: the real-time iteration (RTI) scheme.

The real-time iteration of Diehl, Bock and Schlöder (as in acados) replaces the converged
solve of :class:`~rodocp.control.nmpc.NonlinearMPC` by one Gauss–Newton SQP step per sampling
instant, split in two phases:

* **preparation**, which needs no measurement: advance the prediction model with the input
  just applied, roll it out along the shifted previous plan, and take the exact input
  sensitivities S of the predicted points (:class:`~rodocp.control.prediction.RodPrediction`); they
  give the condensed QP's Hessian Lᵀ(SᵀWS + R)L in the block moves;
* **feedback**, once the measurement arrives: the output-disturbance estimate, the QP's
  gradient and one warm-started QP solve (OSQP through ``casadi.conic``), with 0 ≤ u ≤ u_max
  and ``|Δu| ≤ Δu_max``.

The cost, bounds, move blocks, prediction model and state estimate are those of
:class:`~rodocp.control.nmpc.NonlinearMPC`: the same problem, solved approximately but in
bounded time. With no active constraint, one step equals one Gauss–Newton step of the IPOPT
problem (tested).

**Multi-level iteration** (``refresh=k``, as acados' multi-level RTI): the sensitivities S and
the QP's Hessian are refreshed only every k re-plans, or sooner when the linearization's block
tensions have moved by more than ``refresh_threshold`` N; in between the preparation rolls the
model out along the shifted plan *without* sensitivities (the residual level: new predicted
points, so a new gradient, with the stored S and Hessian). ``refresh=1`` is the exact RTI.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import casadi as ca
import numpy as np

from rodocp._buffered import BufferedFunction
from rodocp.control.linear_mpc import ControlStep
from rodocp.control.nmpc import NonlinearMPC
from rodocp.control.prediction import RolloutTrace
from rodocp.control.targets import Measurement, Target

__all__ = ["QP_SOLVERS", "Prepared", "RealTimeNMPC"]

QP_SOLVERS: dict[str, dict] = {
    "osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6, "max_iter": 4000,
             "polish": False},
    "qpoases": {"printLevel": "none", "sparse": False},
    "daqp": {},
}
"""The feedback QP's CasADi conic plugins and rodocp's default options for each (OSQP's go in
the plugin's ``osqp`` dict; ``solver_options`` are merged over them). On the
learned 2-segment RTI's QPs (54 block moves, 54 tension bounds), cold-started: DAQP about
0.5 ms, qpOASES 1.3–1.7 ms (12 active-set iterations, warm starts from the last re-plan do
not save any), OSQP 4–5 ms and 2e-5 N from the exact solution."""


class Prepared(NamedTuple):
    """What the preparation phase leaves for the feedback phase."""

    Y0: np.ndarray
    """Predicted points along the linearization's inputs, (H·3P,)."""
    S: np.ndarray
    """Their sensitivities to the block tensions, (H·3P, num_blocks·m)."""
    V0: np.ndarray
    """The block tensions of the linearization (the shifted previous plan)."""
    H: np.ndarray
    """The QP's Hessian in the block moves."""
    g0: np.ndarray
    """The QP's gradient without the output offset."""
    G: np.ndarray
    """The gradient's part per unit output offset: g = g0 + G d."""


class RealTimeNMPC(NonlinearMPC):
    """Real-time iteration NMPC on a coarse copy of the rod dynamics.

    Takes the parameters of :class:`~rodocp.control.nmpc.NonlinearMPC` (``max_iter`` and
    ``max_seconds`` do not apply: one QP per re-plan), plus:

    Parameters
    ----------
    solver
        CasADi conic plugin for the QP, one of :data:`QP_SOLVERS`: ``"osqp"`` (default),
        ``"qpoases"`` or ``"daqp"`` (a dual active-set method for small dense QPs: the same
        solution as qpOASES, several times faster on these QPs; ``benchmarks/learned_rti.py``).
    solver_options
        Options of that plugin (merged over rodocp's defaults).
    refresh
        Refresh the sensitivities and the Hessian every that many re-plans (1: every re-plan,
        the exact RTI).
    refresh_threshold
        Also refresh when a block tension of the linearization has moved by more than this
        since the last refresh, N (None: by the period only).
    iterations
        Gauss–Newton QPs per re-plan (1: the real-time iteration). Each further one rolls the
        model out along the last QP's plan with sensitivities and solves the QP there, with the
        same measurement: an SQP with full steps, whose time counts in the feedback phase.
    model_tol
        Newton tolerance (``max |F|``) of the prediction model's steps. The IPOPT NMPC solves
        them to 1e-11, which its line search needs for gradients consistent with the cost;
        one Gauss–Newton step does not, and each decade costs about one Newton iteration per
        step (3 segments, target seeds 4 and 2: 294 / 429 ms per preparation at 1e-11,
        170 / 336 ms at 1e-8, with the same reductions within 10 %).
    **kwargs
        The parameters of :class:`~rodocp.control.nmpc.NonlinearMPC`.

    Attributes
    ----------
    preparation_seconds, feedback_seconds : list of float
        Wall time of the two phases at every re-plan.
    refreshed : list of bool
        Whether each re-plan's preparation refreshed the sensitivities.
    """

    def __init__(self, robot, *, solver: str = "osqp", solver_options: dict | None = None,
                 model_tol: float = 1e-8, refresh: int = 1,
                 refresh_threshold: float | None = None, iterations: int = 1, **kwargs):
        if not (np.isfinite(model_tol) and model_tol > 0):
            raise ValueError(f"model_tol must be a positive number, got {model_tol!r}")
        if isinstance(refresh, bool) or not isinstance(refresh, int) or refresh < 1:
            raise ValueError(f"refresh must be an integer >= 1, got {refresh!r}")
        if refresh_threshold is not None and not (np.isfinite(refresh_threshold)
                                                  and refresh_threshold > 0):
            raise ValueError(f"refresh_threshold must be a positive number or None, "
                             f"got {refresh_threshold!r}")
        if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
            raise ValueError(f"iterations must be an integer >= 1, got {iterations!r}")
        self.refresh, self.refresh_threshold = refresh, refresh_threshold
        self.iterations = iterations
        if solver not in QP_SOLVERS:
            raise ValueError(f"solver must be one of {', '.join(map(repr, QP_SOLVERS))}, "
                             f"got {solver!r}")
        self._qp_solver, self._qp_options = solver, dict(solver_options or {})
        super().__init__(robot, **kwargs)
        if hasattr(self.prediction.sim, "newton"):  # a learned model has no Newton
            self.prediction.sim.newton.tol = float(model_tol)

    def _build_solver(self, block_of_step: list[int], *, tol: float, max_iter: int,
                      max_seconds: float | None, options: dict) -> None:
        """The condensed QP's constant parts: the maps from block moves to block tensions (L)
        and to the moves of every prediction step (M L), and the conic solver."""
        m, nb, H = self.num_inputs, len(self.blocks), self.horizon
        self.L = np.kron(np.tril(np.ones((nb, nb))), np.eye(m))  # dV ↦ V − tile(u_prev)
        E = np.zeros((H * m, nb * m))  # block tensions ↦ step tensions
        for k, b in enumerate(block_of_step):
            E[k * m:(k + 1) * m, b * m:(b + 1) * m] = np.eye(m)
        D = np.eye(H * m) - np.eye(H * m, k=-m)  # step tensions ↦ their moves (u_prev: 0)
        ML = D @ E @ self.L
        # the input-move penalty r/n Σ |Δu_k|², as Hessian of ½ dVᵀ R dV
        self.R_moves = 2.0 * self.r / self.substeps * ML.T @ ML
        nv = nb * m
        options = dict(QP_SOLVERS[self._qp_solver], **self._qp_options)
        plugin = ({"osqp": options, "warm_start_primal": True, "warm_start_dual": True}
                  if self._qp_solver == "osqp" else options)
        # called on numpy buffers: the dict call's conversions cost 0.5 ms, DAQP's solve 0.1
        self._qp = BufferedFunction(ca.conic(
            "rti_qp", self._qp_solver,
            {"h": ca.Sparsity.dense(nv, nv), "a": ca.DM(self.L).sparsity()},
            dict(plugin, error_on_fail=False)))
        self._clear_run()

    def reset(self, measurement: Measurement, target: Target,
              tensions: np.ndarray | None = None) -> None:
        """Start a run: the plant at rest in the static equilibrium of ``tensions`` (default 0)."""
        super().reset(measurement, target, tensions)
        self._clear_run()

    def _clear_run(self) -> None:
        """Forget the phase times, the QP warm start and the last rollout's states."""
        self.preparation_seconds: list[float] = []
        self.feedback_seconds: list[float] = []
        self.refreshed: list[bool] = []
        self._qp_warm: tuple | None = None
        self._previous: RolloutTrace | None = None
        self._linearization: Prepared | None = None  # the last refresh's S and Hessian
        self._stored_WSL: np.ndarray | None = None  # its W S L
        self._stored_terminal: tuple | None = None  # its ∂w/∂V and ∂w/∂V L
        self._since_refresh = 0

    # -- the two phases ---------------------------------------------------------------------------
    def prepare(self, state: dict, u_prev: np.ndarray, V0: np.ndarray,
                refresh: bool | None = None) -> Prepared | None:
        """Preparation: rollout along the block tensions ``V0`` from ``state`` with
        sensitivities, and everything of the QP that needs no measurement. None if the model
        can follow neither ``V0`` nor the held input. ``refresh``: take new sensitivities
        (default: by ``refresh`` and ``refresh_threshold``)."""
        # Newton starts from the last rollout, which began one model step earlier; when the
        # model fails from them, from its own extrapolation, then along the held input
        attempts = [(V0, self._previous), (V0, None), (np.tile(u_prev, len(self.blocks)), None)]
        if self._previous is None:
            attempts.pop(0)
        if refresh is None:
            refresh = self._needs_refresh(np.asarray(V0, float))
        for V, previous in attempts:
            Y, S = self.prediction.rollout(state, V, sensitivities=refresh, previous=previous)
            self._cost.rollouts += 1
            if np.all(np.isfinite(Y)):
                self._previous = self.prediction.last_rollout
                if refresh:
                    self._linearization, self._stored_WSL = self._condensed(
                        Y, S, np.asarray(V, float), u_prev, self._previous)
                    self._since_refresh = 1
                    self.refreshed.append(True)
                    return self._linearization
                self._since_refresh += 1
                self.refreshed.append(False)
                return self._residual_level(Y, np.asarray(V, float), u_prev, self._previous)
        self._previous = None
        self._linearization = None  # refresh at the next re-plan
        return None

    def _needs_refresh(self, V0: np.ndarray) -> bool:
        """Whether this re-plan takes new sensitivities (see ``refresh``)."""
        lin = self._linearization
        if lin is None or self._since_refresh >= self.refresh:
            return True
        return (self.refresh_threshold is not None
                and float(np.max(np.abs(V0 - lin.V0))) > self.refresh_threshold)

    def _residual_level(self, Y0: np.ndarray, V0: np.ndarray, u_prev: np.ndarray,
                        trace: RolloutTrace | None = None) -> Prepared:
        """The QP at new predicted points with the last refresh's sensitivities and Hessian."""
        lin = self._linearization
        g0 = self._gradient(self._stored_WSL, Y0, lin.S, V0, u_prev)
        if self.terminal is not None:
            g0 = g0 + self._terminal_gradient(*self._stored_terminal, trace, V0, u_prev)
        return Prepared(Y0, lin.S, V0, lin.H, g0, lin.G)

    def _condense(self, Y0: np.ndarray, S: np.ndarray, V0: np.ndarray, u_prev: np.ndarray,
                  trace: RolloutTrace | None = None) -> Prepared:
        """H = Lᵀ(SᵀWS)L + R and the gradient's parts: g = g₀ + G d for an output offset d
        (with the terminal cost's parts when there is one: ``trace`` is then the rollout's)."""
        return self._condensed(Y0, S, V0, u_prev, trace)[0]

    def _condensed(self, Y0: np.ndarray, S: np.ndarray, V0: np.ndarray, u_prev: np.ndarray,
                   trace: RolloutTrace | None = None) -> tuple[Prepared, np.ndarray]:
        """:meth:`_condense`, and W S L, which the residual level reuses until the next
        refresh (as it does the terminal cost's ∂w/∂V and ∂w/∂V L)."""
        SL = S @ self.L
        WSL = self._cost.weights[:, None] * SL
        G = WSL.reshape(self.horizon, -1, WSL.shape[1]).sum(axis=0).T  # d is held over H
        H = SL.T @ WSL + self.R_moves
        g0 = self._gradient(WSL, Y0, S, V0, u_prev)
        if self.terminal is not None:
            Sw = self._cost.terminal_sensitivity(trace)
            SwL = Sw @ self.L
            self._stored_terminal = (Sw, SwL)
            H = H + SwL.T @ self.terminal.M @ SwL
            G = G + SwL.T @ self.terminal.Bd
            g0 = g0 + self._terminal_gradient(Sw, SwL, trace, V0, u_prev)
        return Prepared(Y0, S, V0, H, g0, G), WSL

    def _terminal_gradient(self, Sw: np.ndarray, SwL: np.ndarray, trace: RolloutTrace,
                           V0: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """The terminal cost's part of g₀: (∂w/∂V L)ᵀ (M w₀ + B_d y°), w₀ linearized at the
        held input, as the tracking cost's e₀."""
        w0 = (self._cost.terminal_deviation(trace)
              + Sw @ (np.tile(u_prev, len(self.blocks)) - V0))
        terminal = self.terminal
        return SwL.T @ (terminal.M @ w0 + terminal.Bd @ terminal.linearization.points)

    def _gradient(self, WSL: np.ndarray, Y0: np.ndarray, S: np.ndarray, V0: np.ndarray,
                  u_prev: np.ndarray) -> np.ndarray:
        """g₀ = (W S L)ᵀ e₀, with e₀ the linearized error at dV = 0 (the held input), without
        the output offset."""
        return WSL.T @ (Y0 + S @ (np.tile(u_prev, len(self.blocks)) - V0))

    @staticmethod
    def qp_data(prepared: Prepared, offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The condensed QP ½ dVᵀ H dV + gᵀ dV in the block moves for the output offset
        d − r (3P,): g = (SL)ᵀ W e₀, e₀ the linearized error at dV = 0 (the held input)."""
        return prepared.H, prepared.g0 + prepared.G @ offset

    def feedback(self, Hqp: np.ndarray, g: np.ndarray, u_prev: np.ndarray
                 ) -> tuple[np.ndarray, bool, str]:
        """Feedback: one warm-started QP solve; the block tensions (num_blocks·m,).

        A QP that cannot be solved (data not finite, the solver failing or raising, e.g.
        OSQP's "KKT matrix is not quasidefinite" on a diverged model's sensitivities) holds
        the input: the re-plan counts as failed, with the reason as its status."""
        if not (np.all(np.isfinite(Hqp)) and np.all(np.isfinite(g))):
            self._qp_warm = None
            return np.asarray(u_prev, float).copy(), False, "QP data not finite"
        tiled = np.tile(u_prev, len(self.blocks))
        big = 1e20
        du = big if self.du_max is None else self.du_max
        args = {"h": Hqp, "g": g, "a": self.L, "lba": -tiled, "uba": self.u_max - tiled,
                "lbx": np.full(g.size, -du), "ubx": np.full(g.size, du)}
        if self._qp_warm is not None:
            args.update(x0=self._qp_warm[0], lam_x0=self._qp_warm[1], lam_a0=self._qp_warm[2])
        try:
            sol = self._qp.named(**args)
        except RuntimeError as exc:  # the solver's memory may be broken: a fresh one
            self._qp, self._qp_warm = BufferedFunction(self._qp.function), None
            reason = str(exc).strip().splitlines()[-1] if str(exc).strip() else "raised"
            return np.asarray(u_prev, float).copy(), False, f"QP solver error: {reason}"
        stats = self._qp.stats()
        status = str(stats.get("return_status", ""))
        dV = sol["x"].ravel()
        if not stats.get("success", False) or not np.all(np.isfinite(dV)):
            self._qp_warm = None
            return np.asarray(u_prev, float).copy(), False, status or "QP failed"
        self._qp_warm = (sol["x"], sol["lam_x"], sol["lam_a"])
        return np.clip(tiled + self.L @ dV, 0.0, self.u_max), True, status

    def control(self, measurement: Measurement) -> ControlStep:
        """Re-plan every ``dt``: preparation (model step, rollout, sensitivities, Hessian),
        then feedback (the estimate, the gradient, the QP); hold the input in between.

        A subclass with another estimate changes three steps, not this sequence: ``_measured``
        (every plant step, before anything), ``_correct`` (the feedback's estimate, and the
        gradient's part for a state it corrects) and ``_replanned`` (after a re-plan's
        timing)."""
        t0 = time.perf_counter()
        self._measured(measurement)
        hold = self._hold_or_advance(t0)
        if hold is not None:
            return hold
        model = self.prediction.sim
        predicted = model.save_state()
        prepared = self.prepare(predicted, self.u_prev, self._V0)
        t1 = time.perf_counter()
        gradient = self._correct(measurement, predicted)
        if prepared is None:
            V, ok, status = self.u_prev.copy(), False, "model failed"
        else:
            Hqp, g = self.qp_data(prepared, self.disturbance - self.reference)
            if gradient is not None:
                g = g + gradient
            V, ok, status = self.feedback(Hqp, g, self.u_prev)
            V, ok, status = self._iterate(model.save_state(), V, ok, status)
        step = self._finish(V, ok, status, t0, t1)
        self._replanned(V, ok)
        return step

    def _measured(self, measurement: Measurement) -> None:
        """Every plant step's measurement, before the hold or the re-plan: nothing here (the
        rod model's estimate corrects at re-plans only)."""

    def _correct(self, measurement: Measurement, predicted: dict) -> np.ndarray | None:
        """The feedback's estimate from the measurement (``predicted``: the model's state the
        preparation started from); what it adds to the QP's gradient (None: nothing)."""
        self._update_disturbance(measurement)
        return None

    def _replanned(self, V: np.ndarray, ok: bool) -> None:
        """After a re-plan, outside its timing: nothing here."""

    def _iterate(self, state: dict, V: np.ndarray, ok: bool, status: str
                 ) -> tuple[np.ndarray, bool, str]:
        """The further Gauss–Newton QPs of a re-plan (``iterations`` > 1), each linearized at
        the last one's plan; a step whose model or QP fails keeps the plan before it. The last
        rollout's trace gives the next re-plan's Newton starts."""
        for _ in range(self.iterations - 1):
            if not ok:
                break
            prepared = self.prepare(state, self.u_prev, V, refresh=True)
            self.refreshed.pop()  # one entry per re-plan: its first preparation's
            if prepared is None:
                break
            Hqp, g = self.qp_data(prepared, self.disturbance - self.reference)
            V_next, ok_next, status_next = self.feedback(Hqp, g, self.u_prev)
            if not ok_next:
                break
            V, status = V_next, status_next
        return V, ok, status

    def _finish(self, V: np.ndarray, ok: bool, status: str, t0: float, t1: float
                ) -> ControlStep:
        """Apply the plan's first block (or hold) and record the two phases' times (the
        preparation from ``t0`` to ``t1``, the feedback from ``t1`` to now)."""
        u = self._accept(V, ok)
        t2 = time.perf_counter()
        self.preparation_seconds.append(t1 - t0)
        self.feedback_seconds.append(t2 - t1)
        self.solve_seconds.append(t2 - t0)
        return ControlStep(u, t2 - t0, ok, status, preparation_seconds=t1 - t0,
                           feedback_seconds=t2 - t1)
