"""Benchmark: nonlinear MPC solve time per re-plan, and where a rollout's time goes.

For each robot, one closed loop of ``--steps`` plant steps (re-planning every 0.02 s) to a
tuning target (seed 1000, disjoint from the studies'), with the prediction model at
``--nodes`` spatial steps per segment. Prints the median and p99 of the solve time per
re-plan, IPOPT iterations, rollouts per solve and the closed loop's real-time factor. There is
no target in the issues; the Koopman MPC (``benchmarks/mpc.py``) is the reference.

    python benchmarks/nmpc.py [--segments 1,2] [--nodes 5,10] [--steps 100]
"""

from __future__ import annotations

import argparse

import numpy as np
from _results import row, write

import rodocp
from rodocp.control import NonlinearMPC, random_target, run_closed_loop


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--segments", default="1,2")
    parser.add_argument("--nodes", default="5,10")
    parser.add_argument("--steps", type=int, default=100)
    args = parser.parse_args()
    print(f"{'robot':12s} {'nodes':>5s} {'variables':>9s} {'median':>9s} {'p99':>9s} "
          f"{'rollouts/solve':>14s} {'reduction':>9s} {'real time':>9s}")
    rows, figures = [], {}
    for n in (int(s) for s in args.segments.split(",")):
        robot = rodocp.load_robot(f"tendon_{n}seg")
        for nodes in (int(s) for s in args.nodes.split(",")):
            nmpc = NonlinearMPC(robot, nodes_per_segment=nodes)
            res = run_closed_loop(robot, nmpc, random_target(robot, 1000), args.steps)
            solves = np.asarray(nmpc.solve_seconds) * 1e3
            print(f"{robot.name:12s} {nodes:5d} {nmpc.prediction.nv:9d} "
                  f"{np.median(solves):7.1f}ms {np.percentile(solves, 99):7.1f}ms "
                  f"{nmpc.rollouts / max(len(solves), 1):14.1f} "
                  f"{res.reduction:9.3g} {res.real_time_factor:8.3f}×", flush=True)
            figures[f"{n}seg_{nodes}nodes"] = {
                "variables": nmpc.prediction.nv, "solve_ms_median": float(np.median(solves)),
                "solve_ms_p99": float(np.percentile(solves, 99)),
                "rollouts_per_solve": nmpc.rollouts / max(len(solves), 1),
                "reduction": float(res.reduction), "real_time_factor": res.real_time_factor}
            rows.append(row(f"NMPC (IPOPT) per re-plan, {n} segment{'s' * (n > 1)}, {nodes} "
                            f"nodes/segment, {args.steps} steps, target seed 1000",
                            f"median {np.median(solves):.0f} ms, p99 "
                            f"{np.percentile(solves, 99):.0f} ms"))
    write("nmpc", rows, figures)


if __name__ == "__main__":
    main()
