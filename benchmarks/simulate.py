"""Benchmark: CPU time per 10 ms step and real-time factor of the dynamic simulator.

Run:  python benchmarks/simulate.py [--steps 250] [--seeds 3]

Ramp-and-hold inputs (the paper's training data) on the 1- and 5-segment paper robots.
Targets (issue #3): 5-segment <= 2 ms/step (>= 5x real time), 1-segment <= 0.2 ms/step
(>= 50x real time), on one core. Prints medians over steps and seeds.
"""

from __future__ import annotations

import argparse
import os
import platform

import numpy as np
from _results import row, verdict, write

import rodocp
from rodocp.data import RampHoldSchedule
from rodocp.sim import Simulator

TARGET_MS = {1: 0.2, 5: 2.0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=250)
    parser.add_argument("--seeds", type=int, default=3)
    args = parser.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}")
    rows, figures = [], {}
    for n in (1, 5):
        robot = rodocp.load_robot(f"tendon_{n}seg")
        sim = Simulator(robot, dt=0.01)
        times, iters, jacs = [], [], []
        for seed in range(args.seeds):
            schedule = RampHoldSchedule(robot.num_tendons, seed=seed)
            sim.reset()
            for k in range(args.steps):
                sim.step(schedule.tension(k))
                st = sim.last_stats
                times.append(st.seconds)
                iters.append(st.iterations)
                jacs.append(st.jacobian_evaluations)
        ms = 1e3 * float(np.median(times))
        target = TARGET_MS[n]
        print(f"{n}-segment ({robot.num_nodes - 1} nodes, "
              f"{sim.problem.num_unknowns} shooting unknowns): {ms:.2f} ms/step median "
              f"(mean {1e3 * np.mean(times):.2f}), real-time factor {10.0 / ms:.1f}x; "
              f"target <= {target} ms ({'met' if ms <= target else 'MISSED'}); "
              f"Newton iterations {np.mean(iters):.2f}/step, Jacobians {np.mean(jacs):.2f}/step")
        figures[f"{n}seg"] = {"ms_per_step_median": ms, "ms_per_step_mean": 1e3 * np.mean(times),
                              "newton_iterations_mean": float(np.mean(iters)),
                              "jacobians_mean": float(np.mean(jacs))}
        rows.append(row(f"dynamics, {n}-segment, per 10 ms step (full physics, ramp-and-hold)",
                        f"{ms:.2f} ms ({10.0 / ms:.1f}× real time)",
                        f"≤ {target:g} ms ({verdict(ms, target)})"))
    write("simulate", rows, figures)


if __name__ == "__main__":
    main()
