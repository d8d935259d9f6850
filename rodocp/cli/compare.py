"""``rodocp compare``: Koopman MPC against nonlinear MPC on any robot, as on hardware."""

from __future__ import annotations

import argparse
import shlex
import sys

from rodocp.cli.common import (
    UserError,
    add_command,
    add_robot_arguments,
    add_scheduler_timeout_option,
    check_scheduler,
)


def add_comparison_options(p: argparse.ArgumentParser, *, scenario: str, targets: int,
                           trajectories: int, controllers: str, resume: bool = True) -> None:
    """The options of a comparison (``compare`` and its preset ``demo``), with defaults
    (``--resume`` unless ``resume`` is False)."""
    from rodocp.compare.controllers import ALIASES
    from rodocp.control.scenario import SCENARIOS

    p.add_argument("--scenario", choices=tuple(SCENARIOS), default=scenario,
                   help=f"the simulated world: ideal (the robot is its model, exact sensors), "
                        f"noisy (0.5 mm sensor noise), mismatch (3 true robots with seeded "
                        f"parameter errors), realistic (both); default {scenario}")
    p.add_argument("--targets", type=int, default=targets,
                   help=f"seeded random targets (default {targets})")
    p.add_argument("--steps", type=int, default=200,
                   help="closed-loop steps of 10 ms per target (default 200)")
    p.add_argument("--controllers", default=controllers,
                   help=f"comma-separated, of: {', '.join(ALIASES)} (nmpc: the real-time "
                        f"iteration with sensitivities every 3 re-plans; nmpc-ipopt: the same "
                        f"problem by IPOPT); default {controllers}")
    p.add_argument("--trajectories", type=int, default=trajectories,
                   help=f"training trajectories collected from each true robot (default "
                        f"{trajectories})")
    p.add_argument("--workers", type=int, default=2,
                   help="worker processes for the data and the closed loops (default 2)")
    p.add_argument("--scheduler",
                   help="run on a Dask cluster: a scheduler address (tcp://HOST:PORT) or "
                        "'local' (a local cluster of --workers processes)")
    add_scheduler_timeout_option(p)
    if resume:
        p.add_argument("--resume", action="store_true",
                       help="continue the run log in --out of an interrupted comparison")


def add_parser(sub) -> None:
    """Register the ``compare`` sub-command."""
    from rodocp.compare.controllers import DEFAULT_CONTROLLERS
    from rodocp.compare.settings import DATA_TRAJECTORIES

    p = add_command(sub, "compare", "compare Koopman MPC with nonlinear MPC on a robot, with "
                    "a report", [
                        "rodocp compare my_robot.toml",
                        "rodocp compare tendon_2seg --targets 20 --out cmp2 --workers 2",
                        "rodocp compare tendon_1seg --dynamics paper --scenario ideal "
                        "--controllers koopman,nmpc,nmpc-ipopt,quasi-static",
                        "rodocp compare my_robot.toml --out cmp --resume"])
    add_robot_arguments(p)
    p.add_argument("--out", help="output folder (default: compare-<robot name>)")
    add_comparison_options(p, scenario="realistic", targets=10,
                           trajectories=DATA_TRAJECTORIES,
                           controllers=",".join(DEFAULT_CONTROLLERS))
    p.set_defaults(func=cmd_compare)


def settings_from_args(args: argparse.Namespace):
    """The :class:`~rodocp.compare.ComparisonSettings` of the parsed options (checked before
    anything compiles)."""
    from rodocp.compare import ComparisonError, ComparisonSettings

    if args.workers < 1:
        raise UserError(f"--workers must be >= 1, got {args.workers}")
    check_scheduler(args)
    try:
        return ComparisonSettings(scenario=args.scenario, targets=args.targets,
                                  steps=args.steps, trajectories=args.trajectories,
                                  controllers=tuple(args.controllers.split(",")))
    except ComparisonError as err:  # name the option, as on the command line
        text = str(err)
        if text.startswith(("targets ", "steps ", "trajectories ")):
            text = f"--{text}"
        elif "controller" in text:
            text = f"--controllers: {text}"
        raise UserError(text) from None


def run_comparison(robot, out: str, settings, args: argparse.Namespace, argv_name: str, *,
                   restart_on_change: bool = False) -> int:
    """Run a comparison, print its table and failures; 1 if a controller failed everywhere."""
    from rodocp.compare import ComparisonError, compare
    from rodocp.compare.report import TABLE_HEADER, table_rows

    command = " ".join(["rodocp", argv_name, *map(shlex.quote, sys.argv[2:])]) \
        if len(sys.argv) > 1 and sys.argv[1] == argv_name else f"rodocp {argv_name}"
    try:
        result = compare(robot, out, settings, workers=args.workers, scheduler=args.scheduler,
                         resume=args.resume, command=command, progress=True,
                         restart_on_change=restart_on_change, owner=argv_name)
    except ComparisonError as err:
        raise UserError(str(err)) from None
    rows = table_rows(result.results)
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(TABLE_HEADER)]
    print()
    for row in [TABLE_HEADER, *rows]:
        print("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip())
    print(f"\nreport: {result.report} (results.json, error_over_time.png, rollouts/*.rrd)")
    for name, diagnosis in result.failing.items():
        print(f"FAILED on every target: {name}: {diagnosis}", file=sys.stderr)
    return 1 if result.failing else 0


def cmd_compare(args: argparse.Namespace) -> int:
    from rodocp.cli.common import load_robot_from_args

    settings = settings_from_args(args)
    robot = load_robot_from_args(args, controlled=True)
    return run_comparison(robot, args.out or f"compare-{robot.name}", settings, args, "compare")
