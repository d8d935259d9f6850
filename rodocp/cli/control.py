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

OVERRIDES = {"horizon": "horizon", "blocks": "blocks", "nmpc_dt": "dt",
             "nmpc_nodes": "nodes_per_segment", "nmpc_refresh": "refresh",
             "max_iter": "max_iter", "q": "q", "r": "r", "u_max": "u_max", "du_max": "du_max",
             "offset_free": "offset_free", "integral": "integral",
             "terminal_seconds": "terminal_seconds", "estimator": "estimator",
             "nmpc_iterations": "iterations"}
"""Options that change a setting of the chosen controller's entry
(:data:`rodocp.compare.controllers.CONTROLLERS`), by option and setting name."""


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
    from rodocp.compare.controllers import ALIASES

    p.add_argument("--controller", choices=tuple(ALIASES), default="koopman",
                   help="a controller of the comparison's table, with its settings (options "
                        "below change them): koopman, offset-free, observer: Koopman linear "
                        "MPC (need --koopman); nmpc: nonlinear MPC on a coarse copy of the rod "
                        "dynamics by the real-time iteration (one Gauss-Newton QP per re-plan, "
                        "sensitivities every 3 re-plans); rti: the same with exact "
                        "sensitivities at every re-plan; nmpc-ipopt: the same problem solved "
                        "by IPOPT; strain-rti, strain-mechanical: the real-time iteration "
                        "on a learned strain model (need --strain-model); nmpc-calibrated: "
                        "the nmpc on a calibrated robot (needs --calibrated); quasi-static: "
                        "inverse statics by IPOPT each step; open-loop, oracle: tensions held")
    p.add_argument("--koopman", help="Koopman model (.npz from `rodocp fit`)")
    p.add_argument("--strain-model",
                   help="learned strain model (.npz from `rodocp fit --kind strain`, or "
                        "`--kind strain-mechanical` for --controller strain-mechanical)")
    p.add_argument("--calibrated",
                   help="calibrated robot (.toml from `rodocp calibrate`) for --controller "
                        "nmpc-calibrated; the plant stays the scenario's true robot")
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
    p.add_argument("--blocks",
                   help="move-blocking lengths (comma-separated, summing to the horizon), "
                        "'auto' or 'none' (auto: 5,5,10,20,20 for koopman, five 1s then 5s "
                        "for nmpc)")
    p.add_argument("--nmpc-nodes", type=int, default=None,
                   help="nmpc, rti, nmpc-ipopt: spatial steps per segment of the prediction "
                        "model (default 5)")
    p.add_argument("--nmpc-refresh", type=int, default=None,
                   help="nmpc, rti: re-plans per refresh of the model's sensitivities "
                        "(multi-level real-time iteration; default 3 for nmpc, 1 for rti: "
                        "exact sensitivities at every re-plan)")
    p.add_argument("--nmpc-dt", type=float,
                   help="nmpc: prediction and re-planning time step in s (a multiple of 0.01)")
    p.add_argument("--terminal-seconds", type=float,
                   help="nmpc, rti, nmpc-ipopt: a terminal cost, the tracking cost of holding "
                        "the plan's last input this many seconds after the horizon, on the "
                        "model linearized at the target (default 0: none)")
    p.add_argument("--estimator", choices=("offset", "modal-kalman"),
                   help="nmpc, rti, nmpc-ipopt: the model's state estimate: offset (default: "
                        "the measured points' offset from the model's), modal-kalman (also "
                        "a Kalman filter on the model's slowest modes)")
    p.add_argument("--nmpc-iterations", type=int,
                   help="nmpc, rti: Gauss-Newton QPs per re-plan (default 1: the real-time "
                        "iteration)")
    p.add_argument("--max-iter", type=int,
                   help="nmpc-ipopt: IPOPT iterations per solve (default 10)")
    p.add_argument("--q", choices=("weighted", "identity"), help="default weighted")
    p.add_argument("--r", type=float, help="weight of Δu (default 300 for koopman, 30 for "
                                            "nmpc, 1e-4 for quasistatic)")
    p.add_argument("--u-max", type=float, help="tension bound in N (default 8)")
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


def _entry_settings(args: argparse.Namespace):
    """The chosen controller's entry and its settings with the options applied (checked by
    the settings' own ``__post_init__``)."""
    from dataclasses import fields, replace

    from rodocp.compare.controllers import entry

    e = entry(args.controller)
    known = {f.name for f in fields(e.settings)}
    changes = {}
    for option, setting in OVERRIDES.items():
        value = getattr(args, option, None)
        if value is None:
            continue
        if setting not in known:
            raise UserError(f"--{option.replace('_', '-')} does not apply to --controller "
                            f"{args.controller} (its settings: {', '.join(sorted(known))})")
        changes[setting] = _blocks(value) if setting == "blocks" else value
    try:
        return e, replace(e.settings, **changes)
    except ValueError as err:
        raise UserError(str(err)) from None


MODEL_OPTIONS = {"koopman": "--koopman", "strain": "--strain-model",
                 "strain-dagger": "--strain-model", "strain-mechanical": "--strain-model",
                 "calibrated": "--calibrated"}
