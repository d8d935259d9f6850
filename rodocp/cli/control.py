"""``rodocp control``: drive a simulated robot to a target shape in closed loop."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from rodocp.cli.common import (
    UserError,
    add_command,
    add_progress_option,
    add_robot_arguments,
    add_scenario_options,
    load_robot_from_args,
    output_path,
    parse_tensions,
    scenario_from_args,
)

CONTROLLERS = ("koopman", "nmpc", "rti", "nmpc-ipopt", "strain-rti", "quasistatic")
NODES = {"nmpc": 5, "rti": 5, "nmpc-ipopt": 10}
"""The default spatial steps per segment of each NMPC's prediction model."""
REFRESH = {"nmpc": 3, "rti": 1}
"""The default re-plans per refresh of each real-time iteration's sensitivities (nmpc: the
RTI of ``rodocp demo`` and ``rodocp compare``)."""


def add_parser(sub) -> None:
    """Register the ``control`` sub-command."""
    p = add_command(sub, "control", "closed-loop shape control of a simulated robot", [
        "rodocp control tendon_3seg --koopman koopman_3seg.npz --target-seed 4 --save run.rrd",
        "rodocp control tendon_2seg --controller nmpc --target-tensions 2,0,0,0,3,0 "
        "--plot nmpc.png",
        "rodocp control tendon_4seg --koopman k4.npz --offset-free --target-curve letter:R",
        "rodocp control tendon_2seg --controller nmpc-ipopt --nmpc-nodes 10 --target-seed 3",
        "rodocp control tendon_1seg --controller strain-rti --strain-model strain_1seg.npz"])
    add_robot_arguments(p)
    p.add_argument("--controller", choices=CONTROLLERS, default="koopman",
                   help="koopman: Koopman linear MPC (needs --koopman); nmpc: nonlinear MPC on "
                        "a coarse copy of the rod dynamics by the real-time iteration (one "
                        "Gauss-Newton QP per re-plan, sensitivities every 3 re-plans); rti: "
                        "the same with exact sensitivities at every re-plan; nmpc-ipopt: the "
                        "same problem solved by IPOPT; strain-rti: the real-time iteration on "
                        "a learned strain model (needs --strain-model); quasistatic: the "
                        "quasi-static baseline (inverse statics by IPOPT each step)")
    p.add_argument("--koopman", help="Koopman model (.npz from `rodocp fit`)")
    p.add_argument("--strain-model",
                   help="learned strain model (.npz from `rodocp fit --kind strain`)")
    target = p.add_mutually_exclusive_group()
    target.add_argument("--target-seed", type=int, default=0,
                        help="random static target: tensions U(0, u_max) from this seed")
    target.add_argument("--target-tensions", help="static target at these tensions (N)")
    target.add_argument("--target-curve",
                        help="a drawn curve from the base (.csv/.npy, columns x,z or x,y,z, or "
                             "letter:R / letter:S): the target is the closest reachable shape")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--horizon", type=int,
                   help="prediction horizon in steps (default 60 for koopman, 25 for nmpc)")
    p.add_argument("--blocks", default="auto",
                   help="move-blocking lengths (comma-separated, summing to the horizon), "
                        "'auto' or 'none' (auto: 5,5,10,20,20 for koopman, five 1s then 5s "
                        "for nmpc)")
    p.add_argument("--nmpc-nodes", type=int, default=None,
                   help="nmpc, rti, nmpc-ipopt: spatial steps per segment of the prediction "
                        "model (default 5; 10 for nmpc-ipopt)")
    p.add_argument("--nmpc-refresh", type=int, default=None,
                   help="nmpc, rti: re-plans per refresh of the model's sensitivities "
                        "(multi-level real-time iteration; default 3 for nmpc, 1 for rti: "
                        "exact sensitivities at every re-plan)")
    p.add_argument("--nmpc-dt", type=float, default=0.02,
                   help="nmpc: prediction and re-planning time step in s (a multiple of 0.01)")
    p.add_argument("--max-iter", type=int, default=10,
                   help="nmpc-ipopt: IPOPT iterations per solve")
    p.add_argument("--q", default="weighted", choices=("weighted", "identity"))
    p.add_argument("--r", type=float, help="weight of Δu (default 300 for koopman, 30 for "
                                            "nmpc, 1e-4 for quasistatic)")
    p.add_argument("--u-max", type=float, default=8.0, help="tension bound in N")
    p.add_argument("--du-max", type=float,
                   help="bound on |Δu| per step in N (default: none for koopman, 1 for nmpc)")
    offset = p.add_mutually_exclusive_group()
    offset.add_argument("--offset-free", type=float, metavar="GAIN", nargs="?", const=0.02,
                        help="offset-free Koopman MPC: input-disturbance observer gain in "
                             "(0, 1] (default when given without a value: 0.02)")
    offset.add_argument("--integral", type=float, metavar="GAIN", nargs="?", const=0.03,
                        help="offset-free Koopman MPC by integral action on the measured shape "
                             "error, gain in (0, 1] (default when given without a value: 0.03, "
                             "the control-quality study's, robust to sensor noise; chosen on "
                             "that study's own targets)")
    p.add_argument("--save", help="log the rollout to a Rerun .rrd file")
    p.add_argument("--plot", help="figure of the MSE over time and final shape (.png)")
    add_scenario_options(p)
    add_progress_option(p)
    p.set_defaults(func=cmd_control)


