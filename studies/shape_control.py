"""Study: Koopman linear-MPC shape control of the 1–5 segment robots (the paper's Fig.
convergence and its results table).

For every robot and each of the paper's three controllers — not projected with weighted Q,
projected with Q = 20 I, projected with weighted Q (all Δu models with 2 delays, least squares)
— drive the simulated robot from rest to seeded random static targets (tensions U(0, 8) N,
seeds 0 … targets−1) for 200 steps and record the world-frame shape MSE over time.

Beyond the paper, ``--controllers`` also takes: the two projected controllers with R and the
horizon tuned per robot (``… , tuned R``, settings read from studies/results/mpc_tuning.json,
made by studies/mpc_tuning.py on disjoint tuning targets), the offset-free and oracle-pregain
variants (studies/offset_free.py), and the open-loop baseline that applies the target's own
tensions from the first step (``open loop: target tensions``):

    python studies/shape_control.py --data DATA --targets 200 --controllers \
        "projected, Q = 20 I, tuned R;projected, weighted Q, tuned R;open loop: target tensions"

Every run is appended to a JSON-lines log as soon as it finishes (re-running resumes), runs are
interleaved over robots so a partial run still covers all of them, and the summary JSON and
figure are rebuilt from the log:

    python studies/shape_control.py --data DATA --targets 200 --workers 2
    python studies/shape_control.py --data DATA --plot-only

Writes studies/results/shape_control.json and .png from every run in the log (robots may have
different numbers of targets; the table gives the count). Datasets: ``<data>/<N>seg.zarr`` from
``rodocp collect tendon_<N>seg --trajectories 480 --steps 250 --seed 0 --out DATA/<N>seg.zarr``;
fitted models are
cached in ``<data>/models``.
"""

from __future__ import annotations

import argparse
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
    tuning_results,
    write_results,
)

from rodocp.compare import summary  # noqa: E402
from rodocp.compare.controllers import MPC_SETTINGS  # noqa: E402
from rodocp.compare.paper import (  # noqa: E402
    FEEDFORWARD,
    KOOPMAN_CONTROLLERS,
    NAMES,
    PAPER_CONTROLLERS,
    closed_loop,
    controller_fit,
    ensure_model,
    model_path,
    mpc_settings,
)
from rodocp.compare.summary import counter_totals  # noqa: E402


def run_koopman_target(item: tuple) -> dict:
    """One closed loop of the study, as a JSON-able record (worker process)."""
    # settings: resolved by main()
    data, segments, controller, seed, steps, settings, dynamics = item
    res = closed_loop(data, study_robot(segments, dynamics), controller, seed, steps,
                      tuning=tuning_results(dynamics), settings=settings,
                      random_streams=random_streams())
    out = {"segments": segments, "controller": controller, "seed": seed, **res.summary(),
           "mse": res.mse.tolist(), "solve_seconds": res.solve_seconds.tolist(),
           "sim_ms_median": 1e3 * float(np.median(res.sim_seconds))}
    if settings:
        out["settings"] = settings
    return out


def protocol_parser(doc: str) -> argparse.ArgumentParser:
    """Options of the shape_control protocol (shared with offset_free, whose runs share the
    log)."""
    parser = study_parser(doc, "folder with <N>seg.zarr datasets")
    parser.add_argument("--segments", default="1,2,3,4,5")
    parser.add_argument("--targets", type=int, default=200)
    add_logged_options(parser, also_from=True)
    return parser


def model_descriptions(data: Path, segments: list[int], dynamics: str) -> dict:
    """How each cached model of the study was made, from its own provenance."""
    from rodocp.koopman import KoopmanModel

    out = {}
    for n in segments:
        for projection in (False, True):
            for fit in ("least squares", "LASSO"):
                path = model_path(data, study_robot(n, dynamics), projection, fit=fit)
                if path.is_file():
                    out[path.stem] = KoopmanModel.load(path).describe()
    return out


