"""The ``rodocp`` command: its parser and entry point."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from rodocp.cli import (
    calibrate,
    collect,
    compare,
    control,
    demo,
    fit,
    modes,
    simulate,
    statics,
)
from rodocp.cli.common import UserError, check_seeds
from rodocp.robot import RobotDefinitionError

COMMANDS = (statics, modes, simulate, collect, fit, calibrate, control, compare, demo)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``rodocp`` with every sub-command."""
    from rodocp import __version__

    parser = argparse.ArgumentParser(
        prog="rodocp",
        description="Modeling and optimal control of tendon-driven continuum robots.",
        epilog="run 'rodocp COMMAND --help' for a command's options and examples")
    parser.add_argument("--version", action="version", version=f"rodocp {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rodocp`` command."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        check_seeds(args)
        return int(args.func(args) or 0)
    except (UserError, RobotDefinitionError, FileNotFoundError) as err:
        print(f"rodocp {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"rodocp {args.command}: interrupted", file=sys.stderr)
        return 130
