"""``rodocp calibrate``: fit a robot's physical parameters to a data set of it."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rodocp.cli.common import (
    UserError,
    add_command,
    add_robot_arguments,
    load_robot_from_args,
    output_path,
)


def add_parser(sub) -> None:
    """Register the ``calibrate`` sub-command."""
    from rodocp.calibrate import JACOBIANS, PARAMETERS, CalibrationSettings

    d = CalibrationSettings()
    p = add_command(sub, "calibrate", "fit the robot's physical parameters (Young's modulus, "
                    "damping, lengths, tendon offsets) to a data set of it, and write the "
                    "calibrated robot's TOML", [
                        "rodocp calibrate tendon_1seg data/true0.zarr --out calibrated.toml",
                        "rodocp calibrate my_robot.toml data.zarr --out fitted.toml "
                        "--parameters youngs_modulus,offset --trajectories 40"])
    add_robot_arguments(p)
    p.add_argument("data", help="a data set (.zarr) of the robot, e.g. from rodocp collect")
    p.add_argument("--out", required=True, help="the calibrated robot's TOML file")
    p.add_argument("--parameters", default=",".join(d.parameters),
                   help=f"comma-separated, of: {', '.join(PARAMETERS)} (default: all but "
                        f"tip_force)")
    p.add_argument("--trajectories", type=int, default=d.trajectories,
                   help=f"training trajectories, the data set's first (default "
                        f"{d.trajectories})")
    p.add_argument("--held-out", type=int, default=d.held_out,
                   help=f"held-out trajectories, the data set's last (default {d.held_out})")
    p.add_argument("--steps", type=int, default=d.steps,
                   help=f"steps of each trajectory fitted, from rest (default {d.steps})")
    p.add_argument("--max-evaluations", type=int, default=d.max_evaluations,
                   help=f"cap on the residual's evaluations (default {d.max_evaluations})")
    p.add_argument("--jacobian", choices=JACOBIANS, default=d.jacobian,
                   help="the least squares' Jacobian: the exact sensitivities from the "
                        "compiled code, or forward differences (one simulation per parameter) "
                        f"(default {d.jacobian})")
    p.add_argument("--workers", type=int, default=1,
                   help="processes that simulate the training windows in parallel (default 1)")
    p.add_argument("--checkpoint",
                   help="a .json file that keeps the best parameters so far; if it exists, "
                        "the calibration resumes from it")
    p.add_argument("--report", help="also write the calibration's numbers to this .json file")
    p.set_defaults(func=cmd_calibrate)


def cmd_calibrate(args: argparse.Namespace) -> int:
    from rodocp.calibrate import CalibrationSettings, calibrate
    from rodocp.dataset import DatasetError, TrajectoryDataset
    from rodocp.robot import robot_to_toml

    robot = load_robot_from_args(args, controlled=True)
    out = output_path(args.out, (".toml",), "--out")
    report = output_path(args.report, (".json",), "--report")
    checkpoint = output_path(args.checkpoint, (".json",), "--checkpoint")
    try:
        settings = CalibrationSettings(
            parameters=tuple(p.strip() for p in args.parameters.split(",") if p.strip()),
            trajectories=args.trajectories, held_out=args.held_out, steps=args.steps,
            max_evaluations=args.max_evaluations, jacobian=args.jacobian)
    except ValueError as err:
        raise UserError(str(err)) from None
    if not Path(args.data).exists():
        raise UserError(f"data set {args.data} not found")
    try:
        data = TrajectoryDataset(args.data)
        result = calibrate(robot, data, settings, progress=True, workers=args.workers,
                           checkpoint=checkpoint)
    except (DatasetError, ValueError) as err:
        raise UserError(str(err)) from None
    print(f"{robot.name}: {result.status} after {result.evaluations} evaluations and "
          f"{result.jacobian_evaluations} Jacobians, {result.seconds:.0f} s")
    for name, a, b, s in zip(result.names, result.nominal, result.values, result.std,
                             strict=True):
        mark = "  (not identifiable)" if name in result.unidentifiable else ""
        print(f"  {name:28s} {a:.6g} -> {b:.6g} ± {s:.2g}{mark}")
    print(f"RMS point error, training windows: {result.train_rms_mm[0]:.3g} mm (nominal) -> "
          f"{result.train_rms_mm[1]:.3g} mm (calibrated)")
    if result.held_out_rms_mm is not None:
        print(f"RMS point error, held-out trajectories: {result.held_out_rms_mm[0]:.3g} mm -> "
              f"{result.held_out_rms_mm[1]:.3g} mm")
    for name, why in result.unidentifiable.items():
        print(f"not identifiable: {name}: {why}")
    out.write_text(f"# calibrated by rodocp calibrate from {Path(args.data).name}\n"
                   + robot_to_toml(result.robot))
    print(f"calibrated robot: {out}")
    if report:
        report.write_text(json.dumps(result.record(), indent=1))
        print(f"report: {report}")
    return 0
