"""Study: Koopman linear MPC vs nonlinear MPC on the rod physics vs the quasi-static baseline.

On the same seeded static targets as ``shape_control`` (seeds 0 … targets−1, tensions
U(0, 8) N) the 1–3 segment robots are driven from rest for 200 steps by

- the best projected Koopman MPC of ``shape_control`` for the robot (weighted Q for one
  segment, Q = 20 I for more),
- NMPC at two resolutions of its prediction model (10 and 5 spatial steps per segment; both
  with prediction step 0.02 s, horizon 25 = 0.5 s in 9 move blocks, re-planning every
  0.02 s; ``NMPC_SETTINGS``),
- the real-time iteration NMPC (``RealTimeNMPC``, "NMPC, RTI, 5 nodes/segment"): the same
  problem as the 5-node NMPC, one Gauss–Newton QP per re-plan instead of IPOPT's solve;
- a smaller real-time iteration ("NMPC, RTI, 3 nodes/segment, 0.3 s horizon, qpOASES",
  ``RTI_SHORT_SETTINGS``), within the real-time budget on 1 segment;
- the multi-level real-time iteration ("NMPC, RTI, 5 nodes/segment, refresh 3",
  ``RTI_MULTI_SETTINGS``): the 5-node RTI with its sensitivities refreshed every 3 re-plans;
- the quasi-static controller (inverse statics by IPOPT every step).

Recorded per run: the MSE over time, final and lowest MSE (and the mean over the last 0.5 s:
the lightly damped rod still oscillates, so the final value depends on the phase), the time to
reach 10× and 100× error reduction, solve times (per solve: a multi-rate controller's held
steps are not solves) and the real-time factor. Runs go to a resumable JSON-lines log
``<data>/koopman_vs_nmpc_runs.jsonl``:

    python studies/koopman_vs_nmpc.py --data DATA --targets 20 --workers 2
    python studies/koopman_vs_nmpc.py --data DATA --plot-only

Writes studies/results/koopman_vs_nmpc.json and .png (median MSE over time per robot, and final
MSE vs solve time, log–log). Needs the Koopman models of ``shape_control``
(``<data>/models/koopman_<N>seg_delta_on_ls.npz``, fitted when missing).
"""

from __future__ import annotations

import json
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
    rollout_parser,
    run_logged,
    study_robot,
    write_results,
)

from rodocp.compare import summary  # noqa: E402
from rodocp.compare.controllers import (  # noqa: E402
    MPC_SETTINGS,
    NMPC_SETTINGS,
    RTI,
    RTI_MULTI,
    RTI_MULTI_SETTINGS,
    RTI_SETTINGS,
    RTI_SHORT,
    RTI_SHORT_SETTINGS,
    RTI_VARIANTS,
)
from rodocp.compare.paper import ensure_model, model_path  # noqa: E402
from rodocp.compare.summary import counter_totals  # noqa: E402

CONTROLLERS = ("Koopman MPC", "NMPC, 10 nodes/segment", "NMPC, 5 nodes/segment", RTI,
               RTI_SHORT, RTI_MULTI, "quasi-static")


def koopman_q(segments: int, dynamics: str) -> str:
    """The projected controller: on the full physics the one with the best median reduction
    in shape_control; on the paper's dynamics the paper's own best (weighted Q), chosen
    before any run."""
    return "weighted" if segments == 1 or dynamics == "paper" else "identity"


def make_controller(data: Path, segments: int, name: str, robot):
    from rodocp.control import LinearMPC, QuasiStaticController, RealTimeNMPC
    from rodocp.control.nmpc import NonlinearMPC
    from rodocp.koopman import KoopmanModel

    if name == "Koopman MPC":
        model = KoopmanModel.load(model_path(data, robot, True))
        return LinearMPC(model, q=koopman_q(segments, robot.dynamics), **MPC_SETTINGS)
    if name in RTI_VARIANTS:
        return RealTimeNMPC(robot, **RTI_VARIANTS[name])
    if name.startswith("NMPC"):
        nodes = int(name.split(",")[1].split()[0])
        return NonlinearMPC(robot, nodes_per_segment=nodes, **NMPC_SETTINGS)
    return QuasiStaticController(robot)


