"""Study (issue #8): can the Koopman MPC hold the lowest error it reaches?

The paper's limitation: its controller's error dips and then rises (Fig. convergence). On the
shape_control protocol (seeded targets, 200 steps, every robot) this compares the best of the
paper's three controllers on each robot (the lowest median final MSE; chosen from the runs,
not fixed) with the two steady-state fixes built in rodocp:

* offset-free: ``LinearMPC(offset_free=0.02)``, an input-disturbance observer;
* pregain: ``LinearMPC(input_target_weight=300)`` with the target's own tensions as input
  reference, an oracle for "a static map from inputs to steady shapes used as a pregain"
  (Haggerty et al. 2023): no learned static map can give better tensions than the true ones.

Runs share shape_control's log (``<data>/shape_control_runs.jsonl``) and are resumable:

    python studies/offset_free.py --data DATA --targets 20 --workers 2

Writes studies/results/offset_free.json and .png: per robot the median final MSE, median
lowest MSE along the run, median final / lowest, the ratio of the best paper controller's
median final MSE to each fix's (target ≥ 10), and the mean MSE curves.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import (  # noqa: E402
    read_run_log,
    recorded_commands,
    results_folder,
    run_logged,
    study_robot,
    write_results,
)
from shape_control import protocol_parser, run_koopman_target  # noqa: E402

from rodocp.compare.paper import PAPER_CONTROLLERS, ensure_model  # noqa: E402

FIXES = ("projected, Q = 20 I, offset-free", "projected, Q = 20 I, pregain")
EXTRA_FIXES = ("projected, weighted Q, offset-free",)
"""Run with ``--extra``: the observer on the weighted-Q controller (the paper's dynamics'
best), same gain, not tuned."""
TUNED_FIXES = ("projected, weighted Q, tuned R, offset-free",)
"""Run with ``--tuned``: the observer on the weighted-Q controller with R and H chosen per
robot on tuning seeds (studies/mpc_tuning.py), same gain."""


def ratio_key(fix: str) -> str:
    """The summary key of a fix's final-MSE ratio (the original two keep their names)."""
    tag = fix.split(", ")[-1]
    tuned = "tuned_" if "tuned R" in fix else ""
    return f"final_ratio_best_over_{tuned}{'weighted_' if 'weighted' in fix else ''}{tag}"


def row(runs: list[dict]) -> dict:
    """Medians over runs of the final MSE, the lowest MSE along the run, and their ratio
    (runs a SimulationError stopped are counted apart: they have no final MSE)."""
    errors = sum(1 for r in runs if r.get("error"))
    # per target, in the order of the entry's seeds (null: stopped by an error)
    per_target = [None if r.get("error") else r["mse"][-1] for r in runs]
    runs = [r for r in runs if not r.get("error")] or runs
    final = np.array([r["mse"][-1] for r in runs])
    lowest = np.array([np.nanmin(r["mse"]) for r in runs])
    return {"runs": len(runs), "simulation_errors": errors,
            "median_initial_mse": float(np.median([r["mse"][0] for r in runs])),
            "median_final_mse": float(np.median(final)),
            "median_min_mse": float(np.median(lowest)),
            "median_final_over_min": float(np.median(final / np.maximum(lowest, 1e-300))),
            "median_reduction": float(np.median([r["reduction"] for r in runs])),
            "final_mse": per_target,
            "mse_mean": np.nanmean([r["mse"] for r in runs if len(r["mse"]) == len(runs[0]["mse"])],
                                   axis=0).tolist()}


def summarize(done: dict, segments: list[int], seeds: int,
              paper: list[str] = PAPER_CONTROLLERS, fixes: tuple[str, ...] = FIXES) -> dict:
    """Per robot: the best of the ``paper`` controllers (lowest median final MSE on the
    common seeds) and the fixes against it."""
    table = {}
    for n in segments:
        names = [*paper, *fixes]
        common = [s for s in range(seeds) if all((n, c, s) in done for c in names)]
        if not common:
            continue
        rows = {c: row([done[n, c, s] for s in common]) for c in names}
        best = min(paper, key=lambda c: rows[c]["median_final_mse"])
        entry = {"seeds": common, "best_paper_controller": best, "rows": rows}
        for fix in fixes:
            entry[ratio_key(fix)] = (
                rows[best]["median_final_mse"] / rows[fix]["median_final_mse"])
        table[f"tendon_{n}seg"] = entry
    return table