def _blocks(text: str):
    if text in ("auto", "none"):
        return None if text == "none" else "auto"
    try:
        return tuple(int(b) for b in text.split(","))
    except ValueError:
        raise UserError(f"--blocks: expected comma-separated integers, got {text!r}") from None


def _strain_rti(args: argparse.Namespace, plant, robot):
    """:class:`~rodocp.learned.controller.StrainRTI` on ``--strain-model``, checked against
    the plant."""
    from rodocp.learned import StrainModel, StrainRTI

    if not args.strain_model:
        raise UserError("--strain-model is required with --controller strain-rti")
    try:  # its layout first: loading builds (and may compile) its kinematics
        layout = StrainModel.read_layout(args.strain_model)
    except (ValueError, KeyError, OSError) as err:
        raise UserError(f"--strain-model: cannot read {args.strain_model}: {err}") from None
    if (layout["num_segments"], layout["num_inputs"]) != (robot.num_segments,
                                                          robot.num_tendons):
        raise UserError(f"--strain-model: {args.strain_model} models {layout['num_segments']} "
                        f"segments and {layout['num_inputs']} tendons, {robot.name} has "
                        f"{robot.num_segments} and {robot.num_tendons}")
    model = StrainModel.load(args.strain_model)
    try:
        model.check_robot(plant)
        return StrainRTI(model, dt=args.nmpc_dt,
                         horizon=25 if args.horizon is None else args.horizon,
                         blocks=_blocks(args.blocks), q=args.q,
                         r=30.0 if args.r is None else args.r, u_max=args.u_max,
                         du_max=1.0 if args.du_max is None else args.du_max)
    except ValueError as err:
        raise UserError(f"--strain-model: {err}") from None


