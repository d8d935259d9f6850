"""Benchmark: the simulator on hostile but admissible inputs (0 ≤ u ≤ u_max, any jump).

Run:  python benchmarks/robustness.py [--segments 1,2,3,4,5] [--dynamics full,paper]
                                      [--runs 20] [--steps 100]

Input kinds, each run seeded with [seed, kind, run] (``--seed``, default 0):

``random``, ``bang-bang``, ``step-hold``, ``shape-to-shape`` and ``segment-max``
(:func:`rodocp.data.hostile_inputs`).

For every robot, dynamics and kind it reports the failed runs (SimulationError), the step time
(median, p99, max) against the same robot's ramp-and-hold median measured in the same run,
Newton iterations and Jacobians per step, and the steps that needed the tension continuation
or sub-steps. Target (issue #26): no failure anywhere; hostile mean ≤ 5× and p99 ≤ 20× the
ramp-and-hold median.
Writes ``benchmarks/results/robustness.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np
from _results import FOLDER, row, verdict, write

import rodocp
from rodocp.data import HOSTILE_KINDS as KINDS
from rodocp.data import RampHoldSchedule, hostile_inputs
from rodocp.progress import progress_bar
from rodocp.sim import SimulationError, Simulator

U_MAX = 8.0
MEAN_TARGET, P99_TARGET = 5.0, 20.0


def ramp_hold_median(sim: Simulator, steps: int, seed: int) -> float:
    """Median seconds per step of a ramp-and-hold trajectory (the training data's inputs)."""
    ramp = RampHoldSchedule(sim.robot.num_tendons, seed=seed)
    sim.reset()
    times = []
    for k in range(steps):
        sim.advance(ramp.tension(k))
        times.append(sim.last_stats.seconds)
    return float(np.median(times))


def run_cell(sim: Simulator, kind: str, runs: int, steps: int, seed: int) -> dict:
    """Every run of one input kind on one simulator: failures, step times, solver effort."""
    times, iters, jacs, continued, substepped, failures = [], [], [], 0, 0, []
    for run in range(runs):
        rng = np.random.default_rng([seed, KINDS.index(kind), run])
        start, tensions = hostile_inputs(kind, sim.robot, rng, steps, U_MAX)
        sim.reset(start)
        for k, u in enumerate(tensions):
            t0 = time.perf_counter()
            try:
                sim.advance(u)
            except SimulationError as err:
                failures.append({"run": run, "step": k, "error": str(err)})
                break
            times.append(time.perf_counter() - t0)
            st = sim.last_stats
            iters.append(st.iterations)
            jacs.append(st.jacobian_evaluations)
            continued += st.continuation_stages > 0 and st.substeps == 0
            substepped += st.substeps > 0
    t = np.asarray(times) if times else np.full(1, np.nan)
    return {"runs": runs, "steps": steps, "failed_runs": len(failures), "failures": failures,
            "steps_taken": len(times), "step_ms_mean": 1e3 * float(np.mean(t)),
            "step_ms_median": 1e3 * float(np.median(t)),
            "step_ms_p99": 1e3 * float(np.percentile(t, 99)), "step_ms_max": 1e3 * float(t.max()),
            "newton_iterations_mean": float(np.mean(iters)) if iters else None,
            "jacobians_mean": float(np.mean(jacs)) if jacs else None,
            "continuation_steps": continued, "substep_steps": substepped}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--segments", default="1,2,3,4,5")
    parser.add_argument("--dynamics", default="full,paper")
    parser.add_argument("--kinds", default=",".join(KINDS))
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--name", default="robustness", help="results file name")
    parser.add_argument("--merge", nargs="+", metavar="NAME",
                        help="only merge the cells of these results files (same settings, e.g. "
                             "from a second machine or core) into --name's, then exit")
    args = parser.parse_args()
    kinds = [k for k in args.kinds.split(",") if k]
    for k in kinds:
        if k not in KINDS:
            parser.error(f"unknown kind {k!r}; allowed: {', '.join(KINDS)}")
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}")
    settings = {"seed": args.seed, "u_max": U_MAX, "dt": 0.01, "runs": args.runs,
                "steps": args.steps, "seeding": "numpy default_rng([seed, kind index, run])"}
    cells = previous_cells(args.name, settings)
    if args.merge:
        for other in args.merge:
            extra = previous_cells(other, settings)
            if not extra:
                parser.error(f"benchmarks/results/{other}.json has no cells of these settings")
            cells.update(extra)
        write(args.name, table_rows(cells, args.runs), dict(settings, cells=cells))
        return
    for dynamics in args.dynamics.split(","):
        for n in (int(v) for v in args.segments.split(",")):
            robot = rodocp.load_robot(f"tendon_{n}seg", dynamics=dynamics)
            sim = Simulator(robot, dt=0.01)
            base = ramp_hold_median(sim, 250, args.seed)
            cell = {"ramp_hold_ms_median": 1e3 * base, "kinds": {}}
            for kind in progress_bar(kinds, desc=f"{n} seg, {dynamics}", unit="kind"):
                c = run_cell(sim, kind, args.runs, args.steps, args.seed)
                c["mean_over_ramp"] = c["step_ms_mean"] / (1e3 * base)
                c["p99_over_ramp"] = c["step_ms_p99"] / (1e3 * base)
                cell["kinds"][kind] = c
                print(f"{n} seg, {dynamics:5s}, {kind:14s}: failed {c['failed_runs']}/{args.runs}; "
                      f"step median {c['step_ms_median']:.2f} ms, mean {c['step_ms_mean']:.2f} "
                      f"({c['mean_over_ramp']:.1f}x ramp {1e3 * base:.2f} ms), p99 "
                      f"{c['step_ms_p99']:.1f} ({c['p99_over_ramp']:.1f}x), max "
                      f"{c['step_ms_max']:.1f} ms; Newton {c['newton_iterations_mean']:.1f}, "
                      f"Jacobians {c['jacobians_mean']:.2f} per step; tension continuation on "
                      f"{c['continuation_steps']} steps, sub-steps on {c['substep_steps']}",
                      flush=True)
            cells[f"{n}seg_{dynamics}"] = cell
            # after every robot: an interrupted battery keeps what it measured
            write(args.name, table_rows(cells, args.runs), dict(settings, cells=cells))