def plot(results: dict, path: Path) -> None:
    """Mean MSE over time per robot: the best paper controller vs the two fixes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = results["table"]
    fig, axes = plt.subplots(1, len(table), figsize=(3.6 * len(table), 3.6), sharey=True,
                             squeeze=False)
    for ax, (robot, entry) in zip(axes[0], table.items(), strict=True):
        best = entry["best_paper_controller"]
        styles = [(best, "k-"), (FIXES[0], "C0-"), (FIXES[1], "C3--"),
                  *((f, "C2-.") for f in EXTRA_FIXES if f in entry["rows"]),
                  *((f, "C1:") for f in TUNED_FIXES if f in entry["rows"])]
        for name, style in styles:
            r = entry["rows"][name]
            label = f"best paper: {best}" if name == best else name[len("projected, "):]
            ax.semilogy(r["mse_mean"], style, label=f"{label} (final/min "
                        f"{r['median_final_over_min']:.3g})")
        ax.set_title(f"{robot} ({len(entry['seeds'])} targets)")
        ax.set_xlabel("time step")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=6)
    axes[0, 0].set_ylabel("mean shape MSE [m²]")
    fig.suptitle("Steady-state fixes of the Koopman MPC vs the paper's best controller")
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)


def main(argv=None) -> int:
    parser = protocol_parser(__doc__)
    parser.add_argument("--paper-controllers", default=";".join(PAPER_CONTROLLERS),
                        help="the paper controllers the fixes are compared with, separated by "
                             "';' (default: all three)")
    parser.add_argument("--extra", action="store_true",
                        help=f"also run {', '.join(EXTRA_FIXES)}")
    parser.add_argument("--tuned", action="store_true",
                        help=f"also run {', '.join(TUNED_FIXES)} (needs mpc_tuning.json)")
    args = parser.parse_args(argv)
    paper = args.paper_controllers.split(";")
    fixes = (*FIXES, *(EXTRA_FIXES if args.extra else ()), *(TUNED_FIXES if args.tuned else ()))
    unknown = [c for c in paper if c not in PAPER_CONTROLLERS]
    if unknown:
        parser.error(f"unknown paper controllers {unknown}; known: {PAPER_CONTROLLERS}")
    data = Path(args.data)
    log = data / "shape_control_runs.jsonl"
    segments = [int(s) for s in args.segments.split(",")]
    done = read_run_log(log)
    if not args.plot_only:
        for n in segments:
            for projection in (False, True):
                ensure_model(data, study_robot(n, args.dynamics), projection)
        items = [(str(data), n, c, s, args.steps, None, args.dynamics)
                 for s in range(args.targets) for n in segments
                 for c in (*paper, *fixes) if (n, c, s) not in done]
        print(f"{len(items)} runs to go", flush=True)
        run_logged(run_koopman_target, items, log, done, args.workers, every=10,
                   scheduler=args.scheduler,
                   describe=lambda r: (f"last: {r['segments']} seg, {r['controller']}, seed "
                                       f"{r['seed']}: reduction {r['reduction']:.3g}"))
    commands = recorded_commands(results_folder(args) / "offset_free.json", argv, args)
    table = summarize(done, segments, args.targets, paper, fixes)
    if not table:
        print("no robot has runs of every controller yet: nothing to summarize")
        return 1
    results = {"commands": commands, "log": str(log), "steps": args.steps,
               "dynamics": args.dynamics, "paper_controllers": paper,
               "fixes": {"offset-free": "LinearMPC(offset_free=0.02), Q = 20 I, projected",
                         "pregain": "LinearMPC(input_target_weight=300), input target = the "
                                    "target's tensions, Q = 20 I, projected",
                         **({"weighted offset-free": "LinearMPC(offset_free=0.02), weighted Q, "
                             "projected"} if args.extra else {}),
                         **({"tuned weighted offset-free": "LinearMPC(offset_free=0.02), "
                             "weighted Q, projected, R and H from mpc_tuning.json (seeds "
                             "1000+)"} if args.tuned else {})},
               "targets": {"final_ratio_best_over_fix": ">= 10", "median_final_over_min": "<= 2"},
               "table": table}
    write_results(results_folder(args), "offset_free", results, plot)
    for robot, e in results["table"].items():
        print(f"{robot}: best paper controller '{e['best_paper_controller']}' "
              f"({len(e['seeds'])} targets)")
        for name, r in e["rows"].items():
            print(f"   {name:34s} final {r['median_final_mse']:.2e}  min "
                  f"{r['median_min_mse']:.2e}  final/min {r['median_final_over_min']:7.3g}  "
                  f"reduction {r['median_reduction']:7.3g}")
        print("   best/fix final-MSE ratios: " + ", ".join(
            f"{k.split('_')[-1]} {v:.3g}" for k, v in e.items() if k.startswith("final_ratio")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
