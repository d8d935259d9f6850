"""Study: how close each controller brings the robot to its target, in mm, in a scenario.

The comparison of issue #28, run as on hardware: in the ``realistic`` scenario the plant is a
true robot (the nominal robot with seeded parameter errors, three of them per nominal robot)
and every measured coordinate has 0.5 mm of sensor noise. The model-based controllers (NMPC,
RTI, quasi-static, open loop) are built from the nominal robot; the Koopman models are fitted
on data collected from the true robot with the same noise (the package's
:mod:`rodocp.compare` has the whole protocol). ``ideal``, ``noisy`` and ``mismatch`` show
each effect on its own; ``--mismatch`` and ``--payload-g`` scale the parameter errors and add
an unmodelled tip payload (the mismatch sweep, ``--mismatch-sweep``).

Per controller and robot it reports the median and p90 over targets of the final RMS shape
error (mm, mean over the last 20 steps), the median steps until the error stays within 2 mm,
the compute per step and the failed runs. Runs go to a resumable JSON-lines log in ``--data``:

    python studies/control_quality.py --dynamics paper --scenario realistic --targets 50
    python studies/control_quality.py --dynamics paper --scenario realistic --plot-only

``--targets-of NAME=K`` runs an expensive controller on the first K targets only. Writes
``control_quality_<scenario>.json`` and ``.png`` into the dynamics' results folder.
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
    rollout_parser,
    run_logged,
    study_robot,
    write_results,
)

from rodocp.compare import controllers as ctl  # noqa: E402
from rodocp.compare.data import (  # noqa: E402
    ensure_true_data,
    ensure_true_model,
    true_model_descriptions,
)
from rodocp.compare.runs import run_target  # noqa: E402
from rodocp.compare.settings import DATA_TRAJECTORIES  # noqa: E402
from rodocp.compare.summary import summarize  # noqa: E402
from rodocp.compare.world import TRUE_ROBOTS, floor_rms_mm, world, world_key  # noqa: E402

DEFAULT_CONTROLLERS = (ctl.KOOPMAN, ctl.OFFSET_FREE, ctl.RTI_SHORT, ctl.QUASI_STATIC,
                       ctl.OPEN_LOOP, ctl.ORACLE)


def _run(item: tuple) -> dict:
    """One closed loop (worker process)."""
    data, segments, dynamics, name, seed, steps, scenario, mismatch, payload_g, traj, exact = item
    w = world(scenario, seed, random_streams=random_streams(), mismatch=mismatch,
              payload_g=payload_g)
    return run_target(Path(data), study_robot(segments, dynamics), name, seed, steps, w, traj,
                               exact_sensor=exact)


def describe_run(r: dict) -> str:
    """One progress line about a finished run."""
    head = f"{r['segments']} seg, {r['controller']}, target {r['seed']}"
    if r["final_rms_mm"] is None:
        return f"{head}: failed ({r['error'][:120]})"
    return (f"{head}: final RMS {r['final_rms_mm']:.2f} mm, solve median "
            f"{r['solve_ms_median']:.1f} ms")


def cell_name(scenario: str, mismatch: float | None, payload_g: float | None,
              exact_sensor: bool = False) -> str:
    """``control_quality_<scenario>``, with the sweep's overrides when given."""
    name = f"control_quality_{scenario}"
    if mismatch is not None:
        name += f"_m{mismatch:g}"
    if payload_g is not None:
        name += f"_p{payload_g:g}g"
    return name + ("_exact_sensor" if exact_sensor else "")


def parse_limits(texts: list[str], known) -> dict[str, int]:
    """``NAME=K`` options: run controller NAME on the first K targets only."""
    limits = {}
    for text in texts:
        name, _, k = text.rpartition("=")
        if name not in known or not k.isdigit():
            raise ValueError(f"--targets-of wants NAME=K with NAME one of {list(known)}, "
                             f"got {text!r}")
        limits[name] = int(k)
    return limits


