"""The best open-loop plan over a whole window: the reference a comparison measures against.

:class:`OptimalPlan` solves the NMPC's tracking problem once, at the start of a run, over the
whole window (not a receding 0.5 s horizon), by IPOPT on a coarse copy of the rod model, from
rest, with the last steps weighted up so that the plan aims at the final error the tables
report; then it plays the plan with no feedback at all. On the inertial rod such a plan ended
closer than the closed-loop RTI (issue #46: 3 segments, targets 0–2, 4.7× at the median):
the horizon, not the rod, bounds the NMPC there. Built from the nominal robot it is
``optimum``; from the true robot, an oracle, ``optimum-oracle``.
"""

from __future__ import annotations

import time

import numpy as np

from rodocp.control.linear_mpc import ControlStep
from rodocp.control.nmpc import CUT_SHORT, NonlinearMPC
from rodocp.control.targets import Measurement, Target
from rodocp.robot import Robot

__all__ = ["OptimalPlan", "CONVERGED"]

CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
"""IPOPT's statuses of a plan that converged."""


class OptimalPlan:
    """The window's optimal open-loop plan, solved at :meth:`reset` and then played.

    Parameters
    ----------
    robot
        The robot whose coarse copy the plan is solved on (the nominal robot, or the true
        robot for an oracle).
    window_s
        The plan's length, s (the comparison's 200 steps of 0.01 s: 2 s); after it the last
        block is held.
    nodes_per_segment, dt, du_max, r, q, u_max
        The NMPC's problem (:class:`~rodocp.control.NonlinearMPC`).
    block
        Prediction steps per input block.
    final_s, final_weight
        The last ``final_s`` seconds of the window weigh ``final_weight`` times the rest.
    max_iter, max_seconds, tol
        IPOPT's caps and tolerance for the one solve.
    """

    def __init__(self, robot: Robot, *, window_s: float = 2.0, nodes_per_segment: int = 5,
                 dt: float = 0.02, block: int = 5, du_max: float | None = 1.0,
                 r: float = 30.0, q: str = "weighted", u_max: float = 8.0,
                 final_s: float = 0.2, final_weight: float = 10.0, max_iter: int = 200,
                 max_seconds: float | None = None, tol: float = 1e-6):
        horizon = int(round(window_s / dt))
        if horizon < 1 or abs(horizon * dt - window_s) > 1e-9:
            raise ValueError(f"window_s must be a positive multiple of dt = {dt:g} s, got "
                             f"{window_s!r}")
        if isinstance(block, bool) or int(block) < 1:
            raise ValueError(f"block must be an integer >= 1, got {block!r}")
        if not (np.isfinite(final_weight) and final_weight > 0 and final_s >= 0):
            raise ValueError(f"final_weight must be > 0 and final_s >= 0, got {final_weight!r}, "
                             f"{final_s!r}")
        blocks = (int(block),) * (horizon // int(block))
        blocks += (horizon % int(block),) if horizon % int(block) else ()
        weights = np.ones(horizon)
        last = int(round(final_s / dt))
        if last:
            weights[-last:] = final_weight
        self.nmpc = NonlinearMPC(robot, nodes_per_segment=nodes_per_segment, dt=dt,
                                 horizon=horizon, blocks=blocks, du_max=du_max, r=r, q=q,
                                 u_max=u_max, max_iter=max_iter, max_seconds=max_seconds,
                                 tol=tol, step_weights=weights,
                                 # converged, not the re-plans' "acceptable after 2"
                                 ipopt_options={"acceptable_iter": 50})
        self.num_inputs = self.nmpc.num_inputs
        self.plan: np.ndarray | None = None
        self.status: str | None = None
        self.solve_seconds_: float | None = None

    @property
    def converged(self) -> bool:
        """Whether the plan's solve converged (else it was cut short or failed)."""
        return self.status in CONVERGED

    @property
    def cut_short(self) -> int:
        """1 if IPOPT's iteration or time cap stopped the plan's solve."""
        return int(self.status in CUT_SHORT)

    def run_record(self) -> dict:
        """What a run's record says of the plan: IPOPT's status, whether it converged, and
        the solve's wall time."""
        return {"plan_status": self.status, "plan_converged": self.converged,
                "plan_seconds": self.solve_seconds_}

    def reset(self, measurement: Measurement, target: Target,
              tensions: np.ndarray | None = None) -> None:
        """Solve the plan from rest for ``target`` (the measurement is not used: a plan
        computed offline knows only the model)."""
        nmpc = self.nmpc
        nmpc.reset(measurement, target, tensions)
        t0 = time.perf_counter()
        state = nmpc.prediction.sim.save_state()
        V, ok, status = nmpc.solve(state, nmpc.u_prev, np.zeros_like(nmpc.reference))
        self.solve_seconds_ = time.perf_counter() - t0
        self.status = status
        self.plan = nmpc.planned_tensions(V) if ok else None
        self._k = 0

    def control(self, measurement: Measurement) -> ControlStep:
        """The plan's tensions at this plant step (its last after the window); the held start
        when the solve failed."""
        if self.plan is None and self.status is None:
            raise RuntimeError("call reset(measurement, target) before control()")
        k, self._k = self._k, self._k + 1
        if k:  # the plan is played, not solved again: a held step
            u = self.nmpc.u_prev if self.plan is None else self.plan[
                min(k // self.nmpc.substeps, len(self.plan) - 1)]
            return ControlStep(u.copy(), 0.0, True, "hold")
        if self.plan is None:  # the one solve failed: nothing was controlled
            return ControlStep(self.nmpc.u_prev.copy(), self.solve_seconds_, False, self.status)
        return ControlStep(self.plan[0].copy(), self.solve_seconds_, True, self.status)
