"""Study: the rod NMPC's terminal cost, horizon and QPs per re-plan, chosen on the tuning
targets (issue #46).

The refresh-3 RTI's 0.5 s horizon ends mid-swing of a rod whose first bending period is 0.7 s
on one segment and several seconds on three. This study runs the RTI on the full physics in
the ideal scenario (the plant is the nominal robot, exact sensor: what the controller itself
can do), towards the *tuning* targets (:data:`rodocp.random_streams.Stream.TUNING_TARGETS`,
never the evaluation targets), with a terminal cost of 0 to several seconds
(:mod:`rodocp.control.terminal`), with longer horizons, with more than one Gauss–Newton QP
per re-plan and with a state estimate (:mod:`rodocp.control.estimate`):

    python studies/nmpc_terminal.py --data DATA --segments 1,2,3 --targets 5 --workers 2

Runs go to ``nmpc_terminal_runs.jsonl`` in ``--log-dir`` (default ``--data``; the committed
log is ``studies/results/logs/``; re-running resumes); writes
studies/results/nmpc_terminal.json (per robot and variant: the median final RMS, mm, its
p90, the median preparation time and the failed re-plans) and .png.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import (  # noqa: E402
    add_logged_options,
    read_run_log,
    recorded_commands,
    results_folder,
    run_logged,
    study_parser,
    study_robot,
    write_results,
)

VARIANTS = {
    "RTI, 0.5 s horizon": {},
    "RTI, 0.5 s horizon, terminal cost 1 s": {"terminal_seconds": 1.0},
    "RTI, 0.5 s horizon, terminal cost 2 s": {"terminal_seconds": 2.0},
    "RTI, 0.5 s horizon, terminal cost 4 s": {"terminal_seconds": 4.0},
    "RTI, 1 s horizon": {"horizon": 50},
    "RTI, 1 s horizon, terminal cost 2 s": {"horizon": 50, "terminal_seconds": 2.0},
    "RTI, 0.5 s horizon, 3 QPs per re-plan": {"iterations": 3},
    "RTI, 0.5 s horizon, modal Kalman filter": {"estimator": "modal-kalman"},
    "IPOPT (10 iterations per re-plan), 0.5 s horizon": {"ipopt": True},
    "RTI, 1 s horizon, terminal cost 2 s, 3 QPs per re-plan": {
        "horizon": 50, "terminal_seconds": 2.0, "iterations": 3},
}
"""The variants of the refresh-3 RTI (``rodocp compare``'s ``nmpc``): changes of its
settings; ``"ipopt"``: the same problem solved by IPOPT (``nmpc-ipopt``) instead."""


def _run(item: tuple) -> dict:
    """One closed loop of one variant (worker process)."""
    import time

    from rodocp.compare.controllers import CONTROLLERS, NMPC, RTI_MULTI
    from rodocp.compare.runs import code_version
    from rodocp.control import NonlinearMPC, RealTimeNMPC, random_target, run_closed_loop
    from rodocp.random_streams import Stream
    from rodocp.sim import Simulator

    segments, variant, seed, steps = item
    t0 = time.perf_counter()
    robot = study_robot(segments, "full")
    changes = dict(VARIANTS[variant])
    ipopt = changes.pop("ipopt", False)
    settings = replace(CONTROLLERS[NMPC if ipopt else RTI_MULTI].settings, **changes)
    head = {"segments": segments, "controller": variant, "seed": seed,
            "settings": settings.kwargs(), "commit": code_version()}
    target = random_target(robot, seed, stream=Stream.TUNING_TARGETS)
    ctrl = (NonlinearMPC if ipopt else RealTimeNMPC)(robot, **settings.kwargs())
    try:
        res = run_closed_loop(robot, ctrl, target, steps, simulator=Simulator(robot, dt=0.01))
    except Exception as exc:  # noqa: BLE001  (a failed run is a record)
        return {**head, "error": f"{type(exc).__name__}: {exc}", "final_rms_mm": None,
                "wall_seconds": round(time.perf_counter() - t0, 1)}
    rms = 1e3 * np.sqrt(res.mse)
    return {**head, "error": None, "final_rms_mm": float(np.mean(rms[-20:])),
            "initial_rms_mm": float(rms[0]), "rms_mm": np.round(rms, 3).tolist(),
            "failed_replans": int(ctrl.failed),
            "preparation_ms_median": 1e3 * float(np.median(  # IPOPT's: its whole solve
                getattr(ctrl, "preparation_seconds", ctrl.solve_seconds))),
            "terminal_build_seconds": round(ctrl.terminal_build_seconds, 2),
            "wall_seconds": round(time.perf_counter() - t0, 1)}


def summarize(runs: list[dict]) -> dict:
    """Per robot and variant: median and p90 final RMS and the median ratio to the plain RTI
    on the same target (a failed run the worst: :func:`rodocp.compare.summary.ranked`),
    preparation times and failed re-plans."""
    from rodocp.compare.summary import ranked

    table: dict = {}
    plain = {(r["segments"], r["seed"]): r["final_rms_mm"] for r in runs
             if r["controller"] == "RTI, 0.5 s horizon"}
    for segments in sorted({r["segments"] for r in runs}):
        for variant in VARIANTS:
            rs = [r for r in runs if (r["segments"], r["controller"]) == (segments, variant)]
            if not rs:
                continue
            finals = [r["final_rms_mm"] for r in rs]
            failed = np.array([f is None for f in finals])
            compared = [(f, plain[(segments, r["seed"])], bad)
                        for f, r, bad in zip(finals, rs, failed, strict=True)
                        if plain.get((segments, r["seed"]))]
            ratios = [None if bad else f / p for f, p, bad in compared]
            table.setdefault(f"tendon_{segments}seg", {})[variant] = {
                "targets": len(rs), "seeds": sorted(r["seed"] for r in rs),
                "median_final_rms_mm": ranked(finals, failed),
                "p90_final_rms_mm": ranked(finals, failed, 90.0),
                "median_ratio_to_plain_rti": ranked(ratios, np.array([c[2] for c in compared],
                                                                     bool)),
                "failed_runs": int(failed.sum()),
                "failed_replans": int(sum(r.get("failed_replans", 0) for r in rs)),
                "preparation_ms_median": float(np.median(
                    [r["preparation_ms_median"] for r in rs if r["final_rms_mm"] is not None]
                    or [np.nan])),
                "final_rms_mm": {str(r["seed"]): r["final_rms_mm"] for r in rs}}
    return table


def plot(results: dict, path: Path) -> None:
    """Median final RMS per variant, one group of bars per robot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    robots = list(results["table"])
    fig, ax = plt.subplots(figsize=(9, 4.2), layout="constrained")
    width = 0.8 / len(VARIANTS)
    for i, variant in enumerate(VARIANTS):
        xs, ys = [], []
        for j, robot in enumerate(robots):
            row = results["table"][robot].get(variant)
            if row and row["median_final_rms_mm"] is not None:
                xs.append(j + (i - len(VARIANTS) / 2 + 0.5) * width)
                ys.append(row["median_final_rms_mm"])
        ax.bar(xs, ys, width, label=variant, color=f"C{i}")
    ax.set_xticks(range(len(robots)), robots)
    ax.set_yscale("log")
    ax.set_ylabel("median final RMS, mm (log)")
    ax.set_title("The refresh-3 RTI with a terminal cost and longer horizons: full physics, "
                 "ideal, tuning targets", fontsize=9)
    ax.grid(alpha=0.3, axis="y", which="both")
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv=None) -> int:
    parser = study_parser(__doc__)
    parser.add_argument("--segments", default="1,2,3")
    parser.add_argument("--targets", type=int, default=5)
    parser.add_argument("--variants", default=";".join(VARIANTS),
                        help="';'-separated variant names (default: all)")
    parser.add_argument("--log-dir", help="folder of the run log (default: --data)")
    add_logged_options(parser, also_from=True)
    args = parser.parse_args(argv)
    variants = [v for v in args.variants.split(";") if v]
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown or args.targets < 1:
        parser.error(f"unknown variants {unknown}; known: {list(VARIANTS)}" if unknown
                     else "--targets must be >= 1")
    data, folder = Path(args.data), results_folder(args)
    logs = Path(args.log_dir) if args.log_dir else data
    logs.mkdir(parents=True, exist_ok=True)
    log = logs / "nmpc_terminal_runs.jsonl"
    done = read_run_log(log)
    if not args.plot_only:
        items = [(n, v, s, args.steps) for n in (int(x) for x in args.segments.split(","))
                 for s in range(args.targets) for v in variants if (n, v, s) not in done]
        print(f"{len(done)} runs done, {len(items)} to go", flush=True)
        run_logged(_run, items, log, done, args.workers, scheduler=args.scheduler,
                   describe=lambda x: (
                       f"{x['segments']} seg, {x['controller']}, tuning target {x['seed']}: "
                       + (f"final RMS {x['final_rms_mm']:.2f} mm" if x["final_rms_mm"]
                          is not None else f"failed ({x['error'][:100]})")))
    results = {"commands": recorded_commands(folder / "nmpc_terminal.json", argv, args),
               "log": str(log), "dynamics": "full", "scenario": "ideal",
               "targets": "tuning stream (Stream.TUNING_TARGETS), seeds 0..targets-1",
               "steps": args.steps, "variants": VARIANTS,
               "table": summarize(list(done.values()))}
    write_results(folder, "nmpc_terminal", results, plot)
    for robot, rows in results["table"].items():
        for variant, row in rows.items():
            print(f"{robot}  {variant:42s} median {row['median_final_rms_mm']} mm, ratio to "
                  f"the plain RTI {row['median_ratio_to_plain_rti']}, "
                  f"{row['targets']} targets")
    return 0


if __name__ == "__main__":
    sys.exit(main())
