"""The ``rodocp`` command line: ``statics``, ``simulate``, ``collect``, ``fit``, ``control``,
``demo``.

User errors (bad model, bad tensions, malformed files) print one line to stderr and exit with
status 2; no traceback.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rodocp.robot import RobotDefinitionError, load_robot


class UserError(Exception):
    """An error in what the user asked for (printed as one line, exit status 2)."""


def parse_tensions(text: str, robot) -> np.ndarray:
    """Parse ``"2,0,0"`` into a validated tension vector for ``robot``."""
    try:
        values = [float(v) for v in text.replace(" ", "").split(",") if v != ""]
    except ValueError:
        raise UserError(
            f"--tensions: expected comma-separated numbers in N, got {text!r}") from None
    try:
        return robot.check_tensions(values)
    except ValueError as err:
        raise UserError(f"--tensions: {err}") from None


def add_robot_arguments(parser: argparse.ArgumentParser) -> None:
    """The robot positional argument and ``--dynamics`` (one name for it in every command)."""
    parser.add_argument("model", help="shipped model name (e.g. tendon_3seg) or path to a "
                                      ".toml file")
    add_dynamics_option(parser)


def add_dynamics_option(parser: argparse.ArgumentParser) -> None:
    """``--dynamics full|paper``: override the robot definition's rod dynamics."""
    from rodocp.robot import DYNAMICS

    parser.add_argument(
        "--dynamics", choices=tuple(DYNAMICS), default=None,
        help="rod dynamics: 'full' (translational and rotary inertia) or 'paper' (the "
             "paper's model, no translational inertia: quasi-static shape); default: what "
             "the robot definition says ([dynamics] translational_inertia, else full)")


def load_robot_from_args(args: argparse.Namespace):
    """The robot named by ``args.model`` with ``args.dynamics`` applied."""
    return load_robot(args.model, dynamics=getattr(args, "dynamics", None))


def _output_path(path: str | None, suffixes: Sequence[str], option: str) -> Path | None:
    if path is None:
        return None
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise UserError(
            f"{option}: expected a file ending in {' or '.join(suffixes)}, got {path!r}")
    return p


def cmd_statics(args: argparse.Namespace) -> int:
    from rodocp.rod.statics import statics_solver
    from rodocp.viz.figures import plot_shapes

    robot = load_robot_from_args(args)
    plot = _output_path(args.plot, (".png", ".pdf", ".svg"), "--plot")
    save = _output_path(args.save, (".rrd",), "--save")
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
          f"({'cached' if solver.compile_info['cached'] else 'built'}"
          f"{', compiled C' if solver.compile_info['compiled'] else ', CasADi VM'})")
    if plot:
        plot_shapes([shape], plot, labels=[f"τ = {np.round(tensions, 3).tolist()} N"],
                    title=f"{robot.name}: static shape")
        print(f"figure: {plot}")
    if save:
        from rodocp.viz.rerun_log import RolloutLogger
        with RolloutLogger(robot, save) as log:
            log.log_shape(shape, 0)
        print(f"rerun: {save}  (open with: rerun {save})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rodocp",
        description="Modeling and optimal control of tendon-driven continuum robots.")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("statics", help="static shape of a robot for given tendon tensions")
    p.add_argument("model", help="shipped model name (e.g. tendon_3seg) or path to a .toml file")
    p.add_argument("--tensions", help="comma-separated tensions in N (default: all zero)")
    p.add_argument("--plot", help="write a 3D figure of the backbone (.png/.pdf/.svg)")
    p.add_argument("--save", help="write the shape to a Rerun .rrd file")
    p.set_defaults(func=cmd_statics)
    from rodocp import collect_cli, control_cli, demo, koopman_cli, sim_cli
    sim_cli.add_parser(sub)
    collect_cli.add_parser(sub)
    koopman_cli.add_parser(sub)
    control_cli.add_parser(sub)
    demo.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rodocp`` command."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UserError, RobotDefinitionError, FileNotFoundError) as err:
        print(f"rodocp {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"rodocp {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
