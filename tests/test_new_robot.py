"""A robot the package does not ship, end to end on the command line with a newcomer's defaults
(issue #27): TOML → statics → simulate → collect → fit → control.

The robot is a nitinol rod with its own length, radius and tendon layout, but the topology of a
shipped robot, so it compiles nothing: the commands say the compiled code was reused. With
enough data the chain controls the robot (≥ 10× reduction); with a starved data set the fit
warns and the controller stops with a diagnosis and a non-zero exit.
"""

from __future__ import annotations

import re

from conftest import run


def test_new_robot_chain_controls_it_on_the_defaults(robot_toml, tmp_path, capsys):
    code, out, _ = run(["statics", robot_toml, "--tensions", "1,0,0"], capsys)
    assert code == 0 and "tip = [" in out
    code, out, _ = run(["simulate", robot_toml, "--duration", "0.3"], capsys)
    assert code == 0 and "30 steps" in out
    assert "compiled code of this topology reused" in out  # the statics' compile served
    data = tmp_path / "nitinol.zarr"
    code, out, _ = run(["collect", robot_toml, "--trajectories", "60", "--steps", "150",
                        "--workers", "2", "--out", data], capsys)
    assert code == 0 and "60 trajectories" in out
    model = tmp_path / "nitinol.npz"
    code, out, err = run(["fit", data, "--out", model], capsys)
    assert code == 0 and "chosen by multi-step validation" in out, out
    assert "held-out trajectories, 60 steps ahead" in out
    assert all(line.startswith("warning: ") for line in err.splitlines()
               if "warning" in line)
    code, out, err = run(["control", robot_toml, "--koopman", model, "--target-seed", "3"],
                         capsys)
    assert "plant nitinol_1seg: compiled code of this topology reused" in out
    reduction = float(re.search(r"reduction ([0-9.e+]+)×", out).group(1))
    assert code == 0 and reduction >= 10, out + err


def test_starved_data_warn_at_the_fit_and_stop_the_controller_with_a_diagnosis(
        robot_toml, tmp_path, capsys):
    data = tmp_path / "starved.zarr"
    code, _, _ = run(["collect", robot_toml, "--trajectories", "6", "--steps", "40",
                      "--out", data], capsys)
    assert code == 0
    model = tmp_path / "starved.npz"
    code, out, err = run(["fit", data, "--alpha", "0", "--delays", "4", "--out", model],
                         capsys)
    assert code == 0
    assert "warning: few data" in err, err
    code, out, err = run(["control", robot_toml, "--koopman", model, "--steps", "40"], capsys)
    assert code == 1, out + err
    assert "control failed:" in err, err
