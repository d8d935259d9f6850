"""Study: does more training data make the multi-segment Koopman MPC work?

The projected Δu models (2 delays, least squares) of the 2–5 segment robots do not reach the
paper's ≥ 100× error reduction (studies/shape_control.py). This study refits the model of one
robot on the first 480, 960, … trajectories of a larger data set (same collection settings,
seed 0, so its first 480 trajectories are the paper-size set) and runs the projected Q = 20 I
controller of shape_control on the same seeded targets with each model:

    rodocp collect tendon_2seg --trajectories 1920 --steps 250 --seed 0 --workers 2 \\
        --out DATA/exp/2seg_x4.zarr
    python studies/data_size.py --data DATA --dataset exp/2seg_x4.zarr --segments 2 \\
        --sizes 480,960,1920 --targets 20 --workers 2

Runs are appended to ``<data>/data_size_runs.jsonl`` (re-running resumes); models are cached
in ``<data>/models``; writes studies/results/data_size.json and .png.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import (  # noqa: E402
    add_logged_options,
    random_streams,
    read_run_log,
    recorded_commands,
    results_folder,
    run_logged,
    study_parser,
    study_robot,
    write_results,
)

from rodocp.compare.controllers import MPC_SETTINGS  # noqa: E402
from rodocp.compare.paper import closed_loop  # noqa: E402

CONTROLLER = "projected, Q = 20 I"


def label(size: int) -> str:
    """The run log's controller name of a training-set size."""
    return f"{CONTROLLER}, {size} trajectories"


def model_path(data: Path, segments: int, size: int) -> Path:
    return data / "models" / f"koopman_{segments}seg_on_{size}traj.npz"


