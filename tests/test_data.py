"""The ramp-and-hold schedule follows the paper's formula and is reproducible."""

import numpy as np
import pytest

from rodocp.data import RampHoldSchedule


def test_schedule_matches_formula():
    s = RampHoldSchedule(3, seed=4, index=2)
    assert s.num_steps == 250
    u = s.tensions()
    np.testing.assert_allclose(u[39], s.targets[0])  # end of the first ramp
    np.testing.assert_allclose(u[40:50], np.tile(s.targets[0], (10, 1)))  # hold
    # ramp to target 1: u = u_0 + θ (u_1 − u_0), θ = (j + 1)/t_r
    np.testing.assert_allclose(u[50 + 9], s.targets[0] + 0.25 * (s.targets[1] - s.targets[0]))
    np.testing.assert_allclose(u[19], 0.5 * s.targets[0])
    assert u.min() >= 0 and u.max() <= 8.0
    np.testing.assert_allclose(s.tension(10_000), s.targets[-1])


def test_schedule_is_reproducible_per_trajectory():
    a = RampHoldSchedule(6, seed=1, index=7).targets
    np.testing.assert_array_equal(a, RampHoldSchedule(6, seed=1, index=7).targets)
    assert not np.allclose(a, RampHoldSchedule(6, seed=1, index=8).targets)


def test_schedule_validation():
    with pytest.raises(ValueError, match="ramp_steps must be an integer >= 1"):
        RampHoldSchedule(3, ramp_steps=0)