def time_to(mse: np.ndarray, factor: float, dt: float) -> float | None:
    """First time (s) at which the MSE is `factor` below its initial value (None: never)."""
    hit = np.flatnonzero(mse <= mse[0] / factor)
    return float(hit[0] * dt) if hit.size else None


_CACHE: dict = {}


def _run(item: tuple[str, int, str, int, int, str]) -> dict:
    """One closed loop (worker process; simulators and controllers cached per process)."""
    import rodocp
    from rodocp.control import random_target, run_closed_loop

    data, segments, name, seed, steps, dynamics = item
    robot = study_robot(segments, dynamics)
    if ("sim", segments, dynamics) not in _CACHE:
        _CACHE["sim", segments, dynamics] = rodocp.Simulator(robot, dt=0.01)
    key = (segments, name, dynamics, str(data))  # a Koopman MPC is its data folder's model's
    if key not in _CACHE:
        _CACHE[key] = make_controller(Path(data), segments, name, robot)
    ctrl = _CACHE[key]
    res = run_closed_loop(robot, ctrl, random_target(robot, seed,
                                                     random_streams=random_streams()),
                          steps, simulator=_CACHE["sim", segments, dynamics])
    return {"segments": segments, "controller": name, "seed": seed, **res.summary(),
            "mse": res.mse.tolist(), "solves_seconds": res.solves.tolist(),
            "time_to_10x": time_to(res.mse, 10, res.dt),
            "time_to_100x": time_to(res.mse, 100, res.dt),
            "sim_seconds": float(np.sum(res.sim_seconds)),
            "preparation_seconds": res.preparation_seconds.tolist(),
            "feedback_seconds": res.feedback_seconds.tolist()}


def summarize_runs(rs: list[dict]) -> dict:
    """One results-table row from the runs of one controller on one robot: a failed run
    (stopped by an error, or diagnosed as not controlling the robot) stays in every median as
    the worst outcome (:func:`rodocp.compare.summary.ranked`)."""
    bad = summary.failed(rs)
    errors = sum(1 for r in rs if r["error"])
    length = max(len(r["mse"]) for r in rs)
    mse = np.array([r["mse"] + [np.nan] * (length - len(r["mse"])) for r in rs])
    solves = np.concatenate([r["solves_seconds"] for r in rs]) * 1e3
    final = [r["mse"][-1] for r in rs]

    def reached(key):
        t = [r[key] for r, b in zip(rs, bad, strict=True) if r[key] is not None and not b]
        return {"fraction": len(t) / len(rs), "median_s": float(np.median(t)) if t else None}

    return {
        "runs": len(rs), "completed_runs": len(rs) - errors, "failed_runs": int(bad.sum()),
        "seeds": [r["seed"] for r in rs],
        "median_initial_mse": float(np.median(mse[:, 0])),
        "median_final_mse": summary.ranked(final, bad),
        "median_min_mse": summary.ranked(np.nanmin(mse, axis=1), bad),
        # the lightly damped rod still oscillates at the end: the final value depends on the
        # phase, the mean over the last 0.5 s does not
        "median_last_50_steps_mse": summary.ranked(np.nanmean(mse[:, -50:], axis=1), bad),
        "median_reduction": summary.ranked([r["reduction"] for r in rs], bad,
                                           higher_is_worse=False),
        "fraction_reduced_100x": float(np.mean([not b and r["reduction"] >= 100
                                                for r, b in zip(rs, bad, strict=True)])),
        "reach_10x": reached("time_to_10x"), "reach_100x": reached("time_to_100x"),
        "solve_ms_median": float(np.median(solves)),
        "solve_ms_p99": float(np.percentile(solves, 99)),
        "failed_solves": int(sum(r["failed_solves"] for r in rs)),
        **counter_totals(rs),
        "simulation_errors": errors,
        "median_real_time_factor": float(np.median([r["real_time_factor"] for r in rs])),
        "final_mse": final,
        "solve_ms_median_per_run": [1e3 * float(np.median(r["solves_seconds"])) for r in rs],
        "mse_median": np.nanmedian(mse, axis=0).tolist(),
        **phase_times(rs),
    }


