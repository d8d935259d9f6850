"""Benchmark: Koopman linear-MPC solve time per step (CasADi Opti('conic') + OSQP, warm-started).

For each robot with a fitted model (``<data>/models/koopman_<N>seg_delta_on_ls.npz``, the
projected Δu least-squares model every study fits and shares), runs closed loops of
``--steps`` steps (the study's 200) to ``--targets`` seeded targets and prints the median and
p99 of the controller's solve time, the QP size, and the closed-loop real-time factor
(simulated time / wall time of simulation and control; median and lowest over the targets).
Target (issue #6): 5 segments median ≤ 1 ms, p99 ≤ 5 ms; closed loop ≥ 2× real time.

    python benchmarks/mpc.py --data DATA [--dynamics paper] [--segments 1,2,3,4,5]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from _results import row, verdict, write

import rodocp
from rodocp.control import LinearMPC, random_target, run_closed_loop
from rodocp.koopman import KoopmanModel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", default="data")
    parser.add_argument("--segments", default="1,2,3,4,5")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--targets", type=int, default=3)
    parser.add_argument("--solver", default="osqp")
    parser.add_argument("--dynamics", choices=tuple(rodocp.DYNAMICS), default="full")
    args = parser.parse_args()
    print(f"{'robot':12s} {'QP vars':>7s} {'median':>9s} {'p99':>9s} "
          f"{'closed loop median (lowest)':>28s}")
    medians, p99s, figures = [], [], {}
    for n in (int(s) for s in args.segments.split(",")):
        path = Path(args.data) / "models" / f"koopman_{n}seg_delta_on_ls.npz"
        if not path.is_file():
            print(f"tendon_{n}seg: no model at {path}, skipped")
            continue
        robot = rodocp.load_robot(f"tendon_{n}seg", dynamics=args.dynamics)
        mpc = LinearMPC(KoopmanModel.load(path), q="identity", solver=args.solver)
        t, rt = [], []
        for seed in range(1000, 1000 + args.targets):
            res = run_closed_loop(robot, mpc, random_target(robot, seed), args.steps)
            t.append(res.solve_seconds[1:] * 1e3)  # the first call includes one-time set-up
            rt.append(res.real_time_factor)
        t = np.concatenate(t)
        print(f"tendon_{n}seg  {len(mpc.blocks) * mpc.num_inputs:7d} {np.median(t):7.2f}ms "
              f"{np.percentile(t, 99):7.2f}ms {np.median(rt):19.2f}× ({min(rt):.2f}×)")
        figures[f"{n}seg"] = {"qp_variables": len(mpc.blocks) * mpc.num_inputs,
                              "solve_ms_median": float(np.median(t)),
                              "solve_ms_p99": float(np.percentile(t, 99)),
                              "real_time_factor_median": float(np.median(rt)),
                              "real_time_factor_lowest": float(min(rt))}
        medians.append(f"{np.median(t):.2f}")
        p99s.append(f"{np.percentile(t, 99):.2f}")
    print("target (5 segments): median ≤ 1 ms, p99 ≤ 5 ms; closed loop ≥ 2× real time")
    if figures:
        robots = "/".join(k.removesuffix("seg") for k in figures)
        five = figures.get("5seg")
        rows = [row(f"linear MPC solve, median / p99 ({robots} segments; {args.dynamics} "
                    "dynamics)", f"{' / '.join(medians)} ms; p99 {' / '.join(p99s)} ms",
                    None if five is None else
                    f"5 segments ≤ 1 ms / ≤ 5 ms ({verdict(five['solve_ms_median'], 1.0)} / "
                    f"{verdict(five['solve_ms_p99'], 5.0)})")]
        write(f"mpc_{args.dynamics}", rows, figures)


if __name__ == "__main__":
    main()