"""The option that gives each kind of model (``ControllerEntry.model``)."""


def _load_calibrated(args: argparse.Namespace, robot):
    """The calibrated robot of --calibrated (a TOML of `rodocp calibrate`), checked to be a
    copy of ``robot``'s topology."""
    from rodocp.robot import load_robot

    try:
        model = load_robot(args.calibrated, dynamics=args.dynamics)
    except (ValueError, KeyError, OSError) as err:
        raise UserError(f"--calibrated: cannot read {args.calibrated}: {err}") from None
    if (model.num_segments, model.num_tendons) != (robot.num_segments, robot.num_tendons):
        raise UserError(f"--calibrated: {args.calibrated} has {model.num_segments} segments "
                        f"and {model.num_tendons} tendons, {robot.name} has "
                        f"{robot.num_segments} and {robot.num_tendons}")
    return model


def _load_model(args: argparse.Namespace, kind: str, plant, robot, world):
    """The data-driven controller's model, from --koopman, --strain-model or --calibrated,
    checked against the plant and the robot."""
    from rodocp.koopman import KoopmanModel
    from rodocp.learned import StrainModel, load_strain_model

    option = MODEL_OPTIONS[kind]
    path = getattr(args, option[2:].replace("-", "_"))
    if not path:
        raise UserError(f"{option} is required with --controller {args.controller}")
    if kind == "calibrated":
        return _load_calibrated(args, robot)
    try:  # a strain model's layout first: loading builds (and may compile) its kinematics
        if kind == "koopman":
            model = KoopmanModel.load(path)
            segments, inputs = model.lifting.num_segments, model.num_inputs
        else:
            layout = StrainModel.read_layout(path)
            segments, inputs = layout["num_segments"], layout["num_inputs"]
    except (ValueError, KeyError, OSError) as err:
        raise UserError(f"{option}: cannot read {path}: {err}") from None
    if kind != "koopman":
        wanted = "strain-mechanical" if kind == "strain-mechanical" else "strain"
        if layout["kind"] != wanted:
            raise UserError(f"{option}: {path} is a {layout['kind']} model; --controller "
                            f"{args.controller} needs a {wanted} model (`rodocp fit --kind "
                            f"{wanted}`)")
    if (segments, inputs) != (robot.num_segments, robot.num_tendons):
        raise UserError(f"{option}: {path} models {segments} segments and {inputs} tendons, "
                        f"{robot.name} has {robot.num_segments} and {robot.num_tendons}")
    if kind != "koopman":
        model = load_strain_model(path)
    try:
        model.check_robot(plant)  # a data-driven model learns the robot as it is
    except ValueError as err:
        hint = (f" (with --scenario {world.name}: collect its data with the same "
                f"--scenario and --scenario-seed)" if plant is not robot else "")
        raise UserError(f"{option}: {err}{hint}") from None
    fitted_for = model.provenance.get("robot")
    if fitted_for and fitted_for != robot.name:
        print(f"note: {path} was fitted on data of {fitted_for!r}")
    return model


def _controller(args: argparse.Namespace, robot, plant, world):
    """(controller, its name, points per segment) of the options; the open loop is built
    for its target later."""
    e, settings = _entry_settings(args)
    model = _load_model(args, e.model, plant, robot, world) if e.data_driven else None
    points_per_segment = model.lifting.points_per_segment if e.model == "koopman" else 10
    if e.needs_target:
        return (e, settings, model), e.short, points_per_segment
    try:
        controller = e.build(robot, plant, None, model, settings)
    except ValueError as err:
        raise UserError(str(err)) from None
    print(f"{e.short}: {settings.describe()}")
    return controller, e.short, points_per_segment


def cmd_control(args: argparse.Namespace) -> int:
    from rodocp.compile import describe_build
    from rodocp.control import random_target, run_closed_loop, target_from_shape
    from rodocp.control.closed_loop import FINAL_WINDOW, SETTLE_MM
    from rodocp.control.diagnosis import diagnose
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
    _entry_settings(args)  # the controller's settings are checked before anything compiles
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
        u_max = 8.0 if args.u_max is None else args.u_max
        if np.any(tensions > u_max):
            # the controllers keep 0 <= u <= u_max: such a target is out of their reach
            raise UserError(f"--target-tensions: {np.round(tensions, 3).tolist()} N exceed "
                            f"--u-max {u_max:g} N (tendon "
                            f"{int(np.argmax(tensions > u_max))}); no controller can "
                            f"reach that shape within the bounds: lower them or raise --u-max")
    controller, name, points_per_segment = _controller(args, robot, plant, world)
    curve = None
    if curve_points is not None:
        from rodocp.control.curves import curve_target

        try:
            curve = curve_target(plant, curve_points, points_per_segment=points_per_segment,
                                 u_max=8.0 if args.u_max is None else args.u_max)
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
                               u_max=8.0 if args.u_max is None else args.u_max)
    if isinstance(controller, tuple):  # built for its target (the open loop)
        e, settings, model = controller
        controller = e.build(robot, plant, target, model, settings)
        print(f"{e.short}: {settings.describe()}")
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
