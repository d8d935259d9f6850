"""Benchmark: nonlinear MPC time per re-plan, IPOPT and real-time iteration, and where the
real-time iteration's preparation time goes.

For each robot, one closed loop of ``--steps`` plant steps (re-planning every 0.02 s) to a
tuning target (seed 1000, disjoint from the studies'), with the prediction model at
``--nodes`` spatial steps per segment.

* IPOPT (``NonlinearMPC``): median and p99 of the solve time per re-plan, rollouts per solve.
* RTI (``RealTimeNMPC``, its QP by OSQP, or by qpOASES as ``rti-qpoases``): preparation,
  feedback and total time per re-plan, and the preparation split into the model's Newton
  steps, the tangent (sensitivity) evaluations, the exact step Jacobians and the rest (numpy,
  Python). Targets (issue #20): 1–2 segments total ≤ 10 ms, 3 segments ≤ 20 ms median and
  ≤ 40 ms p99, feedback ≤ 2 ms.

    python benchmarks/nmpc.py [--segments 1,2,3] [--nodes 5] [--horizons 25] [--schemes ipopt,rti]
"""

from __future__ import annotations

import argparse
import collections
import functools
import time

import numpy as np
from _results import row, verdict, write

import rodocp
from rodocp.control import NonlinearMPC, RealTimeNMPC, random_target, run_closed_loop

QP_NAMES = {"osqp": "OSQP", "qpoases": "qpOASES"}
RTI_TARGET_MS = {1: (10.0, None), 2: (10.0, None), 3: (20.0, 40.0)}
FEEDBACK_TARGET_MS = 2.0
HORIZON = 25  # NonlinearMPC's default: rows and keys name the horizon only when it differs


def timed(obj, name: str, totals: collections.Counter, label: str) -> None:
    """Wrap ``obj.name`` so that its wall time adds to ``totals[label]``."""
    function = getattr(obj, name)

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            totals[label] += time.perf_counter() - t0

    setattr(obj, name, wrapper)


def setting(nodes: int, horizon: int) -> str:
    """The prediction model's description in a row (the horizon when not the default)."""
    return f"{nodes} nodes/segment" + ("" if horizon == HORIZON else f", horizon {horizon}")


def bench_ipopt(robot, nodes: int, steps: int, horizon: int) -> tuple[dict, dict]:
    nmpc = NonlinearMPC(robot, nodes_per_segment=nodes, horizon=horizon)
    res = run_closed_loop(robot, nmpc, random_target(robot, 1000), steps)
    solves = np.asarray(nmpc.solve_seconds) * 1e3
    fig = {"variables": nmpc.prediction.nv, "solve_ms_median": float(np.median(solves)),
           "solve_ms_p99": float(np.percentile(solves, 99)),
           "rollouts_per_solve": nmpc.rollouts / max(len(solves), 1),
           "reduction": float(res.reduction), "real_time_factor": res.real_time_factor}
    print(f"{robot.name} IPOPT, {setting(nodes, horizon)}: solve {fig['solve_ms_median']:.0f} ms "
          f"median, {fig['solve_ms_p99']:.0f} ms p99, {fig['rollouts_per_solve']:.1f} "
          f"rollouts/solve, reduction {res.reduction:.3g}, {res.real_time_factor:.3f}× real "
          "time", flush=True)
    n = robot.num_segments
    return fig, row(f"NMPC (IPOPT) per re-plan, {n} segment{'s' * (n > 1)}, "
                    f"{setting(nodes, horizon)}, {steps} steps, target seed 1000",
                    f"median {fig['solve_ms_median']:.0f} ms, p99 {fig['solve_ms_p99']:.0f} ms")


