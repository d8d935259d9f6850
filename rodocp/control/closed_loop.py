"""The closed loop: the :class:`~rodocp.Simulator` is the plant, a controller closes the loop
through motion-capture measurements (backbone points and segment base frames)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from rodocp.control.linear_mpc import ControlStep
from rodocp.control.scenario import NoisySensor
from rodocp.control.targets import Measurement, Target, shape_mse
from rodocp.progress import Progress, progress_bar
from rodocp.robot import Robot
from rodocp.sim import SimulationError, Simulator

__all__ = ["COUNTERS", "Controller", "ClosedLoopResult", "controller_counters", "run_closed_loop"]


class Controller(Protocol):
    """What :func:`run_closed_loop` needs from a controller."""

    num_inputs: int

    def reset(self, measurement: Measurement, target: Target,
              tensions: np.ndarray | None = None) -> None:
        """Start a run from ``measurement`` (the robot at rest) towards ``target``."""

    def control(self, measurement: Measurement) -> ControlStep:
        """Tensions for the next step from the latest measurement."""


COUNTERS = ("cut_short", "model_resets", "model_stalls", "refits")
"""What a controller counts of its own rescues, recorded with every run (None for a controller
that does not count it, never a silent 0): solves stopped by their iteration or time cap
(``cut_short``), re-plans whose prediction model was restarted at the static equilibrium of
the input (``model_resets``) or held at its last converged state (``model_stalls``), and
measured frames whose strain fit was lost and started again from the straight rod
(``refits``, the learned strain model's)."""


def controller_counters(controller) -> dict[str, int | None]:
    """The :data:`COUNTERS` of ``controller`` since its last ``reset``: None for a counter
    the controller does not keep."""
    return {name: None if getattr(controller, name, None) is None
            else int(getattr(controller, name)) for name in COUNTERS}


FINAL_WINDOW = 20
"""Steps over which the final RMS error is averaged."""
SETTLE_MM = 2.0
"""The RMS distance, mm, within which a run counts as settled."""


@dataclass
class ClosedLoopResult:
    """One closed-loop run."""

    mse: np.ndarray
    """World-frame shape MSE to the target at steps 0 … steps, (steps+1,), m²."""
    tensions: np.ndarray
    """Applied tensions, (steps, m); row k is applied over the step into state k+1."""
    solve_seconds: np.ndarray
    """Controller wall time per step, (steps,)."""
    sim_seconds: np.ndarray
    """Simulator wall time per step, (steps,)."""
    failed_solves: int
    """Steps at which the controller's solve failed and the last input was held."""
    points: np.ndarray
    """Backbone points at steps 0 … steps, (steps+1, P, 3): the true ones, without the
    sensor's noise."""
    target: Target
    dt: float
    error: str | None = None
    """Set when the simulation stopped early (the arrays then end at the last good step)."""
    statuses: list[str] = field(default_factory=list)
    succeeded: list[bool] = field(default_factory=list)
    """Per step: whether the controller's solve succeeded."""
    preparation_seconds: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Real-time iteration controllers: preparation-phase wall time per re-plan, s."""
    feedback_seconds: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Real-time iteration controllers: feedback-phase wall time per re-plan, s."""
    counters: dict[str, int | None] = field(default_factory=lambda: dict.fromkeys(COUNTERS))
    """The controller's :data:`COUNTERS` over the run (None: not counted)."""

    @property
    def replans(self) -> int:
        """Steps at which the controller solved (not those at which it held its input)."""
        return sum(s != "hold" for s in self.statuses)

    @property
    def initial_mse(self) -> float:
        """MSE at the start (the robot at rest), m²."""
        return float(self.mse[0])

    @property
    def final_mse(self) -> float:
        """MSE after the last step, m²."""
        return float(self.mse[-1])

    @property
    def rms_mm(self) -> np.ndarray:
        """RMS distance to the target at steps 0 … steps, mm."""
        return 1e3 * np.sqrt(self.mse)

    def final_rms_mm(self, window: int = FINAL_WINDOW) -> float:
        """RMS distance to the target averaged over the last ``window`` steps, mm (so that one
        noisy step does not decide it)."""
        return float(np.mean(self.rms_mm[-int(window):]))

    def settle_steps(self, tolerance_mm: float = SETTLE_MM) -> int | None:
        """Steps until the RMS distance stays within ``tolerance_mm`` to the end (None: it
        never does)."""
        outside = np.flatnonzero(self.rms_mm > tolerance_mm)
        if outside.size == 0:
            return 0
        last = int(outside[-1])
        return None if last == self.rms_mm.size - 1 else last + 1

    @property
    def reduction(self) -> float:
        """initial / final MSE."""
        return self.initial_mse / max(self.final_mse, 1e-300)

    @property
    def real_time_factor(self) -> float:
        """Simulated time / wall time of simulation and control."""
        wall = float(np.sum(self.solve_seconds) + np.sum(self.sim_seconds))
        return self.dt * self.tensions.shape[0] / max(wall, 1e-12)

    @property
    def solves(self) -> np.ndarray:
        """Wall times of the steps at which the controller solved (not the steps at which a
        multi-rate controller held its input, status ``"hold"``), s."""
        held = np.array([s == "hold" for s in self.statuses], dtype=bool)
        return self.solve_seconds[~held] if held.size == self.solve_seconds.size \
            else self.solve_seconds

    def summary(self) -> dict:
        """JSON-able numbers of the run."""
        solves = self.solves if self.solves.size else np.zeros(1)
        return {"initial_mse": self.initial_mse, "final_mse": self.final_mse,
                "final_rms_mm": self.final_rms_mm(), "settle_steps": self.settle_steps(),
                "min_mse": float(np.min(self.mse)), "reduction": self.reduction,
                "failed_solves": self.failed_solves,
                "solve_ms_median": 1e3 * float(np.median(solves)),
                "solve_ms_p99": 1e3 * float(np.percentile(solves, 99)),
                "real_time_factor": self.real_time_factor, "error": self.error,
                "replans": self.replans, **self.counters,
                **_phase_summary("preparation", self.preparation_seconds),
                **_phase_summary("feedback", self.feedback_seconds)}


def _phase_summary(name: str, seconds: np.ndarray) -> dict:
    """Median and p99 of a real-time iteration phase, ms (nothing for other controllers)."""
    if not len(seconds):
        return {}
    return {f"{name}_ms_median": 1e3 * float(np.median(seconds)),
            f"{name}_ms_p99": 1e3 * float(np.percentile(seconds, 99))}


def run_closed_loop(robot: Robot, controller: Controller, target: Target, steps: int = 200, *,
                    dt: float = 0.01, points_per_segment: int = 10,
                    simulator: Simulator | None = None, rrd: str | Path | None = None,
                    progress: Progress = False, sensor: NoisySensor | None = None
                    ) -> ClosedLoopResult:
    """Drive the simulated ``robot`` from rest (zero tension) towards ``target``.

    Parameters
    ----------
    robot
        The plant.
    controller
        Anything with ``reset(measurement, target)`` and ``control(measurement) -> ControlStep``
        (e.g. :class:`~rodocp.control.LinearMPC`).
    target
        The reference shape.
    steps
        Closed-loop steps of ``dt``.
    simulator
        Reuse a simulator (its ``dt`` must match); default: a new one.
    rrd
        Log the rollout (backbone, target, tensions, error, solve time) to this Rerun file.
    progress
        Progress report (see :func:`rodocp.progress.progress_bar`): a bar on a terminal,
        a line per 10 % into a file, ``"bar"`` to force the bar.
    sensor
        What the controller measures (:meth:`rodocp.control.scenario.Scenario.sensor`, e.g.
        with noise); default: the exact shape. The recorded errors and points are always the
        true ones.
    """
    if int(steps) < 1:
        raise ValueError(f"steps must be >= 1, got {steps!r}")
    sim = simulator if simulator is not None else Simulator(robot, dt=dt)
    if abs(sim.dt - dt) > 1e-15:
        raise ValueError(f"simulator dt {sim.dt} differs from dt {dt}")
    if sim.robot.spec_hash() != robot.spec_hash():
        raise ValueError(f"the simulator is of robot {sim.robot.name!r} ({sim.robot.dynamics} "
                         f"dynamics), not of {robot.name!r} ({robot.dynamics} dynamics)")
    model = getattr(controller, "model", None)
    if hasattr(model, "check_robot"):  # a Koopman model must come from this robot's data
        model.check_robot(robot)
    if target.points.shape != (robot.num_segments * points_per_segment, 3):
        raise ValueError(f"target has {target.points.shape[0]} points, the robot is measured at "
                         f"{robot.num_segments * points_per_segment}")
    if sensor is not None and sensor.points_per_segment != points_per_segment:
        raise ValueError(f"the sensor measures {sensor.points_per_segment} points per segment, "
                         f"the loop {points_per_segment}")
    shape = sim.reset()
    true = Measurement.from_shape(shape, points_per_segment)
    meas = true if sensor is None else sensor.perturb(true)
    controller.reset(meas, target)
    logger = None
    if rrd is not None:
        from rodocp.viz.rerun_log import RolloutLogger

        logger = RolloutLogger(robot, rrd)
        logger.log_reference(target.shape.positions if target.shape is not None
                             else target.points, "target")
    mse = [shape_mse(true.points, target.points)]
    points = [true.points]
    tensions, solve_s, sim_s, statuses, succeeded = [], [], [], [], []
    phases: dict[str, list[float]] = {"preparation": [], "feedback": []}
    failed, error = 0, None
    if logger is not None:
        logger.log_shape(shape, 0, shape_error_mm=1e3 * np.sqrt(mse[0]))
    rng = progress_bar(range(int(steps)), desc="closed loop", unit="step", progress=progress,
                       leave=False)
    try:
        for k in rng:
            step = controller.control(meas)
            failed += 0 if step.success else 1
            t0 = time.perf_counter()
            try:
                shape = sim.step(step.tensions)
            except SimulationError as err:
                error = str(err)
                break
            sim_s.append(time.perf_counter() - t0)
            solve_s.append(step.seconds)
            tensions.append(step.tensions)
            statuses.append(step.status)
            succeeded.append(bool(step.success))
            timed = {}
            if step.preparation_seconds is not None:
                phases["preparation"].append(step.preparation_seconds)
                phases["feedback"].append(step.feedback_seconds)
                timed = {"preparation_time": step.preparation_seconds,
                         "feedback_time": step.feedback_seconds}
            true = Measurement.from_shape(shape, points_per_segment)
            meas = true if sensor is None else sensor.perturb(true)
            mse.append(shape_mse(true.points, target.points))
            points.append(true.points)
            if logger is not None:
                logger.log_shape(shape, k + 1, shape_error_mm=1e3 * np.sqrt(mse[-1]),
                                 solve_time=step.seconds,
                                 solve_failed=float(not step.success), **timed)
    finally:
        if logger is not None:
            logger.close()
    m = controller.num_inputs
    return ClosedLoopResult(np.array(mse), np.array(tensions).reshape(-1, m), np.array(solve_s),
                            np.array(sim_s), failed, np.array(points), target, dt, error,
                            statuses, succeeded, np.array(phases["preparation"]),
                            np.array(phases["feedback"]), controller_counters(controller))
