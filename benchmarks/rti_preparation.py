"""Benchmark: the preparation of ``rodocp compare``'s ``nmpc`` (the refresh-3 real-time
iteration) in closed loop, and where its work goes, against an earlier checkout in the same run.

For each robot, closed loops of ``--steps`` plant steps (ideal scenario: the plant is the
nominal robot, exact sensor) towards tuning targets 0, 1, … (``Stream.TUNING_TARGETS``). Per
robot: the median and p99 preparation time over all re-plans, the rollouts (a re-plan rolls
out again when its first rollout fails), the compiled calls per re-plan (step Jacobians,
residuals, tangents) and the final RMS of every target. The call counts do not
depend on the machine's load; the times do (they are only compared within one run).

The forward sensitivities' directions per refresh, against a multiple-shooting (lifted)
RTI's: single shooting propagates m tension directions per input block that a step depends
on; multiple shooting needs every stage's sensitivity to its own state, nz = 2 · AUX ·
(stage points) directions per step, plus m.

    python benchmarks/rti_preparation.py [--segments 1,2,3] [--targets 3] [--steps 100]
                                         [--baseline CHECKOUT]

``--baseline CHECKOUT`` (a source tree of an earlier rodocp, e.g. a ``git worktree``) runs the
same closed loops with that code in a subprocess, robot by robot beside this code's. Target
(issue #46): on 3 segments, ≤ 0.5× the median preparation of the code before. Writes
``benchmarks/results/rti_preparation.json``.
"""

from __future__ import annotations

import argparse
import collections
import json
import time

import numpy as np
from _results import measured_elsewhere, row, write

COUNTED = ("residual", "residual_jacobian", "residual_tangent", "output_tangent")
"""The compiled functions whose calls are counted."""


def measure(segments: int, targets: int, steps: int) -> dict:
    """The preparation's figures on this checkout's code (see the module docstring)."""
    import rodocp
    from rodocp._buffered import BufferedFunction
    from rodocp.compare.controllers import RTI_MULTI_SETTINGS
    from rodocp.control import RealTimeNMPC, random_target, run_closed_loop
    from rodocp.random_streams import Stream
    from rodocp.rod.model import AUX

    calls: collections.Counter = collections.Counter()
    evaluate = BufferedFunction._evaluate

    def counted(self):
        calls[self.function.name()] += 1
        return evaluate(self)

    BufferedFunction._evaluate = counted
    robot = rodocp.load_robot(f"tendon_{segments}seg")
    prep, finals, rollouts, replans = [], [], 0, 0
    t0 = time.perf_counter()
    for seed in range(targets):
        rti = RealTimeNMPC(robot, **RTI_MULTI_SETTINGS)
        res = run_closed_loop(robot, rti, random_target(robot, seed,
                                                        stream=Stream.TUNING_TARGETS), steps)
        prep.extend(res.preparation_seconds * 1e3)
        finals.append(1e3 * float(np.sqrt(res.mse[-1])))
        rollouts += rti.rollouts
        replans += res.replans
    BufferedFunction._evaluate = evaluate
    pred = rti.prediction
    na = AUX * pred.sim.problem.num_hist
    blocks = np.asarray(pred.block_of_step)
    single = int(pred.m * np.sum(blocks + 1))
    return {"preparation_ms_median": float(np.median(prep)),
            "preparation_ms_p99": float(np.percentile(prep, 99)),
            "replans": replans, "rollouts": rollouts,
            "calls_per_replan": {k: calls[k] / replans for k in COUNTED},
            "final_rms_mm": finals, "seconds": time.perf_counter() - t0,
            "directions_per_refresh": {"single_shooting": single,
                                       "multiple_shooting": int(pred.horizon * (2 * na + pred.m))}}


def measure_baseline(checkout: str, segments: int, targets: int, steps: int) -> dict:
    """:func:`measure` with the rodocp of ``checkout`` (a subprocess, its source first)."""
    return measured_elsewhere(__file__, segments, "--targets", targets, "--steps", steps,
                              checkout=checkout)


def describe(fig: dict) -> str:
    calls = fig["calls_per_replan"]
    return (f"preparation {fig['preparation_ms_median']:.0f} ms median, p99 "
            f"{fig['preparation_ms_p99']:.0f} ms; per re-plan {calls['residual_jacobian']:.0f} "
            f"step Jacobians, {calls['residual']:.0f} residuals, "
            f"{calls['residual_tangent'] + calls['output_tangent']:.0f} tangent calls; "
            f"{fig['rollouts']} rollouts in {fig['replans']} re-plans")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--segments", default="1,2,3")
    parser.add_argument("--targets", type=int, default=3)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--baseline", help="source tree of an earlier rodocp to compare with")
    parser.add_argument("--measure", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        print(json.dumps(measure(args.measure, args.targets, args.steps)))
        return
    rows, figures = [], {}
    for n in (int(s) for s in args.segments.split(",")):
        new = measure(n, args.targets, args.steps)
        base = (measure_baseline(args.baseline, n, args.targets, args.steps)
                if args.baseline else None)
        figures[f"{n}seg"] = dict(new, baseline=base)
        text = describe(new)
        if base:
            ratio = new["preparation_ms_median"] / base["preparation_ms_median"]
            figures[f"{n}seg"]["ratio_to_baseline"] = ratio
            text += f"; {ratio:.2f}× the baseline's median (baseline: {describe(base)})"
        d = new["directions_per_refresh"]
        text += (f"; sensitivity directions per refresh: {d['single_shooting']} (single "
                 f"shooting), {d['multiple_shooting']} (multiple shooting)")
        target = "≤ 0.5× the baseline's median" if n == 3 and base else None
        rows.append(row(f"refresh-3 RTI, {n} segment(s), {args.targets} tuning targets × "
                        f"{args.steps} steps", text, target))
        print(f"{rows[-1]['what']}: {text}; final RMS {new['final_rms_mm']}"
              + (f" (baseline {base['final_rms_mm']})" if base else ""), flush=True)
    if args.baseline:
        figures["baseline"] = "a checkout of an earlier commit (--baseline)"
    write("rti_preparation", rows, figures)


if __name__ == "__main__":
    main()
