"""``rodocp simulate``: a dynamic rollout with a progress bar, Rerun file and figure."""

from __future__ import annotations

import argparse
import time

import numpy as np

from rodocp.cli.common import (
    UserError,
    add_command,
    add_progress_option,
    add_robot_arguments,
    load_robot_from_args,
    output_path,
    parse_tensions,
)
from rodocp.compile import describe_build
from rodocp.progress import progress_bar


def add_parser(sub) -> None:
    """Register the ``simulate`` sub-command."""
    p = add_command(sub, "simulate", "simulate a robot's dynamics under given tensions", [
        "rodocp simulate tendon_2seg --tensions 3,0,0,0,0,0 --duration 2 --plot tip.png",
        "rodocp simulate tendon_3seg --ramp-hold 0 --dynamics paper --save rollout.rrd"])
    add_robot_arguments(p)
    src = p.add_mutually_exclusive_group()
    src.add_argument("--tensions", help="constant comma-separated tensions in N")
    src.add_argument("--ramp-hold", type=int, metavar="SEED",
                     help="the paper's ramp-and-hold inputs, trajectory 0 of SEED")
    p.add_argument("--duration", type=float, default=2.5, help="simulated time in s")
    p.add_argument("--dt", type=float, default=0.01, help="time step in s")
    p.add_argument("--save", help="write the rollout to a Rerun .rrd file")
    p.add_argument("--plot", help="write a figure of the tip position over time (.png)")
    add_progress_option(p)
    p.set_defaults(func=cmd_simulate)


def cmd_simulate(args: argparse.Namespace) -> int:
    from rodocp.data import RampHoldSchedule
    from rodocp.sim import SimulationError, Simulator

    robot = load_robot_from_args(args)
    save = output_path(args.save, (".rrd",), "--save")
    plot = output_path(args.plot, (".png", ".pdf", ".svg"), "--plot")
    if not (np.isfinite(args.duration) and args.duration > 0):
        raise UserError(f"--duration must be > 0 s, got {args.duration}")
    if not (np.isfinite(args.dt) and 0 < args.dt <= args.duration):
        raise UserError(f"--dt must be in (0, duration], got {args.dt}")
    if args.tensions is not None:
        constant = parse_tensions(args.tensions, robot)

        def tension(_k):
            return constant
    else:
        schedule = RampHoldSchedule(robot.num_tendons, seed=args.ramp_hold or 0)
        tension = schedule.tension
    steps = int(round(args.duration / args.dt))
    t0 = time.perf_counter()
    sim = Simulator(robot, dt=args.dt)
    setup = time.perf_counter() - t0
    shape = sim.reset()
    logger = None
    if save:
        from rodocp.viz.rerun_log import RolloutLogger
        logger = RolloutLogger(robot, save, kind="simulation")
        logger.log_shape(shape, 0)
    tips, times, iters, jacs = [shape.tip_position], [0.0], [], []
    wall = 0.0
    failed = None
    try:
        for k in progress_bar(range(steps), desc=f"simulate {robot.name}", unit="step",
                              progress=args.progress, leave=False):
            try:
                shape = sim.step(tension(k))
            except SimulationError as err:
                failed = err
                break
            st = sim.last_stats
            wall += st.seconds
            iters.append(st.iterations)
            jacs.append(st.jacobian_evaluations)
            tips.append(shape.tip_position)
            times.append(shape.time)
            if logger:
                logger.log_shape(shape, k + 1, newton_iterations=st.iterations,
                                 jacobian_evaluations=st.jacobian_evaluations,
                                 retried=st.retried,
                                 substeps=st.substeps, step_time_ms=1e3 * st.seconds)
    finally:
        if logger:
            logger.close()
    n = len(iters)
    print(f"{robot.name}: {n} steps of {args.dt * 1e3:g} ms in {wall:.2f} s "
          f"(real-time factor {n * args.dt / max(wall, 1e-12):.2f}x, "
          f"{1e3 * wall / max(n, 1):.2f} ms/step), Newton iterations "
          f"{np.mean(iters) if iters else 0:.1f}/step, Jacobians "
          f"{np.mean(jacs) if jacs else 0:.2f}/step; set-up {setup:.1f} s "
          f"({describe_build(sim.compile_info)}); "
          f"tip = {np.round(shape.tip_position, 4).tolist()} m")
    if plot:
        from rodocp.viz.figures import plot_time_series
        plot_time_series(np.array(times), {"tip": np.array(tips)}, plot, ylabel="tip position [m]",
                         title=f"{robot.name}: tip position (x, y, z)")
        print(f"figure: {plot}")
    if save:
        print(f"rerun: {save}  (open with: rerun {save})")
    if failed:
        raise UserError(str(failed))
    return 0