def ensure_model(data: Path, dataset: Path, segments: int, size: int, dynamics: str):
    """Load (or fit on the first ``size`` trajectories and cache) the projected Δu model."""
    from rodocp.dataset import TrajectoryDataset
    from rodocp.koopman import KoopmanModel, Lifting

    path = model_path(data, segments, size)
    if path.is_file():
        model = KoopmanModel.load(path)
        model.check_robot(study_robot(segments, dynamics))
        return model
    ds = TrajectoryDataset(dataset, study_robot(segments, dynamics))
    lifting = Lifting(segments, ds.settings["points_per_segment"], True, 2, "delta")
    model = KoopmanModel.fit(ds, lifting, alpha=0.0, trajectories=size, progress=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(path)
    return model


def _run(item: tuple[str, int, int, int, int, str]) -> dict:
    """One closed loop with the model fitted on ``size`` trajectories (worker process)."""
    data, segments, size, seed, steps, dynamics = item
    res = closed_loop(data, study_robot(segments, dynamics), CONTROLLER, seed, steps,
                      model_file=model_path(Path(data), segments, size),
                      random_streams=random_streams())
    return {"segments": segments, "controller": label(size), "size": size, "seed": seed,
            **res.summary(), "mse": res.mse.tolist()}


def summarize(runs: list[dict], models: dict) -> dict:
    """Per robot and training-set size: reductions, final errors and the model's fit info."""
    table: dict = {}
    for segments, size in sorted({(r["segments"], r["size"]) for r in runs}):
        rs = sorted((r for r in runs if (r["segments"], r["size"]) == (segments, size)),
                    key=lambda r: r["seed"])
        red = np.array([r["reduction"] for r in rs])
        final = np.array([r["mse"][-1] for r in rs])
        mse = np.array([r["mse"] for r in rs if len(r["mse"]) == len(rs[0]["mse"])])
        table.setdefault(f"tendon_{segments}seg", {})[str(size)] = {
            "runs": len(rs), "seeds": [r["seed"] for r in rs],
            "median_reduction": float(np.median(red)),
            "fraction_reduced_100x": float(np.mean(red >= 100)),
            "median_final_mse": float(np.median(final)),
            "median_initial_mse": float(np.median([r["mse"][0] for r in rs])),
            "simulation_errors": int(sum(1 for r in rs if r["error"])),
            "mse_median": np.median(mse, axis=0).tolist(),
            "model": models.get((segments, size), {}),
        }
    return table


def plot(results: dict, path: Path) -> None:
    """Median MSE over time per training-set size, and median reduction vs size."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = results["table"]
    fig, axes = plt.subplots(1, len(table) + 1, figsize=(5.5 * (len(table) + 1), 4.2),
                             squeeze=False, layout="constrained")
    for ax, (robot, rows) in zip(axes[0], table.items(), strict=False):
        for size, row in rows.items():
            ax.semilogy(np.arange(len(row["mse_median"])) * results["dt"], row["mse_median"],
                        label=f"{size} trajectories ({row['runs']} targets)")
        ax.set_title(f"{robot}: median over targets")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("world-frame shape MSE [m²]")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    ax = axes[0, -1]
    for robot, rows in table.items():
        sizes = [int(s) for s in rows]
        ax.loglog(sizes, [rows[s]["median_reduction"] for s in rows], "o-", label=robot)
    ax.axhline(100, color="k", lw=0.8, ls="--", label="100× (the paper)")
    ax.set_xlabel("training trajectories (× 250 steps)")
    ax.set_ylabel("median error reduction after 200 steps")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.suptitle(f"Koopman MPC ({CONTROLLER}) vs amount of training data")
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)


def main(argv=None) -> int:
    parser = study_parser(__doc__)
    parser.add_argument("--dataset", required=True,
                        help="the larger data set, relative to --data (or absolute)")
    parser.add_argument("--segments", type=int, default=2)
    parser.add_argument("--sizes", default="480,960,1920")
    parser.add_argument("--targets", type=int, default=20)
    add_logged_options(parser)
    args = parser.parse_args(argv)
    from rodocp.koopman import KoopmanModel

    data, folder = Path(args.data), results_folder(args)
    dataset = data / args.dataset
    sizes = [int(s) for s in args.sizes.split(",")]
    log = data / "data_size_runs.jsonl"
    done = read_run_log(log)
    if not args.plot_only:
        for size in sizes:
            ensure_model(data, dataset, args.segments, size, args.dynamics)
        items = [(str(data), args.segments, size, s, args.steps, args.dynamics)
                 for s in range(args.targets)
                 for size in sizes if (args.segments, label(size), s) not in done]
        print(f"{len(done)} runs done, {len(items)} to go", flush=True)
        run_logged(_run, items, log, done, args.workers, every=5, scheduler=args.scheduler,
                   describe=lambda r: (
            f"last: {r['segments']} seg, {r['size']} trajectories, seed {r['seed']}: "
            f"reduction {r['reduction']:.3g}"))
    models = {}  # the fit of every model behind a run in the log
    for segments, size in {(r["segments"], r["size"]) for r in done.values()}:
        if model_path(data, segments, size).is_file():
            info = KoopmanModel.load(model_path(data, segments, size)).provenance
            models[segments, size] = {k: info[k] for k in (
                "trajectories", "validation_trajectories", "snapshots", "dataset") if k in info}
    commands = recorded_commands(folder / "data_size.json", argv, args)
    results = {"commands": commands, "log": str(log), "controller": CONTROLLER,
               "mpc_settings": MPC_SETTINGS, "dt": 0.01, "steps": args.steps,
               "dynamics": args.dynamics,
               "models": "Δu input, 2 delays, least squares, 10 points per segment, projected",
               "table": summarize(list(done.values()), models)}
    write_results(folder, "data_size", results, plot)
    for robot, rows in results["table"].items():
        for size, row in rows.items():
            print(f"{robot}  {size:>5s} trajectories  runs {row['runs']:3d}  reduction "
                  f"{row['median_reduction']:8.3g}  ≥100×: {row['fraction_reduced_100x']:.2f}  "
                  f"final {row['median_final_mse']:.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
