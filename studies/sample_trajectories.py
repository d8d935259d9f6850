"""Study: sample closed-loop trajectories (the paper's Fig. s5results).

Three seeded targets each for the 3-, 4- and 5-segment robots, driven by the Koopman linear MPC
(projected Δu model; the controller of studies/shape_control.py): backbone snapshots vs the
dashed target and the MSE over time, plus one Rerun ``.rrd`` per run.

    python studies/sample_trajectories.py --data DATA [--rrd-dir DATA/rrd]

Needs the models cached by studies/shape_control.py (``<data>/models``). Writes
studies/results/sample_trajectories.json and .png; the ``.rrd`` files (several MB each) go to
``--rrd-dir`` (default ``<data>/rrd``), outside git.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import rodocp
from rodocp.control import random_target, run_closed_loop

sys.path.insert(0, str(Path(__file__).parent))
from common import (  # noqa: E402
    command,
    random_streams,
    results_folder,
    rollout_parser,
    rrd_folder,
    study_robot,
    tuning_results,
    write_results,
)

from rodocp.compare.controllers import MPC_SETTINGS  # noqa: E402
from rodocp.compare.paper import make_mpc  # noqa: E402

CONTROLLER = "projected, Q = 20 I"


def main(argv=None) -> int:
    parser = rollout_parser(__doc__)
    parser.add_argument("--segments", default="3,4,5")
    parser.add_argument("--seeds", default="0,1,2")
    args = parser.parse_args(argv)
    data = Path(args.data)
    rrd_dir = rrd_folder(args)
    segments = [int(s) for s in args.segments.split(",")]
    seeds = [int(s) for s in args.seeds.split(",")]
    runs = []
    for n in segments:
        robot = study_robot(n, args.dynamics)
        mpc = make_mpc(data, robot, CONTROLLER, tuning_results(args.dynamics))
        sim = rodocp.Simulator(robot, dt=0.01)
        for seed in seeds:
            rrd = rrd_dir / f"sample_{robot.name}_seed{seed}.rrd"
            target = random_target(robot, seed, random_streams=random_streams())
            res = run_closed_loop(robot, mpc, target, args.steps, simulator=sim, rrd=rrd)
            s = res.summary()
            print(f"{robot.name} seed {seed}: MSE {s['initial_mse']:.2e} -> {s['final_mse']:.2e}"
                  f" ({s['reduction']:.3g}×, lowest {s['min_mse']:.2e}); rrd {rrd}", flush=True)
            runs.append({"robot": robot.name, "seed": seed, "rrd": str(rrd), **s,
                         "mse": res.mse.tolist(),
                         "snapshots": {str(k): res.points[k].tolist()
                                       for k in snapshot_steps(args.steps)},
                         "target": res.target.points.tolist()})
    results = {"command": command(argv), "dynamics": args.dynamics,
               "controller": CONTROLLER, "mpc_settings": MPC_SETTINGS,
               "model": mpc.model.describe(), "runs": runs}
    write_results(results_folder(args), "sample_trajectories", results, plot, indent=None)
    return 0


def snapshot_steps(steps: int) -> list[int]:
    return sorted({0, steps // 4, steps // 2, 3 * steps // 4, steps})


def plot(results: dict, path: Path) -> None:
    """Grid: one column per run, backbone snapshots (x–z) on top, MSE below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = results["runs"]
    fig, axes = plt.subplots(2, len(runs), figsize=(2.6 * len(runs), 6),
                             gridspec_kw={"height_ratios": [2, 1]}, squeeze=False)
    for j, r in enumerate(runs):
        ax = axes[0, j]
        steps = sorted(int(k) for k in r["snapshots"])
        colors = plt.cm.Blues(np.linspace(0.35, 1.0, len(steps)))
        for k, c in zip(steps, colors, strict=True):
            p = np.vstack([np.zeros((1, 3)), np.array(r["snapshots"][str(k)])])
            ax.plot(p[:, 0], p[:, 2], color=c, lw=1.2)
        t = np.vstack([np.zeros((1, 3)), np.array(r["target"])])
        ax.plot(t[:, 0], t[:, 2], "k--", lw=1.2)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{r['robot'].split('_')[1]}, seed {r['seed']}", fontsize=9)
        ax.tick_params(labelsize=7)
        ax = axes[1, j]
        mse = np.array(r["mse"])
        ax.semilogy(mse)
        ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_title(f"MSE {mse[0]:.2g} → {mse[-1]:.2g} m²", fontsize=8)
        ax.axvspan(mse.size // 2, mse.size - 1, color="tab:pink", alpha=0.15)
        for k in steps:
            ax.axvline(k, color="tab:pink", ls="--", lw=0.6)
        ax.tick_params(labelsize=7)
        ax.set_xlabel("step", fontsize=8)
    axes[0, 0].set_ylabel("z [m] (x–z view)")
    axes[1, 0].set_ylabel("MSE [m²]")
    fig.suptitle(f"Koopman MPC ({results['controller']}): snapshots (blue, light→dark) vs "
                 "target (dashed)")
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