def plot(results: dict, path: Path) -> None:
    """Median RMS error over time per robot, and the final RMS (median, p90) per robot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table, floor = results["table"], results["floor_rms_mm"]
    names = list(ctl.CONTROLLERS)
    colors = {n: f"C{i}" for i, n in enumerate(names)}
    fig, axes = plt.subplots(1, len(table) + 1, figsize=(4.2 * (len(table) + 1), 4.0),
                             squeeze=False)
    for ax, (robot, rows) in zip(axes[0], table.items(), strict=False):
        for name, row in rows.items():
            med = np.array(row["rms_mm_median"], dtype=float)  # None (a failed run's): NaN
            ax.semilogy(np.arange(med.size) * results["protocol"]["dt"], med,
                        color=colors[name], label=f"{name} ({row['runs']})")
        ax.axhline(floor, color="k", lw=0.8, ls=":")
        ax.axhline(2.0, color="k", lw=0.8, ls="--")
        ax.set_title(f"{robot}: median over targets", fontsize=9)
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].set_ylabel("RMS shape error [mm]")
    axes[0, 0].legend(fontsize=6)
    ax = axes[0, -1]
    segs = {robot: int(robot.split("_")[1][:-3]) for robot in table}
    for i, name in enumerate(names):
        robots = [r for r in table if table[r].get(name, {}).get("final_rms_mm_median")]
        xs = [segs[r] + 0.08 * (i - len(names) / 2) for r in robots]
        med = [table[r][name]["final_rms_mm_median"] for r in robots]
        # a p90 that is a failed run's: the bar goes to the top of the axes
        top = 10 * max((row.get("final_rms_mm_p90") or row["final_rms_mm_median"] or 1.0)
                       for rows in table.values() for row in rows.values()
                       if row["final_rms_mm_median"] is not None)
        p90 = [table[r][name]["final_rms_mm_p90"] or top for r in robots]
        if xs:
            ax.errorbar(xs, med, yerr=[np.zeros(len(med)), np.subtract(p90, med)], fmt="o",
                        color=colors[name], ms=4, capsize=2, label=name)
    ax.axhline(floor, color="k", lw=0.8, ls=":", label="floor")
    ax.set_yscale("log")
    ax.set_xlabel("segments")
    ax.set_ylabel("final RMS error [mm] (median, bar to p90)")
    ax.set_title(f"{results['scenario']['name']} scenario, {results['dynamics']} dynamics",
                 fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=6)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


SWEEP_SCALES = (0.0, 0.5, 1.0, 2.0, 4.0)
"""The mismatch sweep's scales of the parameter errors (no payload)."""
SWEEP_PAYLOADS_G = (5.0, 20.0, 50.0)
"""The mismatch sweep's unmodelled tip payloads, on the nominal parameters (with scale 0 and
no payload, the 0 g point)."""


def sweep_cells() -> list[tuple[float, float]]:
    """(scale, payload g) of every cell of the mismatch sweep."""
    return [(s, 0.0) for s in SWEEP_SCALES] + [(0.0, g) for g in SWEEP_PAYLOADS_G]


