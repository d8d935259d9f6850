"""``rodocp collect``: ramp-and-hold trajectories into a Zarr dataset."""

from __future__ import annotations

import argparse

from rodocp.cli.common import (
    UserError,
    add_command,
    add_progress_option,
    add_robot_arguments,
    add_scenario_options,
    add_scheduler_timeout_option,
    check_scheduler,
    load_robot_from_args,
    scenario_from_args,
)


def add_parser(sub) -> None:
    """Register the ``collect`` sub-command."""
    p = add_command(sub, "collect", "collect ramp-and-hold trajectories into a Zarr store", [
        "rodocp collect tendon_3seg --trajectories 480 --workers 2 --out data/3seg.zarr",
        "rodocp collect tendon_3seg --out data/3seg.zarr --workers 2 --resume",
        "rodocp collect tendon_5seg --dynamics paper --scheduler tcp://10.0.0.1:8786 "
        "--out 5seg.zarr",
        "rodocp collect tendon_2seg --scenario realistic --scenario-seed 1 --out true1.zarr"])
    add_robot_arguments(p)
    p.add_argument("--trajectories", type=int, default=480)
    p.add_argument("--steps", type=int, default=250)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--dt", type=float, default=0.01)
    p.add_argument("--points-per-segment", type=int, default=10)
    p.add_argument("--full-shape", action="store_true", help="also store every node")
    p.add_argument("--out", required=True, help="output .zarr directory")
    ex = p.add_mutually_exclusive_group()
    ex.add_argument("--workers", type=int, default=1, help="local worker processes")
    ex.add_argument("--scheduler", help="Dask scheduler address, or 'local' for a local "
                                        "Dask cluster (its size: --dask-workers)")
    p.add_argument("--dask-workers", type=int, default=2, help="workers of --scheduler local")
    add_scheduler_timeout_option(p)
    p.add_argument("--resume", action="store_true", help="continue an interrupted collection")
    p.add_argument("--on-failure", choices=("skip", "retry"), default="skip",
                   help="on resume, skip or retry trajectories whose simulation failed")
    add_scenario_options(p)
    add_progress_option(p)
    p.set_defaults(func=cmd_collect)


def cmd_collect(args: argparse.Namespace) -> int:
    from rodocp.collect import CollectionSettings, collect
    from rodocp.dataset import DatasetError

    world = scenario_from_args(args)
    # data come from the true robot
    robot = world.true_robot(load_robot_from_args(args, controlled=True))
    if not args.out.endswith(".zarr"):
        raise UserError(f"--out: expected a directory ending in .zarr, got {args.out!r}")
    check_scheduler(args)
    try:
        settings = CollectionSettings(
            trajectories=args.trajectories, steps=args.steps, seed=args.seed, dt=args.dt,
            points_per_segment=args.points_per_segment, full_shape=args.full_shape,
            noise_mm=world.noise_mm)
    except ValueError as err:
        raise UserError(str(err)) from None
    workers = args.dask_workers if args.scheduler else args.workers
    try:
        summary = collect(robot, args.out, settings, workers=workers, scheduler=args.scheduler,
                          resume=args.resume, on_failure=args.on_failure,
                          progress=args.progress)
    except (DatasetError, ValueError) as err:
        raise UserError(str(err)) from None
    except KeyboardInterrupt:
        raise UserError(f"interrupted; completed trajectories are kept in {args.out}; "
                        "continue with --resume") from None
    snaps = summary.completed * settings.steps
    print(f"{robot.name}: {summary.completed} trajectories ({snaps} snapshots) in "
          f"{summary.seconds:.1f} s, {summary.failed} failed, {summary.skipped} skipped; "
          f"{summary.total_complete}/{settings.trajectories} complete in {summary.path}"
          + (f" ({summary.build})" if summary.build else ""))
    return 0 if summary.failed == 0 else 1