def bench_rti(robot, nodes: int, steps: int, horizon: int, qp: str = "osqp"
              ) -> tuple[dict, dict]:
    rti = RealTimeNMPC(robot, nodes_per_segment=nodes, horizon=horizon, solver=qp)
    name = "RTI" if qp == "osqp" else f"RTI, {QP_NAMES[qp]} QP"
    pred = rti.prediction
    parts: collections.Counter = collections.Counter()
    timed(pred.sim, "advance", parts, "newton")  # the rollout's steps and the model's own
    timed(pred, "_residual_tangent", parts, "tangents")
    timed(pred, "_output_tangent", parts, "tangents")
    timed(pred.sim, "residual_jacobian", parts, "exact_jacobian")
    res = run_closed_loop(robot, rti, random_target(robot, 1000), steps)
    prep, feed = res.preparation_seconds * 1e3, res.feedback_seconds * 1e3
    total = prep + feed
    replans = len(prep)
    split = {k: 1e3 * parts[k] / replans for k in ("newton", "tangents", "exact_jacobian")}
    split["other"] = float(np.mean(prep)) - sum(split.values())
    fig = {"variables": pred.nv, "total_ms_median": float(np.median(total)),
           "total_ms_p99": float(np.percentile(total, 99)),
           "preparation_ms_median": float(np.median(prep)),
           "preparation_ms_p99": float(np.percentile(prep, 99)),
           "feedback_ms_median": float(np.median(feed)),
           "feedback_ms_p99": float(np.percentile(feed, 99)),
           "preparation_ms_mean_split": split, "reduction": float(res.reduction),
           "real_time_factor": res.real_time_factor}
    print(f"{robot.name} {name}, {setting(nodes, horizon)}: total {fig['total_ms_median']:.1f} ms "
          f"median ({fig['total_ms_p99']:.1f} p99) = preparation "
          f"{fig['preparation_ms_median']:.1f} + feedback {fig['feedback_ms_median']:.2f} ms; "
          "preparation (mean) " + ", ".join(f"{k} {v:.1f}" for k, v in split.items())
          + f" ms; reduction {res.reduction:.3g}, {res.real_time_factor:.3f}× real time",
          flush=True)
    n = robot.num_segments
    median_target, p99_target = RTI_TARGET_MS.get(n, (None, None))
    target = None
    if median_target is not None:
        target = f"≤ {median_target:g} ms ({verdict(fig['total_ms_median'], median_target)})"
        if p99_target is not None:
            target += f", p99 ≤ {p99_target:g} ms ({verdict(fig['total_ms_p99'], p99_target)})"
        target += (f"; feedback ≤ {FEEDBACK_TARGET_MS:g} ms "
                   f"({verdict(fig['feedback_ms_median'], FEEDBACK_TARGET_MS)})")
    return fig, row(
        f"NMPC ({name}) per re-plan, {n} segment{'s' * (n > 1)}, {setting(nodes, horizon)}, "
        f"{steps} steps, target seed 1000",
        f"total {fig['total_ms_median']:.1f} ms (p99 {fig['total_ms_p99']:.1f}) = preparation "
        f"{fig['preparation_ms_median']:.1f} + feedback {fig['feedback_ms_median']:.2f} ms; "
        "preparation: " + ", ".join(f"{k.replace('_', ' ')} {v:.1f}" for k, v in split.items())
        + " ms", target)


