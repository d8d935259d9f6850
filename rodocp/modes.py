"""A robot's first natural modes: periods and damping ratios about a static equilibrium.

The simulator is linearized about the equilibrium of some tensions by its impulse responses:
a small one-step pulse on the first tendon of each segment, the deviation of two points per
segment recorded until about two first periods have passed, and a linear model of them by the
eigensystem realization algorithm (ERA: an SVD of their Hankel matrix). Its eigenvalues λ give
the continuous-time poles s = ln λ / dt, each mode's period 2π / Im s and damping ratio
−Re s / abs(s). The window of a comparison (2 s) against the first period says how much of a
swing a controller sees (issue #46: 0.7 s on one segment of the full physics, 18 s on five).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rodocp.robot import Robot

__all__ = ["Mode", "ModalAnalysis", "natural_modes", "cantilever_period"]


@dataclass(frozen=True)
class Mode:
    """One oscillatory mode."""

    period_s: float
    """Damped period 2π / Im s, s."""
    damping_ratio: float
    """ζ = −Re s / abs(s) (0: undamped, 1: critical)."""


@dataclass(frozen=True)
class ModalAnalysis:
    """The modes of a robot about one equilibrium."""

    robot: str
    tensions: tuple[float, ...]
    """The equilibrium's tensions, N."""
    modes: tuple[Mode, ...]
    """The oscillatory modes, slowest first."""
    slowest_real_pole_s: float | None
    """Time constant −1 / s of the slowest non-oscillatory pole, s (None: none found)."""
    steps: int
    """Steps of the impulse responses."""
    nodes_per_segment: int
    """Spatial steps per segment of the simulated model."""

    @property
    def first_period_s(self) -> float | None:
        """The first (slowest) mode's period, s; None when no mode oscillates."""
        return self.modes[0].period_s if self.modes else None

    def describe(self) -> str:
        """One line: the periods and damping ratios."""
        if not self.modes:
            tau = ("" if self.slowest_real_pole_s is None
                   else f", slowest time constant {self.slowest_real_pole_s:.3g} s")
            return f"no oscillatory mode (overdamped{tau})"
        return ", ".join(f"{m.period_s:.3g} s (ζ = {m.damping_ratio:.2g})" for m in self.modes)


def cantilever_period(robot: Robot) -> float:
    """The first bending period of the whole robot as one uniform clamped–free beam of its
    total length and its first segment's material, s (Euler–Bernoulli: ω = 1.8751² √(EI / ρA
    L⁴)); an estimate that sets how long the impulse responses run."""
    mat = robot.segments[0].material
    length = sum(s.length for s in robot.segments)
    inertia = np.pi * mat.radius ** 4 / 4
    area = np.pi * mat.radius ** 2
    omega = 1.8751 ** 2 * np.sqrt(mat.youngs_modulus * inertia
                                  / (mat.density * area * length ** 4))
    return float(2 * np.pi / omega)


def natural_modes(robot: Robot, tensions=None, *, count: int = 3, dt: float = 0.01,
                  nodes_per_segment: int | None = None, periods: float = 2.5,
                  max_steps: int = 4000, amplitude: float = 1e-3) -> ModalAnalysis:
    """The first ``count`` natural modes of ``robot`` about the equilibrium of ``tensions``.

    Parameters
    ----------
    robot
        The robot (its dynamics: the full physics oscillates; the paper's dynamics, with no
        translational inertia, is overdamped).
    tensions
        The equilibrium's tensions, N (default: zero, the straight shape).
    count
        Modes to report (the slowest).
    dt
        The simulator's step, s.
    nodes_per_segment
        Simulate a coarse copy with this many spatial steps per segment (the NMPC's model has
        5; faster, and its first modes are the rod's to a few per cent); default: the robot's.
    periods, max_steps
        The responses run ``periods`` first periods of :func:`cantilever_period` (at least 200
        steps, at most ``max_steps``).
    amplitude
        The pulse's tension, N, held for one step: small, so that the response is linear in
        it (at 0.05 N the axial shortening, quadratic in the bending, showed as a mode of half
        the first period).

    Returns
    -------
    ModalAnalysis
    """
    from rodocp.sim import Simulator

    if isinstance(count, bool) or int(count) < 1:
        raise ValueError(f"count must be an integer >= 1, got {count!r}")
    model = robot
    if nodes_per_segment is not None:
        from rodocp.control.nmpc import coarse_robot

        model = coarse_robot(robot, nodes_per_segment)
    u0 = np.zeros(robot.num_tendons) if tensions is None else robot.check_tensions(tensions)
    steps = int(np.clip(np.ceil(periods * cantilever_period(robot) / dt), 200, max_steps))
    sim = Simulator(model, dt=dt)
    rest = sim.reset(u0).subsample(2).ravel()
    first = np.cumsum([0] + [len(s.tendons) for s in robot.segments])[:-1]
    responses = []
    for j in first:  # the first tendon of each segment
        sim.reset(u0)
        pulse = u0.copy()
        pulse[j] += amplitude
        y = [sim.step(pulse).subsample(2).ravel() - rest]
        y += [sim.step(u0).subsample(2).ravel() - rest for _ in range(steps - 1)]
        responses.append(np.array(y) / amplitude)
    markov = np.stack(responses, axis=2)  # (steps, outputs, inputs)
    poles = _era_poles(markov, dt)
    oscillating = sorted((s for s in poles if s.imag > 1e-9), key=lambda s: abs(s.imag))
    modes = tuple(Mode(float(2 * np.pi / s.imag), float(-s.real / abs(s)))
                  for s in oscillating[:int(count)])
    real = [s.real for s in poles if abs(s.imag) <= 1e-9 and s.real < 0]
    slowest = -1.0 / max(real) if real else None
    return ModalAnalysis(robot.name, tuple(float(u) for u in u0), modes, slowest, steps,
                         model.segments[0].nodes)


def _era_poles(markov: np.ndarray, dt: float, energy: float = 1 - 1e-9) -> np.ndarray:
    """Continuous-time poles of the linear model that ERA realizes from impulse responses
    ``markov`` (steps, outputs, inputs): the order is where the Hankel matrix's singular
    values hold ``energy`` of the total (at most half its rank)."""
    k, p, m = markov.shape
    rows = cols = max(2, (k - 1) // 2)
    H0 = np.zeros((rows * p, cols * m))
    H1 = np.zeros_like(H0)
    for i in range(rows):
        for j in range(cols):
            H0[i * p:(i + 1) * p, j * m:(j + 1) * m] = markov[i + j]
            H1[i * p:(i + 1) * p, j * m:(j + 1) * m] = markov[i + j + 1]
    U, sv, Vt = np.linalg.svd(H0, full_matrices=False)
    share = np.cumsum(sv ** 2) / np.sum(sv ** 2)
    n = int(min(np.searchsorted(share, energy) + 1, len(sv) // 2, 60))
    S = np.diag(sv[:n] ** -0.5)
    A = S @ U[:, :n].T @ H1 @ Vt[:n].T @ S
    lam = np.linalg.eigvals(A)
    lam = lam[np.abs(lam) > 1e-12]
    return np.log(lam.astype(complex)) / dt

