"""Benchmark: the real-time iteration on a learned strain model, preparation and feedback.

Runs closed loops of ``--steps`` steps on the full-physics robot to ``--targets`` seeded
tuning targets with :class:`rodocp.learned.StrainRTI` (the comparison's settings) on a fitted
strain model of either kind (from ``rodocp fit`` with ``--kind strain`` or ``--kind
strain-mechanical``; e.g. the ``*.strain*.npz`` that ``rodocp compare`` caches beside its
data) and prints the median and p99 of both phases over all re-plans, and of the strain fit
of a measured frame (part of the feedback at a re-plan), and the closed loops' median final
RMS error, which must not depend on the solver (the solvers solve the same QP).
Target (issues #37 and #47): preparation p99 ≤ 20 ms, feedback ≤ 2 ms, at the 0.02 s re-plan
period.

    python benchmarks/learned_rti.py --robot tendon_1seg --model MODEL.strain.npz

Each robot is timed with every QP solver of ``--solvers`` (OSQP, the comparison's, qpOASES
and DAQP).
"""

from __future__ import annotations

import argparse

import numpy as np
from _results import row, verdict, write

import rodocp
from rodocp.compare.controllers import STRAIN_RTI_SETTINGS
from rodocp.control import random_target, run_closed_loop
from rodocp.control.rti import QP_SOLVERS
from rodocp.learned import StrainRTI, load_strain_model, saved_kind
from rodocp.random_streams import Stream


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robot", action="append", required=True,
                        help="plant (shipped name or .toml); once per --model")
    parser.add_argument("--model", action="append", required=True,
                        help="a strain model (.npz) of that robot")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--targets", type=int, default=3)
    parser.add_argument("--name", default="learned_rti",
                        help="results file benchmarks/results/NAME.json (e.g. "
                             "learned_rti_mechanical for the mechanical models)")
    parser.add_argument("--solvers", default=",".join(QP_SOLVERS),
                        help="the feedback's QP solvers to time, comma-separated (the "
                             "comparison's is OSQP)")
    args = parser.parse_args()
    if len(args.robot) != len(args.model):
        parser.error("give one --model per --robot")
    solvers = [s.strip() for s in args.solvers.split(",") if s.strip()]
    if not solvers or set(solvers) - set(QP_SOLVERS):
        parser.error(f"--solvers: some of {', '.join(QP_SOLVERS)}, got {args.solvers!r}")
    print(f"{'robot, solver':22s} {'preparation median / p99':>26s} "
          f"{'feedback median / p99':>24s} {'strain fit median':>18s} {'final RMS':>10s}")
    figures, rows = {}, []
    for name, path in zip(args.robot, args.model, strict=True):
        robot = rodocp.load_robot(name)
        for solver in solvers:
            fig = _time(robot, load_strain_model(path), solver, args.targets, args.steps)
            kind = "mechanical" if saved_kind(path) == "strain-mechanical" else "linear"
            label = f"{robot.name}, {kind}, {solver}"
            figures[label] = fig
            print(f"{label:22s} {fig['preparation_ms_median']:11.2f} / "
                  f"{fig['preparation_ms_p99']:6.2f} ms {fig['feedback_ms_median']:10.2f} / "
                  f"{fig['feedback_ms_p99']:6.2f} ms {fig['strain_fit_ms_median']:15.2f} ms "
                  f"{fig['final_rms_mm_median']:7.2f} mm")
            rows.append(row(f"RTI on the learned strain model ({label}): preparation p99, "
                            f"feedback median", f"{fig['preparation_ms_p99']:.1f} ms, "
                            f"{fig['feedback_ms_median']:.2f} ms",
                            f"≤ 20 ms ({verdict(fig['preparation_ms_p99'], 20.0)}), ≤ 2 ms "
                            f"({verdict(fig['feedback_ms_median'], 2.0)})"))
    print("target: preparation p99 ≤ 20 ms, feedback ≤ 2 ms")
    write(args.name, rows, figures)


def _time(robot, model, solver: str, targets: int, steps: int) -> dict:
    """Closed loops to ``targets`` tuning targets: the phases' medians and p99, ms."""
    rti = StrainRTI(model, **dict(STRAIN_RTI_SETTINGS, solver=solver))
    prep, fb, fit, rms = [], [], [], []
    for seed in range(targets):
        result = run_closed_loop(robot, rti, random_target(robot, seed,
                                                           stream=Stream.TUNING_TARGETS), steps)
        rms.append(result.final_rms_mm())
        prep += rti.preparation_seconds[1:]  # the first re-plan includes one-time set-up
        fb += rti.feedback_seconds[1:]
        fit += rti.observe_seconds[1:]
    p, f, o = (1e3 * np.asarray(x) for x in (prep, fb, fit))
    return {"preparation_ms_median": float(np.median(p)),
            "preparation_ms_p99": float(np.percentile(p, 99)),
            "feedback_ms_median": float(np.median(f)),
            "feedback_ms_p99": float(np.percentile(f, 99)),
            "strain_fit_ms_median": float(np.median(o)), "replans": int(p.size),
            "final_rms_mm_median": float(np.median(rms)),
            "final_rms_mm": [round(float(e), 4) for e in rms]}


if __name__ == "__main__":
    main()