def bench_rti_parallel(robot, nodes: int, steps: int, horizon: int, qp: str = "osqp",
                       refresh: int = 1) -> tuple[dict, dict]:
    """The RTI with its preparation in a worker process (rodocp.control.rti_parallel): the
    worker's preparation, the control thread's time per re-plan (feedback plus any wait), the
    late preparations and whether the closed loop keeps up with simulated time."""
    from rodocp.control.rti_parallel import ParallelRTI

    rti = ParallelRTI(robot, nodes_per_segment=nodes, horizon=horizon, solver=qp,
                      refresh=refresh)
    try:
        res = run_closed_loop(robot, rti, random_target(robot, 1000), steps)
    finally:
        rti.close()
    prep, feed = res.preparation_seconds * 1e3, res.feedback_seconds * 1e3
    wait = np.asarray(rti.wait_seconds) * 1e3
    fig = {"variables": rti.prediction.nv, "refresh": refresh,
           "preparation_ms_median": float(np.median(prep)),
           "preparation_ms_p99": float(np.percentile(prep, 99)),
           "feedback_ms_median": float(np.median(feed)),
           "feedback_ms_p99": float(np.percentile(feed, 99)),
           "wait_ms_median": float(np.median(wait)), "late": int(rti.late),
           "replans": int(prep.size), "reduction": float(res.reduction),
           "real_time_factor": res.real_time_factor}
    n = robot.num_segments
    name = f"RTI, preparation on the 2nd core, refresh {refresh}" + (
        "" if qp == "osqp" else f", {QP_NAMES[qp]} QP")
    print(f"{robot.name} {name}, {setting(nodes, horizon)}: preparation "
          f"{fig['preparation_ms_median']:.1f} ms (p99 {fig['preparation_ms_p99']:.1f}), "
          f"control thread {fig['feedback_ms_median']:.2f} ms (p99 {fig['feedback_ms_p99']:.1f}), "
          f"late {rti.late}/{prep.size}, reduction {res.reduction:.3g}, "
          f"{res.real_time_factor:.3f}× real time", flush=True)
    target = (f"preparation p99 ≤ 20 ms ({verdict(fig['preparation_ms_p99'], 20.0)}); "
              f"feedback ≤ {FEEDBACK_TARGET_MS:g} ms "
              f"({verdict(fig['feedback_ms_median'], FEEDBACK_TARGET_MS)})")
    return fig, row(
        f"NMPC ({name}) per re-plan, {n} segment{'s' * (n > 1)}, {setting(nodes, horizon)}, "
        f"{steps} steps, target seed 1000",
        f"preparation {fig['preparation_ms_median']:.1f} ms (p99 "
        f"{fig['preparation_ms_p99']:.1f}); control thread {fig['feedback_ms_median']:.2f} ms "
        f"(p99 {fig['feedback_ms_p99']:.1f}); late {rti.late} of {prep.size}; "
        f"{res.real_time_factor:.2f}× real time", target)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--segments", default="1,2")
    parser.add_argument("--nodes", default="5")
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--horizons", default=str(HORIZON), help="prediction steps, e.g. 15,25")
    parser.add_argument("--schemes", default="ipopt,rti",
                        help="ipopt, rti (OSQP), rti-qpoases, rti-parallel and/or "
                             "rti-parallel-qpoases, separated by commas")
    parser.add_argument("--refresh", type=int, default=1,
                        help="sensitivity refresh period of the rti-parallel scheme")
    parser.add_argument("--dynamics", choices=("full", "paper"), default="full",
                        help="the plant's and the prediction model's rod dynamics")
    parser.add_argument("--name", default="nmpc",
                        help="results file benchmarks/results/NAME.json (a sweep: another name)")
    args = parser.parse_args()
    benches = {"ipopt": bench_ipopt, "rti": bench_rti,
               "rti-qpoases": functools.partial(bench_rti, qp="qpoases"),
               "rti-parallel": functools.partial(bench_rti_parallel, refresh=args.refresh),
               "rti-parallel-qpoases": functools.partial(bench_rti_parallel, qp="qpoases",
                                                         refresh=args.refresh)}
    schemes = args.schemes.split(",")
    unknown = set(schemes) - set(benches)
    if unknown:
        parser.error(f"unknown schemes {sorted(unknown)}; known: {', '.join(benches)}")
    rows, figures = [], {}
    for n in (int(s) for s in args.segments.split(",")):
        robot = rodocp.load_robot(f"tendon_{n}seg", dynamics=args.dynamics)
        for nodes in (int(s) for s in args.nodes.split(",")):
            for horizon in (int(s) for s in args.horizons.split(",")):
                for scheme in schemes:
                    fig, line = benches[scheme](robot, nodes, args.steps, horizon)
                    key = (f"{scheme}_{n}seg_{nodes}nodes" + (f"_H{horizon}" * (horizon != HORIZON))
                           + ("_paper" * (args.dynamics == "paper"))
                           + (f"_refresh{args.refresh}" * ("parallel" in scheme)))
                    figures[key] = fig
                    if args.dynamics == "paper":
                        line = dict(line, what=f"{line['what']}, the paper's dynamics")
                    rows.append(line)
    write(args.name, rows, figures)


if __name__ == "__main__":
    main()
