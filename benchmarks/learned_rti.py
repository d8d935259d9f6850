"""Benchmark: the real-time iteration on a learned strain model, preparation and feedback.

Runs closed loops of ``--steps`` steps on the full-physics robot to ``--targets`` seeded
tuning targets with :class:`rodocp.learned.StrainRTI` (the comparison's settings) on a fitted
strain model (``StrainModel.save``; e.g. the ``*.strain.npz`` that ``rodocp compare`` caches
beside its data) and prints the median and p99 of both phases over all re-plans, and of the
strain fit of a measured frame (part of the feedback at a re-plan). Target (issue #37):
preparation p99 ≤ 20 ms, feedback ≤ 2 ms, at the 0.02 s re-plan period.

    python benchmarks/learned_rti.py --robot tendon_1seg --model MODEL.strain.npz
"""

from __future__ import annotations

import argparse

import numpy as np
from _results import row, verdict, write

import rodocp
from rodocp.compare.controllers import STRAIN_RTI_SETTINGS
from rodocp.control import random_target, run_closed_loop
from rodocp.learned import StrainModel, StrainRTI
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
    args = parser.parse_args()
    if len(args.robot) != len(args.model):
        parser.error("give one --model per --robot")
    print(f"{'robot':12s} {'preparation median / p99':>26s} {'feedback median / p99':>24s} "
          f"{'strain fit median':>18s}")
    figures, rows = {}, []
    for name, path in zip(args.robot, args.model, strict=True):
        robot = rodocp.load_robot(name)
        rti = StrainRTI(StrainModel.load(path), **STRAIN_RTI_SETTINGS)
        prep, fb, fit = [], [], []
        for seed in range(args.targets):
            target = random_target(robot, seed, stream=Stream.TUNING_TARGETS)
            run_closed_loop(robot, rti, target, args.steps)
            prep += rti.preparation_seconds[1:]  # the first re-plan includes one-time set-up
            fb += rti.feedback_seconds[1:]
            fit += rti.observe_seconds[1:]
        p, f, o = (1e3 * np.asarray(x) for x in (prep, fb, fit))
        fig = {"preparation_ms_median": float(np.median(p)),
               "preparation_ms_p99": float(np.percentile(p, 99)),
               "feedback_ms_median": float(np.median(f)),
               "feedback_ms_p99": float(np.percentile(f, 99)),
               "strain_fit_ms_median": float(np.median(o)), "replans": int(p.size)}
        figures[robot.name] = fig
        print(f"{robot.name:12s} {fig['preparation_ms_median']:11.2f} / "
              f"{fig['preparation_ms_p99']:6.2f} ms {fig['feedback_ms_median']:10.2f} / "
              f"{fig['feedback_ms_p99']:6.2f} ms {fig['strain_fit_ms_median']:15.2f} ms")
        rows.append(row(f"RTI on the learned strain model, {robot.name}: preparation p99, "
                        f"feedback median", f"{fig['preparation_ms_p99']:.1f} ms, "
                        f"{fig['feedback_ms_median']:.2f} ms",
                        f"≤ 20 ms ({verdict(fig['preparation_ms_p99'], 20.0)}), ≤ 2 ms "
                        f"({verdict(fig['feedback_ms_median'], 2.0)})"))
    print("target: preparation p99 ≤ 20 ms, feedback ≤ 2 ms")
    write("learned_rti", rows, figures)


if __name__ == "__main__":
    main()
