"""Benchmark: the simulator on hostile but admissible inputs (0 ≤ u ≤ u_max, any jump).

Run:  python benchmarks/robustness.py [--segments 1,2,3,4,5] [--dynamics full,paper]
                                      [--runs 20] [--steps 100]

Input kinds, each run seeded with [seed, kind, run] (``--seed``, default 0):

``random``, ``bang-bang``, ``step-hold``, ``shape-to-shape`` and ``segment-max``
(:func:`rodocp.data.hostile_inputs`).

For every robot, dynamics and kind it reports the failed runs (SimulationError), the accepted
steps whose residual at the applied tensions exceeds the solver's acceptance (1000× its
tolerance, in Newton's scaled norm: a wrong step), the step time (median, p99, max) against the
same robot's ramp-and-hold median measured in the same run, Newton iterations and Jacobians
per step, and the steps that needed the retry or sub-steps. Targets (issues #26, #35): no
failure and no wrong step anywhere; hostile mean ≤ 5× and p99 ≤ 20× the ramp-and-hold median.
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
from rodocp.provenance import code_version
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


def accepted_residual(sim: Simulator, before: dict, u: np.ndarray) -> float:
    """The accepted step's residual at the applied tensions ``u`` (:meth:`Simulator.step_residual`).

    The simulator before issue #35 (run from a worktree, to compare in one run) records no
    solved history: its BDF-α steps are checked with the history they started from, its
    sub-stepped steps (which end at ``u``) are not checked (NaN)."""
    if hasattr(sim, "step_residual"):
        return sim.step_residual(u)
    if sim.last_stats.substeps:
        return float("nan")
    x = sim.save_state()["x"]
    F = sim._residual(x, u, before["hist"], sim.bdf.c0)[0].ravel()
    return float(np.max(np.abs(F) / sim._row_scales(x)[0]))


def run_cell(sim: Simulator, kind: str, runs: int, steps: int, seed: int) -> dict:
    """Every run of one input kind on one simulator: failures, wrong steps, step times, effort."""
    times, iters, jacs, failures, wrong = [], [], [], [], []
    retried = substepped = continued = unchecked = 0
    limit = 1e3 * sim.newton.tol
    for run in range(runs):
        rng = np.random.default_rng([seed, KINDS.index(kind), run])
        start, tensions = hostile_inputs(kind, sim.robot, rng, steps, U_MAX)
        sim.reset(start)
        for k, u in enumerate(tensions):
            before = sim.save_state()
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
            # the simulator before #35: continuation_stages (1 the retry, more the continuation)
            stages = getattr(st, "continuation_stages", None)
            retried += bool(st.retried) if stages is None else stages > 0
            continued += stages is not None and stages > 1 and st.substeps == 0
            substepped += st.substeps > 0
            residual = accepted_residual(sim, before, u)
            unchecked += bool(np.isnan(residual))
            if residual > limit:
                wrong.append({"run": run, "step": k, "residual": residual,
                              "substeps": st.substeps})
    t = np.asarray(times) if times else np.full(1, np.nan)
    cell = {"runs": runs, "steps": steps, "failed_runs": len(failures), "failures": failures,
            "steps_taken": len(times), "wrong_steps": len(wrong), "wrong": wrong,
            "unchecked_steps": unchecked, "step_ms_mean": 1e3 * float(np.mean(t)),
            "step_ms_median": 1e3 * float(np.median(t)),
            "step_ms_p99": 1e3 * float(np.percentile(t, 99)), "step_ms_max": 1e3 * float(t.max()),
            "newton_iterations_mean": float(np.mean(iters)) if iters else None,
            "jacobians_mean": float(np.mean(jacs)) if jacs else None,
            "retried_steps": retried, "substep_steps": substepped}
    if hasattr(sim, "_tension_continuation"):
        cell["continuation_steps"] = continued
    return cell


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
          f"python {platform.python_version()}, rodocp {code_version()}")
    settings = {"seed": args.seed, "u_max": U_MAX, "dt": 0.01, "runs": args.runs,
                "steps": args.steps, "seeding": "numpy default_rng([seed, kind index, run])",
                "segment-max": "one or two tendons of one segment"}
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
                print(f"{n} seg, {dynamics:5s}, {kind:14s}: failed {c['failed_runs']}/{args.runs}, "
                      f"wrong steps {c['wrong_steps']} ({c['unchecked_steps']} unchecked); "
                      f"step median {c['step_ms_median']:.2f} ms, mean {c['step_ms_mean']:.2f} "
                      f"({c['mean_over_ramp']:.1f}x ramp {1e3 * base:.2f} ms), p99 "
                      f"{c['step_ms_p99']:.1f} ({c['p99_over_ramp']:.1f}x), max "
                      f"{c['step_ms_max']:.1f} ms; Newton {c['newton_iterations_mean']:.1f}, "
                      f"Jacobians {c['jacobians_mean']:.2f} per step; retried {c['retried_steps']} "
                      f"steps, sub-steps on {c['substep_steps']}"
                      + (f", continuation accepted {c['continuation_steps']}"
                         if "continuation_steps" in c else ""),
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
        wrong = sum(c["wrong_steps"] for c in ks)
        rows.append(row(f"hostile inputs, {n}-segment, {dynamics} dynamics: failed runs",
                        f"{failed} of {runs * len(ks)}",
                        f"0 ({'met' if failed == 0 else 'MISSED'})"))
        rows.append(row(f"hostile inputs, {n}-segment, {dynamics} dynamics: accepted steps "
                        "whose residual at the applied tensions exceeds the solver's acceptance",
                        f"{wrong} of {sum(c['steps_taken'] for c in ks)}",
                        f"0 ({'met' if wrong == 0 else 'MISSED'})"))
        rows.append(row(f"hostile inputs, {n}-segment, {dynamics} dynamics: worst kind's "
                        "mean / p99 step over the ramp-and-hold median",
                        f"{worst_mean:.1f}× / {worst_p99:.1f}× (ramp-and-hold {base:.2f} ms)",
                        f"≤ {MEAN_TARGET:g}× / ≤ {P99_TARGET:g}× "
                        f"({verdict(worst_mean, MEAN_TARGET)} / {verdict(worst_p99, P99_TARGET)})"))
    return rows


if __name__ == "__main__":
    main()