def run_cell(args, argv, scenario: str, mismatch: float | None, payload_g: float | None,
             controllers: list[str], limits: dict[str, int]) -> tuple[dict, bool]:
    """Run (or resume) one scenario cell and write its ``control_quality_<cell>.json``; the
    results, and whether Ctrl-C stopped the runs."""
    data, segments = Path(args.data), [int(s) for s in args.segments.split(",")]
    name = cell_name(scenario, mismatch, payload_g, args.exact_sensor)
    data.mkdir(parents=True, exist_ok=True)
    log = (Path(args.log_dir) / f"{name}_{args.dynamics}_runs.jsonl" if args.log_dir
           else data / f"{name}_{args.dynamics}_runs.jsonl")
    log.parent.mkdir(parents=True, exist_ok=True)
    worlds = [world(scenario, k, random_streams=random_streams(), mismatch=mismatch,
                    payload_g=payload_g) for k in range(min(TRUE_ROBOTS, args.targets))]
    done = read_run_log(log)
    data_driven = [c for c in controllers if ctl.CONTROLLERS[c].data_driven]
    interrupted = False
    for n in segments if not args.plot_only else []:
        items = [(str(data), n, args.dynamics, c, s, args.steps, scenario, mismatch,
                  payload_g, args.trajectories, args.exact_sensor)
                 for s in range(args.targets) for c in controllers
                 if s < limits.get(c, args.targets) and (n, c, s) not in done]
        if not items:
            continue
        if data_driven:
            for w in worlds:
                plant = w.true_robot(study_robot(n, args.dynamics))
                ensure_true_data(data, plant, w, args.trajectories, workers=args.workers)
                for kind in sorted({ctl.CONTROLLERS[c].model for c in data_driven}):
                    ensure_true_model(data, plant, w, args.trajectories, kind=kind,
                                      nominal=study_robot(n, args.dynamics))
        print(f"{name}, {n} segments: {len(items)} runs to go", flush=True)
        try:
            run_logged(_run, items, log, done, args.workers, scheduler=args.scheduler,
                       describe=describe_run)
        except KeyboardInterrupt:  # keep what is done: the log has every finished run
            print("interrupted: writing the results of the finished runs", flush=True)
            interrupted = True
            break
    out = results_folder(args) / f"{name}.json"
    scenario_record = dict(worlds[0].describe(), seed=None,
                           true_robot_seeds=[w.seed for w in worlds])
    runs = list(done.values())
    plants = {f"tendon_{n}seg, {world_key(w)}": (w.true_robot(study_robot(n, args.dynamics)), w)
              for n in sorted({r["segments"] for r in runs}) for w in worlds}
    results = {"commands": recorded_commands(out, argv, args), "log": log.name,
               "scenario": scenario_record, "dynamics": args.dynamics, "steps": args.steps,
               "exact_sensor": args.exact_sensor,
               "floor_rms_mm": floor_rms_mm(
                   0.0 if args.exact_sensor else worlds[0].noise_mm),
               "protocol": ctl.settings_record(args.trajectories),
               "models": true_model_descriptions(data, plants, args.trajectories),
               "table": summarize(runs, 0.0 if args.exact_sensor
                                           else worlds[0].noise_mm),
               # every run in the log, whichever process did it (run_times: those that
               # wrote this file)
               "runs_in_log": len(runs),
               "run_seconds_in_log": round(sum(r.get("wall_seconds", 0.0) for r in runs), 1)}
    write_results(results_folder(args), name, results, plot)
    for robot, rows in results["table"].items():
        for c, row in rows.items():
            settle = row["settle_steps_median"]

            def mm(x):
                return "failed" if x is None else f"{x:7.3f} mm"

            solve = ("—" if row["solve_ms_median"] is None
                     else f"{row['solve_ms_median']:.1f}/{row['solve_ms_p99']:.1f} ms")
            print(f"{robot:12s} {c:52s} runs {row['runs']:3d} (failed {row['failed_runs']})  "
                  f"final RMS median {mm(row['final_rms_mm_median'])}, p90 "
                  f"{mm(row['final_rms_mm_p90'])}, settle "
                  f"{'never' if settle is None else f'{settle:.0f} steps'}, solve {solve}")
            if row["failed_runs"]:
                print(f"{'':12s}   failed: {'; '.join(row['errors'])[:300]}")
    return results, interrupted


def sweep_summary(cells: dict[tuple[float, float], dict]) -> dict:
    """Per robot and controller, the final RMS (median, p90) and runs of every sweep cell."""
    out: dict = {}
    for (scale, payload), results in cells.items():
        for robot, rows in results["table"].items():
            for c, row in rows.items():
                out.setdefault(robot, {}).setdefault(c, []).append(
                    {"mismatch": scale, "payload_g": payload, "runs": row["runs"],
                     "failed_runs": row["failed_runs"],
                     "final_rms_mm_median": row["final_rms_mm_median"],
                     "final_rms_mm_p90": row["final_rms_mm_p90"],
                     "settle_steps_median": row["settle_steps_median"]})
    return out