def phase_times(rs: list[dict]) -> dict:
    """Real-time iteration rows: median and p99 of the preparation, feedback and total time
    per re-plan, ms (over all runs' re-plans); nothing for the other controllers."""
    prep = np.concatenate([r.get("preparation_seconds") or [] for r in rs]) * 1e3
    if not prep.size:
        return {}
    feed = np.concatenate([r["feedback_seconds"] for r in rs]) * 1e3
    return {"preparation_ms_median": float(np.median(prep)),
            "preparation_ms_p99": float(np.percentile(prep, 99)),
            "feedback_ms_median": float(np.median(feed)),
            "feedback_ms_p99": float(np.percentile(feed, 99))}


def ratios_to(base: dict, row: dict) -> dict:
    """A row's final MSE, last-0.5-s MSE and solve time over those of ``base`` (a Koopman MPC
    row on the same seeds); None where either median is a failed run's."""
    def ratio(key):
        a, b = row[key], base[key]
        return None if a is None or b is None else a / b

    return {"final_mse_ratio_to_koopman": ratio("median_final_mse"),
            "last_50_steps_mse_ratio_to_koopman": ratio("median_last_50_steps_mse"),
            "solve_time_ratio_to_koopman": ratio("solve_ms_median")}


def summarize(runs: list[dict]) -> dict:
    """Per robot, every controller on the same seeds: those that all controllers with the most
    runs have run. A controller with fewer runs (a study still going, or stopped) gets its row
    on its own seeds among those, and its ratios to the Koopman MPC on the same seeds."""
    table = {}
    for segments in sorted({r["segments"] for r in runs}):
        by = {c: {r["seed"]: r for r in runs if r["segments"] == segments and r["controller"] == c}
              for c in CONTROLLERS}
        by = {c: rs for c, rs in by.items() if rs}
        most = max(len(rs) for rs in by.values())
        common = set.intersection(*[set(rs) for rs in by.values() if len(rs) == most])
        rows = table.setdefault(f"tendon_{segments}seg", {})
        for name, rs in by.items():
            seeds = sorted(common & set(rs))
            if not seeds:
                continue
            row = rows[name] = summarize_runs([rs[s] for s in seeds])
            row["on_all_common_seeds"] = len(seeds) == len(common)
            if not set(seeds) <= set(by.get("Koopman MPC", {})):
                continue
            base = summarize_runs([by["Koopman MPC"][s] for s in seeds])
            row.update(ratios_to(base, row))
    return table


def keep_earlier_rows(table: dict, earlier: dict, earlier_log: str | None) -> dict:
    """``table`` with the rows of an earlier results file whose runs are not in this log (a
    log on another machine): they keep their numbers and say where they came from, and the
    new rows on the same seeds get their ratios to an earlier Koopman MPC row."""
    for robot, rows in earlier.items():
        new = table.setdefault(robot, {})
        for name, row in rows.items():
            if name not in new:
                new[name] = dict(row, from_earlier_log=row.get("from_earlier_log", earlier_log))
        base = new.get("Koopman MPC")
        if base is None or not base.get("from_earlier_log"):
            continue
        for row in new.values():
            if row.get("from_earlier_log") or row.get("seeds") != base.get("seeds"):
                continue
            row.update(ratios_to(base, row))
    return {robot: table[robot] for robot in sorted(table)}


