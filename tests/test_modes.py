"""A robot's natural modes (issue #46): the first bending period of a clamped–free rod, and
the overdamped paper's dynamics."""

from __future__ import annotations

import pytest

import rodocp
from rodocp.cli import main
from rodocp.modes import cantilever_period, natural_modes


def test_the_first_period_is_the_euler_bernoulli_cantilevers():
    # f1 = 1.8751² / 2π √(EI / ρA L⁴) = 1.399 Hz for the paper's 1 m segment of r = 1 mm
    robot = rodocp.load_robot("tendon_1seg")
    assert cantilever_period(robot) == pytest.approx(1 / 1.399, rel=1e-3)
    modes = natural_modes(robot)
    assert modes.first_period_s == pytest.approx(1 / 1.399, rel=0.01)
    assert 0 < modes.modes[0].damping_ratio < 0.05  # lightly damped (Kelvin–Voigt)
    # the second bending mode: 6.27× faster for the beam (ω2/ω1 = (4.694/1.875)²)
    assert modes.modes[1].period_s == pytest.approx(modes.first_period_s / 6.27, rel=0.1)


def test_the_paper_dynamics_has_no_slow_swing():
    robot = rodocp.load_robot("tendon_1seg", dynamics="paper")
    modes = natural_modes(robot, nodes_per_segment=5)
    assert modes.first_period_s is None or modes.first_period_s < 0.1


def test_the_modes_command_warns_when_the_window_is_shorter_than_the_first_period(capsys):
    assert main(["modes", "tendon_1seg", "--nodes", "5", "--window", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "straight shape: 0.71" in out and "target 0: " in out
    assert "warning: the 0.5 s window is shorter than the first period (0.716 s)" in out
    assert main(["modes", "tendon_1seg", "--count", "0"]) == 2
