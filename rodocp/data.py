"""Training inputs: the paper's ramp-and-hold tension schedule (Data Collection section).

Trajectory ``index`` of ``seed`` always draws the same targets: the generator is seeded with
``[seed, index]``, independent of how many trajectories are collected or in which order.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rodocp.random_streams import Stream, generator

__all__ = ["HOSTILE_KINDS", "RampHoldSchedule", "hostile_inputs"]

HOSTILE_KINDS = ("random", "bang-bang", "step-hold", "shape-to-shape", "segment-max")
"""The input kinds of :func:`hostile_inputs`."""


@dataclass(frozen=True)
class RampHoldSchedule:
    """Piecewise-linear tensions: from u_0 = 0, ramp to each random target, then hold it.

    u(t) = u_{i−1} + θ (u_i − u_{i−1}) with θ = (t − t_0)/(t_r) during the ramp of target i,
    u(t) = u_i during its hold.
    """

    num_tendons: int
    """Length of the tension vector."""
    seed: int = 0
    """Seed of the data set."""
    index: int = 0
    """Trajectory index within the data set."""
    u_max: float = 8.0
    """Targets are drawn U(0, u_max) per tendon, in N."""
    num_targets: int = 5
    """Random targets per trajectory."""
    ramp_steps: int = 40
    """Steps of each ramp (t_r = 40 dt)."""
    hold_steps: int = 10
    """Steps of each hold (t_h = 10 dt)."""
    targets: np.ndarray = field(init=False, repr=False)
    """The drawn targets, (num_targets, num_tendons)."""

    def __post_init__(self) -> None:
        for name in ("num_tendons", "num_targets", "ramp_steps"):
            v = getattr(self, name)
            if not isinstance(v, int | np.integer) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if not isinstance(self.hold_steps, int | np.integer) or self.hold_steps < 0:
            raise ValueError(f"hold_steps must be an integer >= 0, got {self.hold_steps!r}")
        if not (np.isfinite(self.u_max) and self.u_max > 0):
            raise ValueError(f"u_max must be a finite number > 0 N, got {self.u_max!r}")
        rng = generator(Stream.SCHEDULES, self.seed, self.index)
        targets = rng.uniform(0.0, self.u_max, (self.num_targets, self.num_tendons))
        object.__setattr__(self, "targets", targets)

    @property
    def num_steps(self) -> int:
        """Steps covering every ramp and hold: 5 (t_r + t_h) / dt = 250 by default."""
        return self.num_targets * (self.ramp_steps + self.hold_steps)

    def tension(self, step: int) -> np.ndarray:
        """Tensions applied over step ``step`` (t = step·dt → (step+1)·dt); holds the last
        target after the schedule ends."""
        period = self.ramp_steps + self.hold_steps
        i = min(step // period, self.num_targets - 1)
        j = step - i * period
        prev = self.targets[i - 1] if i > 0 else np.zeros(self.num_tendons)
        theta = min((j + 1) / self.ramp_steps, 1.0)
        return prev + theta * (self.targets[i] - prev)

    def tensions(self, steps: int | None = None) -> np.ndarray:
        """The tensions of the first ``steps`` steps (default: :attr:`num_steps`), (T, m)."""
        n = self.num_steps if steps is None else steps
        return np.stack([self.tension(k) for k in range(n)])


def hostile_inputs(kind: str, robot, rng: np.random.Generator, steps: int,
                   u_max: float = 8.0) -> tuple[np.ndarray, np.ndarray]:
    """Admissible but hostile tensions (0 ≤ u ≤ u_max, any jump): the simulator's stress test.

    Parameters
    ----------
    kind
        ``"random"``: U(0, u_max) afresh every step; ``"bang-bang"``: every step, each tendon
        at u_max with probability ½, else 0; ``"step-hold"``: from rest to random tensions,
        then held; ``"shape-to-shape"``: from the static shape of random tensions to another
        one's; ``"segment-max"``: u_max on one or two random tendons of one random
        segment for the first half, then released (all of a segment's three tendons at
        u_max would cancel their moments: a straight rod, nothing to solve).
    robot
        The robot (its tendon count and segments).
    rng
        The random generator (seed it).
    steps
        Steps of the run.
    u_max
        Upper tension bound in N.

    Returns
    -------
    reset, tensions
        The tensions to start at rest with (``Simulator.reset``), and (steps × m) per step.
    """
    m = robot.num_tendons
    rest = np.zeros(m)
    if kind == "random":
        return rest, rng.uniform(0.0, u_max, (steps, m))
    if kind == "bang-bang":
        return rest, u_max * (rng.random((steps, m)) < 0.5)
    if kind == "step-hold":
        return rest, np.tile(rng.uniform(0.0, u_max, m), (steps, 1))
    if kind == "shape-to-shape":
        return rng.uniform(0.0, u_max, m), np.tile(rng.uniform(0.0, u_max, m), (steps, 1))
    if kind == "segment-max":
        u = np.zeros((steps, m))
        tendons = np.arange(m)[robot.tension_slices()[rng.integers(robot.num_segments)]]
        loaded = rng.choice(tendons, size=min(len(tendons), int(rng.integers(1, 3))),
                            replace=False)
        u[: steps // 2, loaded] = u_max
        return rest, u
    raise ValueError(f"unknown input kind {kind!r}; allowed: {', '.join(HOSTILE_KINDS)}")