def plot(results: dict, path: Path) -> None:
    """Median MSE over time (one panel per robot) and final MSE vs solve time (log–log)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = results["table"]
    colors = dict(zip(CONTROLLERS, ["C0", "C3", "C1", "C4", "C5", "C6", "C2"], strict=True))
    markers = dict(zip(sorted(table), "os^Dv", strict=False))
    fig, axes = plt.subplots(1, len(table) + 1, figsize=(4.6 * (len(table) + 1), 4.2),
                             squeeze=False)
    for ax, (robot, rows) in zip(axes[0], table.items(), strict=False):
        for name, row in rows.items():
            med = np.array(row["mse_median"])
            t = np.arange(med.size) * results["dt"]
            ax.semilogy(t, med, color=colors[name], label=f"{name} ({row['runs']})")
        ax.set_title(f"{robot}: median over targets")
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    axes[0, 0].set_ylabel("world-frame shape MSE [m²]")
    ax = axes[0, -1]
    for robot, rows in table.items():
        for name, row in rows.items():
            ax.loglog(row["solve_ms_median_per_run"], row["final_mse"], markers[robot],
                      color=colors[name], alpha=0.5, ms=4, ls="none")
    for name, c in colors.items():
        ax.plot([], [], "s", color=c, label=name)
    for robot, mk in markers.items():
        ax.plot([], [], mk, color="k", label=robot, ms=4)
    ax.set_xlabel("median solve time per run [ms]")
    ax.set_ylabel("final MSE [m²]")
    ax.set_title("final error vs solve time (one point per run)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)


def main(argv=None) -> int:
    parser = rollout_parser(__doc__)
    parser.add_argument("--segments", default="1,2,3")
    parser.add_argument("--targets", type=int, default=20)
    parser.add_argument("--controllers", default=";".join(CONTROLLERS),
                        help="names separated by ';'")
    add_logged_options(parser)
    args = parser.parse_args(argv)
    data, folder = Path(args.data), results_folder(args)
    log = data / "koopman_vs_nmpc_runs.jsonl"
    segments = [int(s) for s in args.segments.split(",")]
    controllers = args.controllers.split(";")
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown:
        parser.error(f"unknown controllers {unknown}; known: {list(CONTROLLERS)}")
    done = read_run_log(log)
    items = []
    if not args.plot_only and "Koopman MPC" in controllers:
        for n in segments:
            ensure_model(data, study_robot(n, args.dynamics), True)
    if not args.plot_only:
        # interleaved (seed-major) so a partial run covers every robot and controller
        items = [(str(data), n, c, s, args.steps, args.dynamics) for s in range(args.targets)
                 for n in segments for c in controllers if (n, c, s) not in done]
        print(f"{len(done)} runs done, {len(items)} to go", flush=True)
    run_logged(_run, items, log, done, args.workers, scheduler=args.scheduler,
               describe=lambda r: (
        f"{r['segments']} seg, {r['controller']}, seed {r['seed']}: reduction "
        f"{r['reduction']:.3g}, solve median {r['solve_ms_median']:.1f} ms"))
    out = folder / "koopman_vs_nmpc.json"
    previous = json.loads(out.read_text()) if out.is_file() else {}
    commands = recorded_commands(out, argv, args)
    models = previous.get("koopman", {}).get("models", {})  # older files: one description
    robots = {n: study_robot(n, args.dynamics) for n in segments}
    fitted = {robots[n].name: ensure_model(data, robots[n], True).describe()
              for n in segments if model_path(data, robots[n], True).is_file()}
    if isinstance(models, dict) or fitted:
        models = dict(models if isinstance(models, dict) else {}, **fitted)
    results = {"commands": commands, "log": str(log), "dt": 0.01, "steps": args.steps,
               "dynamics": args.dynamics,
               "koopman": {"settings": MPC_SETTINGS,
                           "q": {f"{n} segment{'s' if n > 1 else ''}": koopman_q(n, args.dynamics)
                                 for n in segments},
                           "models": models},
               "nmpc": NMPC_SETTINGS, "rti": RTI_SETTINGS, "rti_short": RTI_SHORT_SETTINGS,
               "rti_multi": RTI_MULTI_SETTINGS,
               "table": keep_earlier_rows(summarize(list(done.values())),
                                          previous.get("table", {}), previous.get("log"))}
    write_results(folder, "koopman_vs_nmpc", results, plot)
    for robot, rows in results["table"].items():
        for name, row in rows.items():
            print(f"{robot:12s} {name:24s} runs {row['runs']:3d}  final "
                  f"{row['median_final_mse']:.2e}  last 0.5 s "
                  f"{row['median_last_50_steps_mse']:.2e}  reduction "
                  f"{row['median_reduction']:8.3g}  "
                  f"≥100×: {row['fraction_reduced_100x']:.2f}  solve "
                  f"{row['solve_ms_median']:.1f}/{row['solve_ms_p99']:.1f} ms  "
                  f"RT {row['median_real_time_factor']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
