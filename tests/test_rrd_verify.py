"""Rerun's verifier, as the test suite uses it on every .rrd a test writes (conftest.py)."""

import numpy as np
import pytest
from conftest import verify_rrd

from rodocp.robot import load_robot
from rodocp.rod.statics import solve_statics
from rodocp.viz.rerun_log import RolloutLogger


def test_verify_rrd_accepts_a_rollout_and_rejects_what_is_not_one(tmp_path):
    robot = load_robot("tendon_1seg")
    good = tmp_path / "shape.rrd"
    with RolloutLogger(robot, good) as log:
        log.log_shape(solve_statics(robot, np.array([1.0, 0.0, 0.0])), 0)
    verify_rrd(good)
    bad = tmp_path / "not_a_recording.txt"
    bad.write_text("not a recording")
    with pytest.raises(AssertionError, match="rrd verify failed"):
        verify_rrd(bad)
    truncated = tmp_path / "truncated.bin"
    truncated.write_bytes(good.read_bytes()[:300])
    with pytest.raises(AssertionError, match="rrd verify failed"):
        verify_rrd(truncated)
