"""``rodocp fit``: a Koopman model (or a learned strain model) from a trajectory dataset."""

from __future__ import annotations

import argparse
import sys
import warnings

from rodocp.cli.common import UserError, add_command, add_dynamics_option, add_progress_option
from rodocp.koopman.quality import SELECTION_HORIZON, KoopmanFitWarning


def add_parser(sub) -> None:
    """Register the ``fit`` sub-command."""
    p = add_command(sub, "fit", "fit a Koopman model to a trajectory dataset", [
        "rodocp fit data/3seg.zarr --out koopman_3seg.npz",
        "rodocp fit data/1seg.zarr --kind strain --out strain_1seg.npz",
        "rodocp fit data/2seg.zarr --kind strain-mechanical --out mechanical_2seg.npz",
        "rodocp fit data/3seg.zarr --projection off --input u --alpha 0 --out plain.npz",
        "rodocp fit data/3seg.zarr --model tendon_3seg --alpha 1e-6 --out lasso.npz"])
    p.add_argument("data", help="dataset (.zarr) written by `rodocp collect`")
    p.add_argument("--kind", choices=("koopman", "strain", "strain-mechanical"),
                   default="koopman",
                   help="koopman (default); strain: the learned linear strain model of "
                        "`rodocp control --controller strain-rti` (STRAIN_MODEL_SETTINGS); "
                        "strain-mechanical: the mechanical strain model of --controller "
                        "strain-mechanical (MECHANICAL_MODEL_SETTINGS, the gravity of the "
                        "data set's robot). For both only --model, --dynamics and --out apply")
    p.add_argument("--input", choices=("u", "delta"), default="delta")
    p.add_argument("--projection", choices=("on", "off"), default="on")
    p.add_argument("--delays", type=int, default=2)
    p.add_argument("--alpha", type=float, help="LASSO weight (0: least squares; default: "
                                               "chosen on held-out trajectories)")
    p.add_argument("--ridge", type=float, default=0.0)
    p.add_argument("--horizon", type=int, default=SELECTION_HORIZON,
                   help="steps of the open-loop validation that judges the model and chooses "
                        f"alpha (default {SELECTION_HORIZON}, the Koopman MPC's horizon)")
    p.add_argument("--model", help="check the dataset belongs to this robot (name or .toml)")
    add_dynamics_option(p)
    p.add_argument("--out", required=True, help="output .npz (a .json sidecar is written too)")
    add_progress_option(p)
    p.set_defaults(func=cmd_fit)


def _fit_strain(data, args: argparse.Namespace) -> int:
    from rodocp.compare.settings import MECHANICAL_MODEL_SETTINGS, STRAIN_MODEL_SETTINGS
    from rodocp.learned import StrainModel
    from rodocp.learned.mechanics import MechanicalStrainModel
    from rodocp.robot import robot_from_dict

    if args.kind == "strain":
        model = StrainModel.fit(data, progress=args.progress, **STRAIN_MODEL_SETTINGS)
        quality = f"; spectral radius {model.spectral_radius():.4f}"
    else:  # gravity is physics, not learned: the robot's that made the data
        gravity = robot_from_dict(data.attrs["robot"], args.data).gravity
        model = MechanicalStrainModel.fit(data, gravity=gravity, progress=args.progress,
                                          **MECHANICAL_MODEL_SETTINGS)
        quality = ""  # its description gives the held-out errors
    model.save(args.out)
    print(f"fit {model.describe()} in {model.provenance['fit_seconds']:.1f} s{quality}; "
          f"wrote {args.out}")
    return 0


def cmd_fit(args: argparse.Namespace) -> int:
    from rodocp.dataset import DatasetError, TrajectoryDataset
    from rodocp.koopman import KoopmanModel, Lifting
    from rodocp.robot import load_robot

    if not args.out.endswith(".npz"):
        raise UserError(f"--out: expected a file ending in .npz, got {args.out!r}")
    try:
        robot = load_robot(args.model, dynamics=args.dynamics) if args.model else None
        data = TrajectoryDataset(args.data, robot)
        if args.kind != "koopman":
            return _fit_strain(data, args)
        lifting = Lifting(num_segments=len(data.attrs["robot"]["segments"]),
                          points_per_segment=data.settings["points_per_segment"],
                          projection=args.projection == "on", delays=args.delays,
                          input=args.input)
        with warnings.catch_warnings():  # printed below, with the summary
            warnings.simplefilter("ignore", KoopmanFitWarning)
            model = KoopmanModel.fit(data, lifting, alpha=args.alpha, ridge=args.ridge,
                                     progress=args.progress, horizon=args.horizon)
    except (DatasetError, ValueError) as err:
        raise UserError(str(err)) from None
    model.save(args.out)
    p = model.provenance
    val = p.get("validation_mse")
    chosen = " (chosen by multi-step validation)" if "candidates" in p else ""
    print(f"fit {p['robot']} ({p['dynamics']} dynamics, {p['trajectories']} trajectories, "
          f"{p['snapshots']} snapshots, "
          f"lifted dimension {lifting.lifted_dim}) in {p['fit_seconds']:.1f} s: "
          f"alpha = {p['alpha']:.3g}{chosen}, one-step MSE train {p['train_mse']:.3e}"
          + (f", validation {val:.3e}" if val is not None else "")
          + f"; spectral radius {model.spectral_radius():.4f}; wrote {args.out}")
    multi = p.get("multistep_validation")
    if multi:
        print(f"held-out trajectories, {multi['horizon']} steps ahead (open loop): RMS error "
              f"{1e3 * multi['rmse_m']:.3g} mm (holding the last shape: "
              f"{1e3 * multi['persistence_rmse_m']:.3g} mm)")
    for text in p["warnings"]:
        print(f"warning: {text}", file=sys.stderr)
    return 0