def plot_sweep(results: dict, path: Path) -> None:
    """Median final RMS against the error scale and against the payload, per controller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(ctl.CONTROLLERS)
    robots = list(results["table"])
    fig, axes = plt.subplots(len(robots), 2, figsize=(10, 3.8 * len(robots)), squeeze=False)
    for row_axes, robot in zip(axes, robots, strict=True):
        for c, cells in results["table"][robot].items():
            color = f"C{names.index(c)}"
            for ax, key, keep in ((row_axes[0], "mismatch", lambda e: e["payload_g"] == 0),
                                  (row_axes[1], "payload_g", lambda e: e["mismatch"] == 0)):
                pts = sorted((e[key], e["final_rms_mm_median"]) for e in cells
                             if keep(e) and e["final_rms_mm_median"] is not None)
                if pts:
                    ax.semilogy(*zip(*pts, strict=True), "o-", color=color, ms=4, label=c)
        row_axes[0].set_xlabel("scale of the parameter errors (1: E ±10 %, offsets ±1 mm, …)")
        row_axes[1].set_xlabel("unmodelled tip payload [g]")
        for ax in row_axes:
            ax.set_ylabel(f"{robot}: final RMS [mm], median")
            ax.axhline(2.0, color="k", lw=0.8, ls="--")
            ax.grid(alpha=0.3, which="both")
        row_axes[0].legend(fontsize=6)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def main(argv=None) -> int:
    from rodocp.control.scenario import SCENARIOS

    parser = rollout_parser(__doc__)
    parser.add_argument("--scenario", choices=tuple(SCENARIOS), default="realistic")
    parser.add_argument("--mismatch", type=float, help="scale of the parameter errors "
                        "(default: the scenario's)")
    parser.add_argument("--payload-g", type=float, help="unmodelled tip payload, g")
    parser.add_argument("--mismatch-sweep", action="store_true",
                        help="run the mismatch sweep (scenario mismatch, scales "
                             f"{', '.join(f'{s:g}' for s in SWEEP_SCALES)}; payloads "
                             f"{', '.join(f'{g:g}' for g in SWEEP_PAYLOADS_G)} g) and write "
                             "mismatch_sweep.json")
    parser.add_argument("--exact-sensor", action="store_true",
                        help="the controllers measure exactly (the models still come from the "
                             "scenario's noisy data): what the noise costs at run time")
    parser.add_argument("--segments", default="1,2,3,4,5")
    parser.add_argument("--targets", type=int, default=50)
    parser.add_argument("--controllers", default=";".join(DEFAULT_CONTROLLERS),
                        help=f"names separated by ';', of: {'; '.join(ctl.CONTROLLERS)}")
    parser.add_argument("--trajectories", type=int, default=DATA_TRAJECTORIES,
                        help="trajectories collected from each true robot for its model")
    parser.add_argument("--targets-of", action="append", default=[], metavar="NAME=K",
                        help="run controller NAME on the first K targets only")
    parser.add_argument("--log-dir", help="folder of the run logs (default: --data); a log "
                        "committed there resumes on another machine")
    add_logged_options(parser)
    args = parser.parse_args(argv)
    controllers = args.controllers.split(";")
    unknown = [c for c in controllers if c not in ctl.CONTROLLERS]
    if unknown:
        parser.error(f"unknown controllers {unknown}; known: {list(ctl.CONTROLLERS)}")
    try:
        limits = parse_limits(args.targets_of, ctl.CONTROLLERS)
    except ValueError as exc:
        parser.error(str(exc))
    if not args.mismatch_sweep:
        run_cell(args, argv, args.scenario, args.mismatch, args.payload_g, controllers, limits)
        return 0
    cells = {}
    for scale, payload in sweep_cells():
        cells[scale, payload], interrupted = run_cell(args, argv, "mismatch", scale, payload,
                                                      controllers, limits)
        if interrupted:
            break
    out = results_folder(args) / "mismatch_sweep.json"
    results = {"commands": recorded_commands(out, argv, args), "dynamics": args.dynamics,
               "scales": list(SWEEP_SCALES), "payloads_g": [0.0, *SWEEP_PAYLOADS_G],
               "cells": [cell_name("mismatch", s, p) for s, p in cells],
               "protocol": ctl.settings_record(args.trajectories),
               "table": sweep_summary(cells)}
    write_results(results_folder(args), "mismatch_sweep", results, plot_sweep)
    return 0


if __name__ == "__main__":
    sys.exit(main())