def summarize(runs: list[dict]) -> dict:
    """The results table and the mean/±0.25 std curves from the per-run records."""
    table = {}
    for segments in sorted({r["segments"] for r in runs}):
        for controller in NAMES:
            rs = sorted((r for r in runs if r["segments"] == segments
                         and r["controller"] == controller), key=lambda r: r["seed"])
            if not rs:
                continue
            length = max(len(r["mse"]) for r in rs)
            # a run stopped by a simulation error ends early: NaN after its last good step
            mse = np.array([r["mse"] + [np.nan] * (length - len(r["mse"])) for r in rs])
            # a failed run (stopped by an error or diagnosed) counts as the worst outcome
            bad = summary.failed(rs)
            red = [r["reduction"] for r in rs]
            solve = np.concatenate([r["solve_seconds"] for r in rs]) * 1e3
            final = [r["mse"][-1] for r in rs]
            minimum = np.nanmin(mse, axis=1)
            ok = ~bad
            table.setdefault(f"tendon_{segments}seg", {})[controller] = {
                "runs": len(rs),
                "completed_runs": int(ok.sum()),
                "failed_runs": int(bad.sum()),
                "median_initial_mse": float(np.median(mse[:, 0])),
                "median_final_mse": summary.ranked(final, bad),
                "median_min_mse": summary.ranked(minimum, bad),
                "median_reduction": summary.ranked(red, bad, higher_is_worse=False),
                "fraction_reduced_100x": float(np.mean([not b and x >= 100
                                                         for x, b in zip(red, bad, strict=True)])),
                "median_final_over_min": summary.ranked(
                    np.array(final) / np.maximum(minimum, 1e-300), bad),
                "solve_ms_median": float(np.median(solve)),
                "solve_ms_p99": float(np.percentile(solve, 99)),
                "failed_solves": int(sum(r["failed_solves"] for r in rs)),
                **counter_totals(rs),
                "simulation_errors": int(sum(1 for r in rs if r["error"])),
                "median_real_time_factor": float(np.median([r["real_time_factor"] for r in rs])),
                # per target (null: stopped by an error), so a re-run can check them
                "seeds": [r["seed"] for r in rs],
                "final_mse": [None if r["error"] else r["mse"][-1] for r in rs],
                "mse_mean": np.nanmean(mse, axis=0).tolist(),
                "mse_std": np.nanstd(mse, axis=0).tolist(),
            }
    return table


