"""What every ``rodocp`` command shares: the user-error type, argument parsing helpers and the
checks of output paths.

User errors (bad model, bad tensions, malformed files) print one line to stderr and exit with
status 2, without a traceback.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rodocp.robot import DYNAMICS, Robot, load_robot


class UserError(Exception):
    """An error in what the user asked for (printed as one line, exit status 2)."""


def check_seeds(args: argparse.Namespace) -> None:
    """Every seed option (``--seed``, ``--…-seed``) is an integer ≥ 0, as NumPy's seeds are:
    checked before any work, so that a bad seed is one line and exit status 2."""
    for name, value in vars(args).items():
        if (name == "seed" or name.endswith("_seed")) and value is not None and value < 0:
            raise UserError(f"--{name.replace('_', '-')}: expected an integer >= 0 (a seed), "
                            f"got {value}")


def add_command(sub, name: str, help: str, examples: Sequence[str]) -> argparse.ArgumentParser:
    """A sub-command parser whose ``--help`` ends with usage examples."""
    epilog = "examples:\n" + "\n".join(f"  {line}" for line in examples)
    return sub.add_parser(name, help=help, description=help[:1].upper() + help[1:] + ".",
                          epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter)


def parse_tensions(text: str, robot: Robot) -> np.ndarray:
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
    parser.add_argument(
        "--dynamics", choices=tuple(DYNAMICS), default=None,
        help="rod dynamics: 'full' (translational and rotary inertia) or 'paper' (the "
             "paper's model, no translational inertia: quasi-static shape); default: what "
             "the robot definition says ([dynamics] translational_inertia, else full)")


def add_progress_option(parser: argparse.ArgumentParser) -> None:
    """``--progress``: a progress bar even when stderr is not a terminal."""
    parser.add_argument(
        "--progress", action="store_const", const="bar", default=True,
        help="show a progress bar even when stderr is not a terminal (default: a bar on a "
             "terminal, one line per 10 %% otherwise)")


def add_scenario_options(parser: argparse.ArgumentParser) -> None:
    """``--scenario`` and ``--scenario-seed``: the simulated world against the nominal robot."""
    from rodocp.control.scenario import SCENARIOS

    parser.add_argument(
        "--scenario", choices=tuple(SCENARIOS), default="ideal",
        help="how the simulated robot differs from the given one: ideal (it is the model), "
             "noisy (0.5 mm sensor noise), mismatch (a true robot with seeded parameter "
             "errors: E ±10 %%, offsets ±1 mm, damping ×[0.5, 2], lengths ±1 %%), realistic "
             "(both); default ideal")
    parser.add_argument("--scenario-seed", type=int, default=0,
                        help="which true robot and noise draw (default 0)")


def scenario_from_args(args: argparse.Namespace):
    """The :class:`~rodocp.control.scenario.Scenario` of ``--scenario``/``--scenario-seed``."""
    from rodocp.control.scenario import scenario

    return scenario(args.scenario, args.scenario_seed)


def load_robot_from_args(args: argparse.Namespace, *, controlled: bool = False) -> Robot:
    """The robot of ``--model`` / ``--dynamics``; with ``controlled`` (collect, control,
    compare), a robot with no tendon is refused: nothing could move it."""
    robot = load_robot(args.model, dynamics=getattr(args, "dynamics", None))
    if controlled and robot.num_tendons == 0:
        raise UserError(f"robot {robot.name!r} ({args.model}) has no tendons: nothing can "
                        f"control it; add [[segments.tendons]] to its segments")
    return robot


def add_scheduler_timeout_option(parser: argparse.ArgumentParser) -> None:
    """``--scheduler-timeout S``: how long to wait for a ``--scheduler`` address."""
    parser.add_argument("--scheduler-timeout", type=float, default=30.0, metavar="S",
                        help="seconds to wait for the Dask scheduler at --scheduler before "
                             "giving up (default 30)")


def check_scheduler(args: argparse.Namespace) -> None:
    """Reach the Dask scheduler of ``--scheduler`` (an address) within
    ``--scheduler-timeout`` before any work starts, or say in one line that it cannot be."""
    address = getattr(args, "scheduler", None)
    if address in (None, "local"):
        return
    timeout = args.scheduler_timeout
    if not timeout > 0:
        raise UserError(f"--scheduler-timeout must be > 0 s, got {timeout!r}")
    import logging

    from dask.distributed import Client

    logging.getLogger("distributed").setLevel(logging.CRITICAL)  # its retries are not news
    try:
        Client(address, timeout=timeout).close()
    except (OSError, TimeoutError, ValueError) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise UserError(f"--scheduler: cannot reach the Dask scheduler at {address!r} within "
                        f"{timeout:g} s ({reason[:160]})") from None


def output_path(path: str | None, suffixes: Sequence[str], option: str) -> Path | None:
    """``path`` as a Path, after checking it ends in one of ``suffixes`` (None stays None)."""
    if path is None:
        return None
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise UserError(
            f"{option}: expected a file ending in {' or '.join(suffixes)}, got {path!r}")
    return p
