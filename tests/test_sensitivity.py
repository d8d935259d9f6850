"""The simulated points' sensitivity to the physical parameters (:mod:`rodocp.rod.sensitivity`)
against central differences of the simulation, on both rod dynamics, and the calibration's
Jacobian built from it."""

from __future__ import annotations

import numpy as np
import pytest

import rodocp
from rodocp.calibrate import PARAMETERS, _directions, _jacobian, _names, _residual, _robot
from rodocp.rod.sensitivity import ParameterSensitivity


def _tensions(robot, steps: int, seed: int = 0) -> np.ndarray:
    """A random walk of tensions from a loaded rest (so that the rest itself is bent)."""
    rng = np.random.default_rng(seed)
    tau = np.zeros((steps + 1, robot.num_tendons))
    tau[0] = 1.0
    for k in range(1, steps + 1):
        tau[k] = np.clip(tau[k - 1] + rng.normal(0.0, 0.4, robot.num_tendons), 0.0, None)
    return tau


def _points(robot, tensions: np.ndarray) -> np.ndarray:
    sens = ParameterSensitivity(robot, 0.01, points_per_segment=4)
    return sens.trajectory(tensions, np.zeros((len(sens.params), 1))).points


@pytest.mark.parametrize("dynamics", ["full", "paper"])
def test_the_sensitivity_matches_central_differences_of_the_simulation(dynamics):
    # every calibrated parameter, in the calibration's scaling (log factors, offsets in mm,
    # the tip force in N), from a bent rest
    robot = rodocp.load_robot("tendon_1seg", dynamics=dynamics)
    names = _names(robot, PARAMETERS)
    tensions = _tensions(robot, 25)
    sens = ParameterSensitivity(robot, 0.01, points_per_segment=4)
    out = sens.trajectory(tensions, _directions(robot, names, sens))
    assert out.steps == 25 and out.exact
    assert out.sensitivity.shape == (25, 12, len(names))
    for col, (name, _, _) in enumerate(names):
        h = np.zeros(len(names))
        h[col] = 1e-4
        fd = (_points(_robot(robot, names, h), tensions)
              - _points(_robot(robot, names, -h), tensions)) / 2e-4
        fd = fd.reshape(25, -1)
        scale = np.abs(fd).max()
        assert scale > 1e-4, name  # every parameter moves the points
        # central differences: truncation ~h², and the Newton tolerance (1e-9) over h
        np.testing.assert_allclose(out.sensitivity[:, :, col], fd, atol=1e-6 * scale,
                                   err_msg=name)


def test_bad_directions_are_refused():
    robot = rodocp.load_robot("tendon_1seg", dynamics="full")
    sens = ParameterSensitivity(robot, 0.01, points_per_segment=4)
    with pytest.raises(ValueError, match="directions must be"):
        sens.trajectory(np.zeros((3, 3)), np.zeros((3, 1)))


def test_the_calibrations_jacobian_falls_back_to_differences_where_a_window_sub_stepped(
        monkeypatch):
    # a window whose simulation needed backward-Euler sub-steps is not what the sensitivity
    # follows: its rows come from forward differences, which agree with the exact rows
    nominal = rodocp.load_robot("tendon_1seg", dynamics="full")
    names = _names(nominal, ("youngs_modulus", "offset"))
    x = np.full(len(names), 0.01)
    tensions = np.stack([_tensions(nominal, 12, seed) for seed in (1, 2)])
    robot = _robot(nominal, names, x)
    sim = rodocp.Simulator(robot, dt=0.01)
    points = np.zeros((2, 13, 4, 3))
    for i in range(2):
        sim.reset(tensions[i, 0])
        for k in range(1, 13):
            points[i, k] = sim.step(tensions[i, k]).subsample(4) + 1e-3
    args = (points, tensions, 12, 4, 0.01)
    exact, none = _jacobian(nominal, names, x, *args)
    assert none == 0
    trajectory = ParameterSensitivity.trajectory

    def sub_stepped(self, *a):
        out = trajectory(self, *a)
        out.exact = False
        return out

    monkeypatch.setattr(ParameterSensitivity, "trajectory", sub_stepped)
    differences, fallbacks = _jacobian(nominal, names, x, *args)
    assert fallbacks == 2
    # forward differences: first-order, error ~ step × curvature
    np.testing.assert_allclose(differences, exact, atol=2e-3 * np.abs(exact).max())
    assert _residual(robot, *args).shape == (exact.shape[0],)
