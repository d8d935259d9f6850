"""Study: where the mechanical strain model's equation holds, on noise-free data (issue #47).

The mechanical strain model (:class:`rodocp.learned.mechanics.MechanicalStrainModel`) fits
its step equation by least squares. Its residual, as a share of the inertial term it
explains, says whether the model class holds the rod's dynamics at all: with noise-free
points no sensor noise can hide behind it. Per robot, on ramp-and-hold data of the nominal
robot without sensor noise:

* the model fitted on the whole trajectories: the residual's share over all steps, over the
  first ``--early-steps`` and over the rest, and its held-out open-loop errors;
* the same model class fitted on the first ``--early-steps`` of every trajectory only (its
  held-out errors are on the held-out trajectories' first steps, the gentle part);
* the measured points' accelerations (second differences of the points), whose spikes are
  the rod's whip events, against the residual per frame.

    python studies/mechanical_equation.py --data DATA --segments 1,2,3

Writes ``mechanical_equation.json`` and ``.png`` into the dynamics' results folder.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import results_folder, study_parser, study_robot  # noqa: E402


def share(residual, inertial) -> float:
    """RMS of the residual over RMS of the inertial term."""
    import numpy as np

    return float(np.sqrt(np.mean(residual ** 2)) / np.sqrt(np.mean(inertial ** 2)))


def point_accelerations(points, dt: float):
    """|second difference| / dt² of every measured point at every inner frame, (N, T−1, P)."""
    import numpy as np

    return np.linalg.norm(np.diff(points, 2, axis=1), axis=-1) / dt ** 2


def cell(robot, data, early: int, held_out: int) -> dict:
    """The numbers of one robot (module docstring)."""
    import numpy as np

    from rodocp.learned.mechanics import MechanicalStrainModel

    P, U = data.array("points"), data.array("tensions")
    train = slice(0, len(P) - held_out)
    common = {"dt": float(data.settings["dt"]), "num_segments": robot.num_segments,
              "points_per_segment": int(data.settings["points_per_segment"]),
              "gravity": robot.gravity, "validation_trajectories": held_out}
    t0 = time.perf_counter()
    whole = MechanicalStrainModel.fit_arrays(P, U, **common)
    residual, inertial = whole.equation_residuals(P[train], U[train])
    frame = np.sqrt(np.mean(residual ** 2, axis=2))  # (N, T−1): step k → k+1, k ≥ 1
    accel = point_accelerations(P[train], common["dt"]).max(axis=2)  # the same frames k
    # the first steps only: the fit of the same class on truncated trajectories
    first = MechanicalStrainModel.fit_arrays(P[:, :early + 1], U[:, :early + 1], **common)
    r1, i1 = first.equation_residuals(P[train, :early + 1], U[train, :early + 1])
    out = {
        "robot": robot.name, "segments": robot.num_segments,
        "whole": {"equation_share": share(residual, inertial),
                  "equation_share_early": share(residual[:, :early - 1],
                                                inertial[:, :early - 1]),
                  "equation_share_late": share(residual[:, early - 1:],
                                               inertial[:, early - 1:]),
                  "held_out": whole.provenance["validation"],
                  "fit_share": whole.provenance["equation_rms"]
                  / whole.provenance["equation_target_rms"]},
        "first_steps": {"steps": early, "equation_share": share(r1, i1),
                        "held_out": first.provenance["validation"],
                        "stiffness_diagonal": np.diag(first.K).tolist()},
        "stiffness_diagonal": np.diag(whole.K).tolist(),
        "point_acceleration_m_s2": {q: float(np.percentile(accel, p)) for q, p in
                                    (("median", 50), ("p90", 90), ("max", 100))},
        "residual_acceleration_correlation": float(np.corrcoef(frame.ravel(),
                                                               accel.ravel())[0, 1]),
        "frame_share_median": (np.median(frame, axis=0)
                               / np.sqrt(np.mean(inertial ** 2))).tolist(),
        "acceleration_median_m_s2": np.median(accel, axis=0).tolist(),
        "seconds": round(time.perf_counter() - t0, 1)}
    w = out["whole"]
    print(f"{robot.name}: equation residual {w['equation_share']:.2f} of its terms "
          f"({w['equation_share_early']:.2f} in the first {early} steps, "
          f"{w['equation_share_late']:.2f} after); fitted on the first {early} steps "
          f"{out['first_steps']['equation_share']:.2f}; held out {w['held_out']}", flush=True)
    return out


def plot(results: dict, path: Path) -> None:
    """The residual's share per frame (median over trajectories) and the points' largest
    acceleration, against time, per robot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    cells = results["cells"]
    fig, axes = plt.subplots(2, len(cells), figsize=(4.2 * len(cells), 5.5), squeeze=False,
                             sharex=True)
    dt = results["data"]["dt"]
    for j, c in enumerate(cells):
        t = dt * (1 + np.arange(len(c["frame_share_median"])))
        axes[0, j].semilogy(t, c["frame_share_median"], lw=1)
        axes[0, j].axvline(dt * results["early_steps"], color="k", lw=0.8, ls="--")
        axes[0, j].set_title(f"{c['robot']}: residual {c['whole']['equation_share']:.2f} "
                             "of the terms", fontsize=9)
        axes[1, j].plot(t, c["acceleration_median_m_s2"], lw=1, color="C1")
        axes[1, j].set_xlabel("time, s")
        for ax in axes[:, j]:
            ax.grid(alpha=0.3, which="both")
    axes[0, 0].set_ylabel("residual / RMS inertial term\n(median over trajectories)")
    axes[1, 0].set_ylabel("largest point acceleration, m/s²\n(median over trajectories)")
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def main(argv=None) -> int:
    from common import command, write_results

    from rodocp.collect import CollectionSettings, collect
    from rodocp.dataset import TrajectoryDataset

    parser = study_parser(__doc__)
    parser.add_argument("--segments", default="1,2,3")
    parser.add_argument("--trajectories", type=int, default=40)
    parser.add_argument("--held-out", type=int, default=4)
    parser.add_argument("--trajectory-steps", type=int, default=250,
                        help="steps of every collected trajectory")
    parser.add_argument("--early-steps", type=int, default=60,
                        help="the first steps of every trajectory, fitted on their own")
    args = parser.parse_args(argv)
    if not 2 < args.early_steps < args.trajectory_steps:
        parser.error(f"--early-steps must be in 3..{args.trajectory_steps - 1}, "
                     f"got {args.early_steps}")
    if not 0 < args.held_out < args.trajectories:
        parser.error(f"--held-out must be in 1..{args.trajectories - 1}, got {args.held_out}")
    settings = CollectionSettings(trajectories=args.trajectories, steps=args.trajectory_steps,
                                  seed=1, noise_mm=0.0)
    cells = []
    for n in (int(s) for s in args.segments.split(",")):
        robot = study_robot(n, args.dynamics)
        path = Path(args.data) / f"mechanical_equation_{robot.name}_{robot.dynamics}_" \
                                 f"{args.trajectories}x{args.trajectory_steps}.zarr"
        collect(robot, path, settings, progress=False, resume=path.exists())
        cells.append(cell(robot, TrajectoryDataset(path), args.early_steps, args.held_out))
    results = {"command": command(argv), "dynamics": args.dynamics, "noise_mm": 0.0,
               "early_steps": args.early_steps,
               "data": {"trajectories": args.trajectories, "held_out": args.held_out,
                        "steps": args.trajectory_steps, "seed": 1, "dt": settings.dt},
               "cells": cells}
    write_results(results_folder(args), "mechanical_equation", results, plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
