"""``rodocp statics``: the static shape of a robot for given tendon tensions."""

from __future__ import annotations

import argparse
import time

import numpy as np

from rodocp.cli.common import (
    add_command,
    add_robot_arguments,
    load_robot_from_args,
    output_path,
    parse_tensions,
)
from rodocp.compile import describe_build


def add_parser(sub) -> None:
    """Register the ``statics`` sub-command."""
    p = add_command(sub, "statics", "static shape of a robot for given tendon tensions", [
        "rodocp statics tendon_3seg --tensions 2,0,0,0,1,0,0,0,0 --plot shape.png",
        "rodocp statics my_robot.toml --save shape.rrd"])
    add_robot_arguments(p)
    p.add_argument("--tensions", help="comma-separated tensions in N (default: all zero)")
    p.add_argument("--plot", help="write a 3D figure of the backbone (.png/.pdf/.svg)")
    p.add_argument("--save", help="write the shape to a Rerun .rrd file")
    p.set_defaults(func=cmd_statics)


def cmd_statics(args: argparse.Namespace) -> int:
    from rodocp.rod.statics import statics_solver
    from rodocp.viz.figures import plot_shapes

    robot = load_robot_from_args(args)
    plot = output_path(args.plot, (".png", ".pdf", ".svg"), "--plot")
    save = output_path(args.save, (".rrd",), "--save")
    tensions = parse_tensions(args.tensions, robot) if args.tensions else np.zeros(
        robot.num_tendons)
    t0 = time.perf_counter()
    solver = statics_solver(robot)
    setup = time.perf_counter() - t0
    t0 = time.perf_counter()
    shape = solver.solve(tensions)
    solve = time.perf_counter() - t0
    tip = shape.tip_position
    res = solver.last_result
    print(f"{robot.name}: tip = [{tip[0]:+.6f}, {tip[1]:+.6f}, {tip[2]:+.6f}] m; "
          f"solve {solve * 1e3:.2f} ms ({res.iterations} Newton iterations, residual "
          f"{res.residual:.1e}); set-up {setup:.2f} s "
          f"({describe_build(solver.compile_info)})")
    if plot:
        plot_shapes([shape], plot, labels=[f"τ = {np.round(tensions, 3).tolist()} N"],
                    title=f"{robot.name}: static shape")
        print(f"figure: {plot}")
    if save:
        from rodocp.viz.rerun_log import RolloutLogger
        with RolloutLogger(robot, save, kind="shape") as log:
            log.log_shape(shape, 0)
        print(f"rerun: {save}  (open with: rerun {save})")
    return 0
