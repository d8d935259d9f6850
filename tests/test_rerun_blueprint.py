"""Every .rrd carries a blueprint (issue #38): the viewer opens a rollout with a large 3D view
of the robot and the target, the shape error in mm in a plot of its own, all tensions in one
plot and the solve times, instead of its own heuristic grid of one plot per series."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest

import rodocp
from rodocp.control import TargetTensions, random_target, run_closed_loop
from rodocp.viz.rerun_log import RolloutLogger, rollout_blueprint


def views(path) -> list[tuple[str, str, str]]:
    """(class, name, origin) of every view in the blueprint stored in ``path``."""
    proc = subprocess.run([sys.executable, "-m", "rerun_cli", "rrd", "print", "-vvv", str(path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    rows = re.findall(r"┆ \[(3D|TimeSeries)\]\s+┆ \[([^\]]*(?:\][^\]┆]*)*)\]\s+┆ \[([^\]]+)\]",
                      proc.stdout)
    return sorted(rows)


def test_a_closed_loop_rollout_opens_with_its_blueprint(tmp_path):
    robot = rodocp.load_robot("tendon_1seg", dynamics="paper")
    target = random_target(robot, 0)
    rrd = tmp_path / "run.rrd"
    res = run_closed_loop(robot, TargetTensions(robot.num_tendons), target, 3, rrd=rrd)
    assert res.mse.size == 4
    assert views(rrd) == sorted([
        ("3D", "tendon_1seg: robot, tendons, target", "world"),
        ("TimeSeries", "shape error (RMS) [mm]", "plots/shape_error_mm"),
        ("TimeSeries", "tensions [N]", "plots/tension"),
        ("TimeSeries", "solve time [s]", "plots")])


def test_the_blueprint_gives_the_3d_view_most_of_the_width_and_fits_the_file():
    import rerun.blueprint as rrb

    robot = rodocp.load_robot("tendon_2seg")
    layout = rollout_blueprint(robot).root_container
    assert isinstance(layout, rrb.Horizontal)
    assert list(layout.column_shares) == [3, 2]
    space, plots = layout.contents
    assert isinstance(space, rrb.Spatial3DView)
    assert [v.name for v in plots.contents] == ["shape error (RMS) [mm]", "tensions [N]",
                                                "solve time [s]"]
    simulation = rollout_blueprint(robot, "simulation").root_container.contents[1]
    assert [v.name for v in simulation.contents] == ["tensions [N]",
                                                     "simulator effort per step"]
    shape = rollout_blueprint(robot, "shape").root_container  # one view: Rerun wraps it in tabs
    assert [type(v) for v in shape.contents] == [rrb.Spatial3DView]
    with pytest.raises(ValueError, match="kind"):
        rollout_blueprint(robot, "movie")


def test_the_logged_shape_error_is_the_rms_in_mm(tmp_path):
    from rerun.chunk import RrdReader

    robot = rodocp.load_robot("tendon_1seg", dynamics="paper")
    target = random_target(robot, 1)
    rrd = tmp_path / "run.rrd"
    res = run_closed_loop(robot, TargetTensions(robot.num_tendons), target, 2, rrd=rrd)
    logged = {}
    for chunk in RrdReader(str(rrd)).stream():
        if str(chunk.entity_path) == "/plots/shape_error_mm":
            batch = chunk.to_record_batch()
            for step, value in zip(batch.column("step").to_pylist(),
                                   batch.column("Scalars:scalars").to_pylist(), strict=True):
                logged[int(step)] = value[0]
    np.testing.assert_allclose([logged[k] for k in range(3)], 1e3 * np.sqrt(res.mse),
                               rtol=1e-6)
    with RolloutLogger(robot, tmp_path / "shape.rrd", kind="shape") as log:
        log.log_shape(rodocp.solve_statics(robot, [1.0, 0.0, 0.0]))
