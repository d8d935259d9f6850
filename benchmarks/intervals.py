"""Benchmark: what the full physics' 4 shooting intervals per segment cost on smooth inputs.

Run:  python benchmarks/intervals.py [--segments 1,3] [--steps 250] [--seeds 2]

The Simulator uses 4 intervals per segment on the full physics (``default_intervals``): with 2,
17 of 20 bang-bang runs on 3 segments failed (``benchmarks/robustness.py``). The solution is
the same either way (the RK4 grid is the nodes'); this measures the price on ramp-and-hold
inputs, both layouts in one run, and the largest difference of the node positions.
Writes ``benchmarks/results/intervals.json``.
"""

from __future__ import annotations

import argparse

import numpy as np
from _results import row, write

import rodocp
from rodocp.data import RampHoldSchedule
from rodocp.sim import Simulator


def ramp_hold(robot, intervals: int, steps: int, seeds: int) -> tuple[float, float, np.ndarray]:
    """Median ms per step, mean Newton iterations, and the final node positions."""
    sim = Simulator(robot, dt=0.01, intervals_per_segment=intervals)
    times, iterations = [], []
    for seed in range(seeds):
        schedule = RampHoldSchedule(robot.num_tendons, seed=seed)
        sim.reset()
        for k in range(steps):
            sim.advance(schedule.tension(k))
            times.append(sim.last_stats.seconds)
            iterations.append(sim.last_stats.iterations)
    return 1e3 * float(np.median(times)), float(np.mean(iterations)), sim.positions.copy()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--segments", default="1,3")
    parser.add_argument("--steps", type=int, default=250)
    parser.add_argument("--seeds", type=int, default=2)
    args = parser.parse_args()
    rows, figures = [], {}
    for n in (int(s) for s in args.segments.split(",")):
        robot = rodocp.load_robot(f"tendon_{n}seg", dynamics="full")
        two = ramp_hold(robot, 2, args.steps, args.seeds)
        four = ramp_hold(robot, 4, args.steps, args.seeds)
        ratio = four[0] / two[0]
        difference = float(np.max(np.abs(four[2] - two[2])))
        figures[f"{n}seg_full"] = {"ms_per_step_median": {"2": two[0], "4": four[0]},
                                   "newton_iterations_mean": {"2": two[1], "4": four[1]},
                                   "ratio": ratio, "max_position_difference_m": difference}
        rows.append(row(f"full physics, {n}-segment ramp-and-hold: 4 / 2 shooting intervals "
                        "per segment", f"{ratio:.2f}× ({four[0]:.2f} vs {two[0]:.2f} ms; "
                        f"positions equal to {difference:.0e} m)"))
        print(f"{rows[-1]['what']}: {rows[-1]['measured']}", flush=True)
    write("intervals", rows, figures)


if __name__ == "__main__":
    main()