def cmd_control(args: argparse.Namespace) -> int:
    from rodocp.compile import describe_build
    from rodocp.control import LinearMPC, random_target, run_closed_loop, target_from_shape
    from rodocp.control.closed_loop import FINAL_WINDOW, SETTLE_MM
    from rodocp.control.diagnosis import diagnose
    from rodocp.control.quasi_static import QuasiStaticController
    from rodocp.koopman import KoopmanModel
    from rodocp.rod.statics import solve_statics
    from rodocp.sim import Simulator

    # the nominal robot: what model-based controllers know
    robot = load_robot_from_args(args, controlled=True)
    world = scenario_from_args(args)
    plant = world.true_robot(robot)
    save = output_path(args.save, (".rrd",), "--save")
    plot = output_path(args.plot, (".png", ".pdf", ".svg"), "--plot")
    if args.steps < 1:
        raise UserError(f"--steps must be >= 1, got {args.steps}")
    # the target's arguments are checked before anything compiles
    curve_points = tensions = None
    if args.target_curve:
        from rodocp.control.curves import letter, load_curve

        try:
            curve_points = (letter(args.target_curve.split(":", 1)[1])
                            if args.target_curve.startswith("letter:")
                            else load_curve(args.target_curve))
        except ValueError as err:
            raise UserError(f"--target-curve: {err}") from None
    elif args.target_tensions:
        tensions = parse_tensions(args.target_tensions, robot)
        if np.any(tensions > args.u_max):
            # the controllers keep 0 <= u <= u_max: such a target is out of their reach
            raise UserError(f"--target-tensions: {np.round(tensions, 3).tolist()} N exceed "
                            f"--u-max {args.u_max:g} N (tendon "
                            f"{int(np.argmax(tensions > args.u_max))}); no controller can "
                            f"reach that shape within the bounds: lower them or raise --u-max")
    points_per_segment = 10
    if args.controller == "quasistatic":
        try:
            controller = QuasiStaticController(robot, r=1e-4 if args.r is None else args.r,
                                               u_max=args.u_max)
        except ValueError as err:
            raise UserError(str(err)) from None
        name = "quasi-static inverse statics"
    elif args.controller == "strain-rti":
        controller = _strain_rti(args, plant, robot)
        name = "RTI on the learned strain model"
    elif args.controller in NODES:
        from rodocp.control import NonlinearMPC, RealTimeNMPC

        blocks = _blocks(args.blocks)
        nodes = NODES[args.controller] if args.nmpc_nodes is None else args.nmpc_nodes
        refresh = (REFRESH.get(args.controller, 1) if args.nmpc_refresh is None
                   else args.nmpc_refresh)
        settings = dict(nodes_per_segment=nodes, dt=args.nmpc_dt,
                        horizon=25 if args.horizon is None else args.horizon, blocks=blocks,
                        q=args.q, r=30.0 if args.r is None else args.r, u_max=args.u_max,
                        du_max=1.0 if args.du_max is None else args.du_max)
        try:
            if args.controller == "nmpc-ipopt":
                controller = NonlinearMPC(robot, max_iter=args.max_iter, **settings)
            else:
                controller = RealTimeNMPC(robot, refresh=refresh, **settings)
        except ValueError as err:
            raise UserError(str(err)) from None
        scheme = ("IPOPT, " if args.controller == "nmpc-ipopt" else "real-time iteration, "
                  + (f"refresh every {refresh}, " if refresh > 1 else ""))
        name = f"NMPC ({scheme}{nodes} nodes/segment, dt {args.nmpc_dt} s)"
    else:
        if not args.koopman:
            raise UserError("--koopman is required with --controller koopman")
        try:
            model = KoopmanModel.load(args.koopman)
        except (ValueError, KeyError, OSError) as err:
            raise UserError(f"--koopman: cannot read {args.koopman}: {err}") from None
        try:
            model.check_robot(plant)  # a data-driven model learns the robot as it is
        except ValueError as err:
            hint = (f" (with --scenario {world.name}: collect its data with the same "
                    f"--scenario and --scenario-seed)" if plant is not robot else "")
            raise UserError(f"--koopman: {err}{hint}") from None
        lif = model.lifting
        if lif.num_segments != robot.num_segments or model.num_inputs != robot.num_tendons:
            raise UserError(f"--koopman: {args.koopman} models {lif.num_segments} segments and "
                            f"{model.num_inputs} tendons, {robot.name} has "
                            f"{robot.num_segments} and {robot.num_tendons}")
        fitted_for = model.provenance.get("robot")
        if fitted_for and fitted_for != robot.name:
            print(f"note: {args.koopman} was fitted on data of {fitted_for!r}")
        try:
            controller = LinearMPC(model, horizon=60 if args.horizon is None else args.horizon,
                                   q=args.q,
                                   r=300.0 if args.r is None else args.r, u_max=args.u_max,
                                   du_max=args.du_max, blocks=_blocks(args.blocks),
                                   offset_free=args.offset_free, integral=args.integral)
        except ValueError as err:
            raise UserError(str(err)) from None
        points_per_segment = lif.points_per_segment
        name = ("offset-free Koopman MPC (observer)" if args.offset_free
                else "offset-free Koopman MPC (integral action)" if args.integral
                else "Koopman MPC")
    curve = None
    if curve_points is not None:
        from rodocp.control.curves import curve_target

        try:
            curve = curve_target(plant, curve_points, points_per_segment=points_per_segment,
                                 u_max=args.u_max)
        except ValueError as err:
            raise UserError(f"--target-curve: {err}") from None
        target = curve.target
        print(f"closest reachable shape to {args.target_curve}: RMS distance "
              f"{curve.residual_rms * 1e3:.1f} mm at tensions "
              f"{np.round(target.tensions, 2).tolist()} N")
    elif tensions is not None:
        target = target_from_shape(solve_statics(plant, tensions), points_per_segment)
    else:  # the targets are the true robot's own static shapes
        target = random_target(plant, args.target_seed, points_per_segment=points_per_segment,
                               u_max=args.u_max)
    sim = Simulator(plant, dt=0.01)
    print(f"plant {plant.name}: {describe_build(sim.compile_info)}")
    res = run_closed_loop(plant, controller, target, args.steps, rrd=save, progress=args.progress,
                          points_per_segment=points_per_segment, simulator=sim,
                          sensor=world.sensor(points_per_segment))
    s = res.summary()
    print(f"{robot.name}: target tensions {np.round(target.tensions, 2).tolist()} N; "
          f"MSE {s['initial_mse']:.3e} -> {s['final_mse']:.3e} m² (reduction "
          f"{s['reduction']:.3g}×, lowest {s['min_mse']:.3e}) in {res.tensions.shape[0]} steps; "
          f"{name} solve median {s['solve_ms_median']:.2f} ms, p99 {s['solve_ms_p99']:.2f} ms"
          + (f" (preparation {s['preparation_ms_median']:.2f} + feedback "
             f"{s['feedback_ms_median']:.2f} ms)" if "preparation_ms_median" in s else "")
          + "; "
          f"{s['failed_solves']} failed solves"
          + "".join(f", {s[key]} {what}" for key, what in (
              ("cut_short", "cut short by a cap"), ("model_resets", "model resets"),
              ("model_stalls", "stalled model steps")) if s[key])
          + f"; {s['real_time_factor']:.2f}× real time")
    settled = s["settle_steps"]
    print(f"final RMS distance to the target {s['final_rms_mm']:.2f} mm (mean of the last "
          f"{FINAL_WINDOW} steps); " + (f"within {SETTLE_MM:g} mm from step {settled}"
                                        if settled is not None else
                                        f"not settled within {SETTLE_MM:g} mm")
          + ("" if world.name == "ideal" else f"; scenario {world.name} "
             f"(seed {world.seed}): {world.describe()}"))
    if curve is not None:
        final = np.sqrt(np.mean(np.sum((res.points[-1] - curve.curve_points) ** 2, axis=1)))
        print(f"final RMS distance to the curve {final * 1e3:.1f} mm, to the reachable shape "
              f"{np.sqrt(s['final_mse']) * 1e3:.1f} mm")
    if plot:
        from rodocp.viz.figures import plot_closed_loop

        plot_closed_loop(res, plot, title=f"{robot.name}, {name}")
        print(f"figure: {plot}")
    if save:
        print(f"rerun: {save}  (open with: rerun {save})")
    cause = diagnose(controller, res)
    if cause:
        kept = f"; the run's log is kept in {save}" if save else ""
        print(f"control failed: {cause}{kept}", file=sys.stderr)
        return 1
    return 0
