"""Study: tuning the Koopman MPC's input weight R and horizon per robot, on tuning targets.

The paper gives Q (20 I or its weighted preset) but not R or the horizon. shape_control's
settings (H = 60 in move blocks, R = 300 I) were chosen on the 1- and 2-segment robots. This
study runs the two projected paper controllers over a grid of R = r I and horizons on
*tuning* targets (seeds 1000, 1001, …, disjoint from the studies' seeds 0–199) and records the
median error reduction after 200 steps, so that every robot's setting is chosen by measurement:

    python studies/mpc_tuning.py --data DATA --targets 8 --workers 2

Runs are appended to ``<data>/mpc_tuning_runs.jsonl`` (re-running resumes); writes
studies/results/mpc_tuning.json (per robot, controller, horizon and r: the median reduction,
and the best setting) and .png. ``shape_control`` reads the best settings from that JSON for its
"tuned R" controllers.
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

from rodocp.compare.paper import closed_loop, ensure_model  # noqa: E402

CONTROLLERS = ("projected, Q = 20 I", "projected, weighted Q")
TUNING_SEED = 1000
"""Tuning targets are seeds TUNING_SEED, TUNING_SEED + 1, …"""


def label(controller: str, r: float, horizon: int) -> str:
    """The run log's controller name of one grid point."""
    return f"{controller}, r = {r:g}, H = {horizon}"


def _run(item: tuple) -> dict:
    """One closed loop at one grid point (worker process)."""
    data, segments, controller, r, horizon, seed, steps, dynamics = item
    res = closed_loop(data, study_robot(segments, dynamics), controller, seed, steps,
                      settings={"r": r, "horizon": horizon, "blocks": "auto"},
                      tuning_target=True, random_streams=random_streams())
    return {"segments": segments, "controller": label(controller, r, horizon),
            "base": controller, "r": r, "horizon": horizon, "seed": seed, **res.summary()}


def summarize(runs: list[dict]) -> dict:
    """Median reduction (and ≥ 100× fraction) per robot, controller, horizon and r; the best
    (horizon, r) of every robot and controller by median reduction."""
    table: dict = {}
    for segments, base, horizon, r in sorted({(x["segments"], x["base"], x["horizon"], x["r"])
                                               for x in runs}):
        rs = [x for x in runs if (x["segments"], x["base"], x["horizon"], x["r"])
              == (segments, base, horizon, r)]
        red = np.array([x["reduction"] for x in rs])
        table.setdefault(f"tendon_{segments}seg", {}).setdefault(base, []).append({
            "horizon": horizon, "r": r, "runs": len(rs),
            "median_reduction": float(np.median(red)),
            "fraction_reduced_100x": float(np.mean(red >= 100)),
            "median_final_over_min": float(np.median([x["final_mse"] / x["min_mse"]
                                                      for x in rs])),
            "failed_solves": int(sum(x["failed_solves"] for x in rs)),
        })
    best = {robot: {base: max(rows, key=lambda row: row["median_reduction"])
                    for base, rows in by_base.items()} for robot, by_base in table.items()}
    return {"grid": table, "best": best}


def plot(results: dict, path: Path) -> None:
    """Median reduction vs r, one panel per controller, one line per robot and horizon."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(CONTROLLERS), figsize=(6 * len(CONTROLLERS), 4.4),
                             squeeze=False, layout="constrained")
    styles = ["-", "--", ":", "-."]
    for ax, base in zip(axes[0], CONTROLLERS, strict=True):
        for i, (robot, by_base) in enumerate(results["grid"].items()):
            rows = by_base.get(base, [])
            for j, horizon in enumerate(sorted({row["horizon"] for row in rows})):
                pts = sorted((row["r"], row["median_reduction"]) for row in rows
                             if row["horizon"] == horizon)
                ax.loglog(*zip(*pts, strict=True), styles[j % len(styles)], color=f"C{i}",
                          marker="o", ms=3, label=f"{robot}, H = {horizon}")
            b = results["best"].get(robot, {}).get(base)
            if b:
                ax.plot(b["r"], b["median_reduction"], "*", color=f"C{i}", ms=12)
        ax.axhline(100, color="k", lw=0.8, ls="--")
        ax.set_title(f"{base} (★: chosen)")
        ax.set_xlabel("R = r I on Δu")
        ax.set_ylabel("median error reduction after 200 steps")
        ax.grid(alpha=0.3, which="both")
    axes[0, -1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.suptitle(f"Koopman MPC tuning on targets {results['seeds'][0]}–{results['seeds'][-1]}")
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)


def main(argv=None) -> int:
    parser = study_parser(__doc__)
    parser.add_argument("--segments", default="1,2,3,4,5")
    parser.add_argument("--r", default="1,2,3,5,10,20,30,100,300,1000",
                        help="comma-separated values of r (R = r I)")
    parser.add_argument("--horizons", default="60,100")
    parser.add_argument("--targets", type=int, default=8)
    add_logged_options(parser)
    args = parser.parse_args(argv)
    data, folder = Path(args.data), results_folder(args)
    segments = [int(s) for s in args.segments.split(",")]
    rs = [float(r) for r in args.r.split(",")]
    horizons = [int(h) for h in args.horizons.split(",")]
    if min(rs) <= 0 or min(horizons) < 1 or args.targets < 1:
        parser.error("r values must be > 0, horizons >= 1 and --targets >= 1")
    seeds = list(range(TUNING_SEED, TUNING_SEED + args.targets))
    log = data / "mpc_tuning_runs.jsonl"
    done = read_run_log(log)
    if not args.plot_only:
        for n in segments:
            ensure_model(data, study_robot(n, args.dynamics), True)
        items = [(str(data), n, c, r, h, s, args.steps, args.dynamics)
                 for s in seeds for n in segments
                 for c in CONTROLLERS for h in horizons for r in rs
                 if (n, label(c, r, h), s) not in done]
        print(f"{len(done)} runs done, {len(items)} to go", flush=True)
        run_logged(_run, items, log, done, args.workers, every=20, scheduler=args.scheduler,
                   describe=lambda x: (
            f"last: {x['segments']} seg, {x['controller']}, seed {x['seed']}: "
            f"reduction {x['reduction']:.3g}"))
    runs = [x for x in done.values() if x["seed"] >= TUNING_SEED]
    commands = recorded_commands(folder / "mpc_tuning.json", argv, args)
    results = {"commands": commands, "log": str(log), "dt": 0.01, "steps": args.steps,
               "seeds": sorted({x["seed"] for x in runs}), "dynamics": args.dynamics,
               "models": "Δu input, 2 delays, least squares, 10 points per segment, projected",
               "blocks": "rodocp.control.default_blocks(H): 5, 5, 10, 20, 20, …",
               **summarize(runs)}
    write_results(folder, "mpc_tuning", results, plot)
    for robot, by_base in results["best"].items():
        for base, row in by_base.items():
            print(f"{robot}  {base:22s} best r = {row['r']:g}, H = {row['horizon']}: median "
                  f"reduction {row['median_reduction']:.3g} ({row['runs']} targets)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
