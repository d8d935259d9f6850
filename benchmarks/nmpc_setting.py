"""Benchmark: which NMPC setting users meet first (issue #29, item 4).

``rodocp demo`` and ``rodocp control MODEL --controller nmpc`` run the real-time iteration; it
must be at least as accurate as the IPOPT NMPC the demo ran before (5 nodes/segment, capped at
0.5 s per re-plan). On the demo's robot and dynamics, for targets ``--seeds`` (the demo's is
seed 0), 200 steps each: the final RMS shape error (mean over the last 20 steps), the time per
re-plan and the wall time of the closed loop, for

* ``ipopt``: ``NonlinearMPC(nodes_per_segment=5, max_seconds=0.5)``, the demo's old setting;
* ``rti``: ``RealTimeNMPC(nodes_per_segment=5)``, the exact real-time iteration;
* ``rti-refresh3``: the same with the sensitivities refreshed every 3 re-plans, the demo's.

    python benchmarks/nmpc_setting.py [--model tendon_2seg] [--seeds 0,1,2,3,4]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _results import row, write

import rodocp
from rodocp.control import NonlinearMPC, RealTimeNMPC, random_target, run_closed_loop

SETTINGS = {
    "ipopt": lambda robot: NonlinearMPC(robot, nodes_per_segment=5, max_seconds=0.5),
    "rti": lambda robot: RealTimeNMPC(robot, nodes_per_segment=5),
    "rti-refresh3": lambda robot: RealTimeNMPC(robot, nodes_per_segment=5, refresh=3),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", default="tendon_2seg")
    parser.add_argument("--dynamics", choices=("full", "paper"), default="full")
    parser.add_argument("--seeds", default="0,1,2,3,4")
    parser.add_argument("--steps", type=int, default=200)
    args = parser.parse_args()
    robot = rodocp.load_robot(args.model, dynamics=args.dynamics)
    sim = rodocp.Simulator(robot, dt=0.01)
    seeds = [int(s) for s in args.seeds.split(",")]
    runs = {name: [] for name in SETTINGS}
    for seed in seeds:
        target = random_target(robot, seed)
        for name, make in SETTINGS.items():
            controller = make(robot)
            t0 = time.perf_counter()
            res = run_closed_loop(robot, controller, target, args.steps, simulator=sim)
            s = res.summary()
            runs[name].append({"seed": seed, "wall_seconds": time.perf_counter() - t0,
                               "final_rms_mm": s["final_rms_mm"], "final_mse": s["final_mse"],
                               "solve_ms_median": s["solve_ms_median"]})
            print(f"target {seed}, {name}: final RMS {s['final_rms_mm']:.2f} mm, "
                  f"{s['solve_ms_median']:.0f} ms per re-plan, "
                  f"{runs[name][-1]['wall_seconds']:.1f} s", flush=True)
    rows, figures = [], {"model": args.model, "dynamics": args.dynamics, "runs": runs}
    ipopt = np.median([r["final_rms_mm"] for r in runs["ipopt"]])
    for name, rs in runs.items():
        rms = [r["final_rms_mm"] for r in rs]
        med = float(np.median(rms))
        figures[name] = {"final_rms_mm_median": med, "demo_target_final_rms_mm": rms[0],
                         "solve_ms_median": float(np.median([r["solve_ms_median"] for r in rs])),
                         "wall_seconds_median": float(np.median([r["wall_seconds"]
                                                                 for r in rs]))}
        rows.append(row(f"{args.model} ({args.dynamics}), NMPC {name}, targets {args.seeds}",
                        f"final RMS median {med:.2f} mm (target {seeds[0]}: {rms[0]:.2f} mm), "
                        f"{figures[name]['solve_ms_median']:.0f} ms per re-plan",
                        None if name == "ipopt" else
                        f"≤ the IPOPT NMPC's ({'met' if med <= ipopt else 'MISSED'})"))
    write("nmpc_setting", rows, figures)


if __name__ == "__main__":
    main()