def plot(results: dict, path: Path) -> None:
    """Mean and ±0.25 std of the MSE over time (semilog), one panel per controller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = results["table"]
    names = [c for c in NAMES if any(c in rows for rows in table.values())]
    cols = min(4, len(names))
    rows_ = -(-len(names) // cols)
    fig, axes = plt.subplots(rows_, cols, figsize=(5 * cols, 4.2 * rows_), sharey=True,
                             squeeze=False, layout="constrained")
    for ax in axes.flat[len(names):]:
        ax.set_visible(False)
    for ax, controller in zip(axes.flat, names, strict=False):
        for robot, rows in table.items():
            if controller not in rows:
                continue
            row = rows[controller]
            mean, std = np.array(row["mse_mean"]), np.array(row["mse_std"])
            k = np.arange(mean.size)
            line, = ax.semilogy(k, mean, label=f"{robot.split('_')[1]} ({row['runs']} runs)")
            # the MSE is heavy-tailed: where mean − std/4 < 0 the band is cut at mean/100
            ax.fill_between(k, np.maximum(mean - 0.25 * std, 1e-2 * mean), mean + 0.25 * std,
                            color=line.get_color(), alpha=0.2)
        ax.set_title(controller)
        ax.set_xlabel("time step")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel("world-frame shape MSE [m²]")
    # the open loop of a quasi-static rod lands on its target to round-off (~1e-24 m²): the
    # shared axis stops two decades below the controllers' lowest mean, so they stay legible
    lowest = [min(r["mse_mean"]) for rows in table.values() for c, r in rows.items()
              if c != FEEDFORWARD and min(r["mse_mean"]) > 0]
    if lowest and FEEDFORWARD in names:
        floor = 1e-2 * min(lowest)
        axes.flat[0].set_ylim(bottom=floor)
        ax = axes.flat[names.index(FEEDFORWARD)]
        if any(min(rows[FEEDFORWARD]["mse_mean"]) < floor for rows in table.values()
               if FEEDFORWARD in rows):
            ax.text(0.5, 0.02, "below the axis: lands on the target to round-off",
                    transform=ax.transAxes, ha="center", fontsize=8)
    fig.suptitle("Koopman MPC shape control: mean and ±0.25 std over seeded targets")
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)


def main(argv=None) -> int:
    parser = protocol_parser(__doc__)
    parser.add_argument("--controllers", default="paper",
                        help="'paper' (the paper's three), 'all', or names separated by ';'")
    parser.add_argument("--tuning",
                        help="mpc_tuning JSON with the 'tuned R' controllers' settings "
                             "(default: mpc_tuning.json of the --dynamics' results)")
    args = parser.parse_args(argv)
    data, folder = Path(args.data), results_folder(args)
    folder.mkdir(parents=True, exist_ok=True)
    tuning = Path(args.tuning) if args.tuning else tuning_results(args.dynamics)
    log = data / "shape_control_runs.jsonl"
    segments = [int(s) for s in args.segments.split(",")]
    controllers = {"paper": PAPER_CONTROLLERS, "all": NAMES}.get(
        args.controllers, args.controllers.split(";"))
    unknown = [c for c in controllers if c not in NAMES]
    if unknown:
        parser.error(f"unknown controllers {unknown}; known: {NAMES}")
    done = read_run_log(log)
    if not args.plot_only:
        fits = {controller_fit(c)[1] for c in controllers if c != FEEDFORWARD}
        for n in segments:
            for projection in (False, True):
                for fit in fits:
                    ensure_model(data, study_robot(n, args.dynamics), projection, fit=fit)
        settings = {(n, c): mpc_settings(study_robot(n, args.dynamics), c, tuning)[2]
                    for n in segments
                    for c in controllers
                    if c in KOOPMAN_CONTROLLERS and "tuned_from" in KOOPMAN_CONTROLLERS[c][2]}
        items = [(str(data), n, c, s, args.steps, settings.get((n, c)), args.dynamics)
                 for s in range(args.targets) for n in segments for c in controllers
                 if (n, c, s) not in done]
        print(f"{len(done)} runs done, {len(items)} to go", flush=True)
        run_logged(run_koopman_target, items, log, done, args.workers, every=10,
                   scheduler=args.scheduler,
                   describe=lambda r: (f"last: {r['segments']} seg, {r['controller']}, seed "
                                       f"{r['seed']}: reduction {r['reduction']:.3g}"))
    runs = list(done.values())  # every run in the log: robots may have different target counts
    # the runs in the log come from all of these
    commands = recorded_commands(folder / "shape_control.json", argv, args)
    tuned: dict = {}  # the settings the "tuned R" runs recorded
    for r in runs:
        if "settings" in r:
            tuned.setdefault(f"tendon_{r['segments']}seg", {})[r["controller"]] = r["settings"]
    results = {"commands": commands, "log": str(log), "dynamics": args.dynamics,
               "mpc_settings": MPC_SETTINGS, "tuned_settings": tuned,
               "models": model_descriptions(data, sorted({r["segments"] for r in runs}),
                                             args.dynamics),
               "steps": args.steps, "table": summarize(runs)}
    write_results(folder, "shape_control", results, plot)
    for robot, rows in results["table"].items():
        for c, row in rows.items():
            print(f"{robot:12s} {c:28s} runs {row['runs']:3d}  initial "
                  f"{row['median_initial_mse']:.2e}  final {row['median_final_mse']:.2e}  min "
                  f"{row['median_min_mse']:.2e}  "
                  f"reduction {row['median_reduction']:8.3g}  ≥100×: "
                  f"{row['fraction_reduced_100x']:.2f}  solve {row['solve_ms_median']:.2f}/"
                  f"{row['solve_ms_p99']:.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
