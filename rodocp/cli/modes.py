"""``rodocp modes``: a robot's first natural periods and damping ratios."""

from __future__ import annotations

import argparse

from rodocp.cli.common import UserError, add_command, add_robot_arguments, load_robot_from_args


def add_parser(sub) -> None:
    """Register the ``modes`` sub-command."""
    p = add_command(sub, "modes", "first natural periods and damping ratios, at the straight "
                    "shape and at a target", [
                        "rodocp modes tendon_3seg",
                        "rodocp modes my_robot.toml --target-seed 4 --count 5",
                        "rodocp modes tendon_2seg --nodes 5 --window 2"])
    add_robot_arguments(p)
    p.add_argument("--target-seed", type=int, default=0,
                   help="also about the static shape of this seeded random target (default 0)")
    p.add_argument("--count", type=int, default=3, help="modes to print (default 3)")
    p.add_argument("--nodes", type=int, default=None,
                   help="simulate a coarse copy with this many spatial steps per segment "
                        "(faster; the NMPC's model has 5); default: the robot's own")
    p.add_argument("--window", type=float, default=2.0,
                   help="a control window, s: a warning when it is shorter than the first "
                        "period (default 2, a comparison's 200 steps)")
    p.set_defaults(func=cmd_modes)


def cmd_modes(args: argparse.Namespace) -> int:
    from rodocp.control import random_target
    from rodocp.modes import natural_modes

    robot = load_robot_from_args(args, controlled=True)
    if args.count < 1:
        raise UserError(f"--count must be >= 1, got {args.count}")
    if args.nodes is not None and args.nodes < 1:
        raise UserError(f"--nodes must be >= 1, got {args.nodes}")
    target = random_target(robot, args.target_seed)
    print(f"{robot.name} ({robot.dynamics} dynamics), linearized by impulse responses "
          f"(ERA){'' if args.nodes is None else f' of a {args.nodes}-node/segment copy'}:")
    first = None
    for label, tensions in (("straight shape", None),
                            (f"target {args.target_seed}", target.tensions)):
        modes = natural_modes(robot, tensions, count=args.count,
                              nodes_per_segment=args.nodes)
        first = first or modes.first_period_s
        print(f"  {label}: {modes.describe()}")
    if first is not None and first > args.window:
        print(f"warning: the {args.window:g} s window is shorter than the first period "
              f"({first:.3g} s): a controller sees less than one swing of the rod")
    return 0
