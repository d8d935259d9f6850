"""Benchmark: CPU time per 10 ms step and real-time factor of the dynamic simulator.

Run:  python benchmarks/simulate.py [--steps 250] [--seeds 3] [--segments 1,5]
                                    [--baseline CHECKOUT]

Ramp-and-hold inputs (the paper's training data) on the 1- and 5-segment paper robots, both
rod dynamics. Targets (issue #3): full physics, 5-segment <= 2 ms/step (>= 5x real time),
1-segment <= 0.2 ms/step (>= 50x real time), on one core. Prints medians over steps and seeds.

``--baseline CHECKOUT`` (a source tree of an earlier rodocp, e.g. a ``git worktree``) times
the same trajectories with that code in a subprocess, robot by robot beside this code's, and
reports the ratio new / baseline: this shared machine's speed varies by up to 2x from day to
day, so a speed-up is only measured against old code in the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform

import numpy as np
from _results import measured_elsewhere, row, verdict, write

TARGET_MS = {1: 0.2, 5: 2.0}
ROBOTS = [(1, "full"), (5, "full"), (1, "paper"), (5, "paper")]


def measure(n: int, dynamics: str, steps: int, seeds: int) -> dict:
    """Median and mean ms per step, Newton iterations and Jacobians of ramp-and-hold runs."""
    import rodocp
    from rodocp.data import RampHoldSchedule
    from rodocp.sim import Simulator

    robot = rodocp.load_robot(f"tendon_{n}seg", dynamics=dynamics)
    sim = Simulator(robot, dt=0.01)
    times, iters, jacs = [], [], []
    for seed in range(seeds):
        schedule = RampHoldSchedule(robot.num_tendons, seed=seed)
        sim.reset()
        for k in range(steps):
            sim.step(schedule.tension(k))
            st = sim.last_stats
            times.append(st.seconds)
            iters.append(st.iterations)
            jacs.append(st.jacobian_evaluations)
    return {"ms_per_step_median": 1e3 * float(np.median(times)),
            "ms_per_step_mean": 1e3 * float(np.mean(times)),
            "newton_iterations_mean": float(np.mean(iters)),
            "jacobians_mean": float(np.mean(jacs)), "unknowns": sim.problem.num_unknowns,
            "nodes": robot.num_nodes - 1}


def measure_baseline(checkout: str, n: int, dynamics: str, steps: int, seeds: int) -> dict:
    """:func:`measure` with the rodocp of ``checkout`` (a subprocess, its source first)."""
    return measured_elsewhere(__file__, f"{n},{dynamics}", "--steps", steps, "--seeds", seeds,
                              checkout=checkout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=250)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--baseline", help="source tree of an earlier rodocp to compare with")
    parser.add_argument("--segments", default="1,5", help="robots to time, e.g. 1,5")
    parser.add_argument("--name", default="simulate", help="results file name")
    parser.add_argument("--measure", help=argparse.SUPPRESS)  # N,DYNAMICS: print JSON, exit
    args = parser.parse_args()
    if args.measure:
        n, dynamics = args.measure.split(",")
        print(json.dumps(measure(int(n), dynamics, args.steps, args.seeds)))
        return
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}")
    rows, figures = [], {}
    wanted = {int(v) for v in args.segments.split(",")}
    for n, dynamics in [(n, d) for n, d in ROBOTS if n in wanted]:
        base = (measure_baseline(args.baseline, n, dynamics, args.steps, args.seeds)
                if args.baseline else None)
        r = measure(n, dynamics, args.steps, args.seeds)
        ms = r["ms_per_step_median"]
        key = f"{n}seg" if dynamics == "full" else f"{n}seg_paper"
        figures[key] = dict(r, baseline=base)
        text = (f"{n}-segment, {dynamics} ({r['nodes']} nodes, {r['unknowns']} shooting "
                f"unknowns): {ms:.2f} ms/step median (mean {r['ms_per_step_mean']:.2f}), "
                f"real-time factor {10.0 / ms:.1f}x; Newton iterations "
                f"{r['newton_iterations_mean']:.2f}/step, Jacobians {r['jacobians_mean']:.2f}/step")
        measured = f"{ms:.2f} ms ({10.0 / ms:.1f}× real time)"
        if base:
            ratio = ms / base["ms_per_step_median"]
            figures[key]["ratio_to_baseline"] = ratio
            text += (f"; baseline {base['ms_per_step_median']:.2f} ms "
                     f"({base['newton_iterations_mean']:.2f} iterations): ratio {ratio:.2f}")
            measured += f"; {ratio:.2f}× the baseline's {base['ms_per_step_median']:.2f} ms"
        if dynamics == "full":
            target = TARGET_MS[n]
            text += f"; target <= {target} ms ({verdict(ms, target)})"
            target_text = f"≤ {target:g} ms ({verdict(ms, target)})"
        else:
            target_text = None
        print(text, flush=True)
        rows.append(row(f"dynamics, {n}-segment, per 10 ms step ({dynamics} dynamics, "
                        "ramp-and-hold)", measured, target_text))
    if args.baseline:
        figures["baseline"] = os.path.abspath(args.baseline)
    write(args.name, rows, figures)


if __name__ == "__main__":
    main()