def previous_cells(name: str, settings: dict) -> dict:
    """Cells of an earlier battery with the same settings (other robots or dynamics), kept."""
    path = FOLDER / f"{name}.json"
    if not path.is_file():
        return {}
    figures = json.loads(path.read_text()).get("figures", {})
    if any(figures.get(k) != v for k, v in settings.items()):
        return {}
    return figures.get("cells", {})


def table_rows(cells: dict, runs: int) -> list[dict]:
    """Two performance-table rows per robot and dynamics: failures and the worst step costs."""
    rows = []
    for key in sorted(cells, key=lambda k: (k.split("_")[1], int(k.split("seg")[0]))):
        n, dynamics = key.split("seg_")
        ks = cells[key]["kinds"].values()
        base = cells[key]["ramp_hold_ms_median"]
        failed = sum(c["failed_runs"] for c in ks)
        worst_mean = max(c["mean_over_ramp"] for c in ks)
        worst_p99 = max(c["p99_over_ramp"] for c in ks)
        rows.append(row(f"hostile inputs, {n}-segment, {dynamics} dynamics: failed runs",
                        f"{failed} of {runs * len(ks)}",
                        f"0 ({'met' if failed == 0 else 'MISSED'})"))
        rows.append(row(f"hostile inputs, {n}-segment, {dynamics} dynamics: worst kind's "
                        "mean / p99 step over the ramp-and-hold median",
                        f"{worst_mean:.1f}× / {worst_p99:.1f}× (ramp-and-hold {base:.2f} ms)",
                        f"≤ {MEAN_TARGET:g}× / ≤ {P99_TARGET:g}× "
                        f"({verdict(worst_mean, MEAN_TARGET)} / {verdict(worst_p99, P99_TARGET)})"))
    return rows


if __name__ == "__main__":
    main()
