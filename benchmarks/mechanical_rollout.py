"""Benchmark: one rollout with sensitivities of the mechanical strain model over the strain
RTI's horizon (25 steps of 0.02 s, two model steps each), the largest part of its preparation.

Run:  python benchmarks/mechanical_rollout.py [--segments 1,2,3] [--repeats 30]
                                              [--baseline CHECKOUT]

The model's numbers do not change the time (diagonal stiffness and damping, a random B, no
gravity; compiled kinematics and ∂T/∂z). ``--baseline CHECKOUT`` (a source tree of an earlier
rodocp, e.g. a ``git worktree``) times the same rollouts with that code in a subprocess, robot
by robot beside this code's: a speed-up is only measured against old code in the same run.
Target (issue #47): the strain RTI's preparation p99 ≤ 20 ms, of which this rollout is the
largest part. Writes ``benchmarks/results/mechanical_rollout.json``.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from _results import measured_elsewhere, row, write

BLOCKS = (1, 1, 1, 1, 1, 5, 5, 5, 5)
"""The strain RTI's input blocks (25 prediction steps)."""


def measure(segments: int, repeats: int) -> dict:
    """Median and p99 ms of one rollout with sensitivities, on this checkout's code."""
    from rodocp.learned import StrainKinematics
    from rodocp.learned.mechanics import MechanicalStrainModel

    rng = np.random.default_rng(segments)
    kin = StrainKinematics(segments, 10)
    nz, m = kin.nz, 3 * segments
    model = MechanicalStrainModel(kin, np.ones(segments), np.diag(rng.uniform(0.0, 0.02, nz)),
                                  np.diag(rng.uniform(0.5, 3.0, nz)),
                                  rng.normal(0.0, 0.05, (nz, m)), np.zeros(nz), np.zeros(3),
                                  0.01)
    pred = model.prediction(0.02, [b for b, n in enumerate(BLOCKS) for _ in range(n)])
    z = model.steady_strain(np.full(m, 1.0))
    state = {"x": np.concatenate([z, z])}
    V = np.full(pred.nv, 1.5)
    for _ in range(3):  # compiled code loaded, buffers warm
        pred.rollout(state, V)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        pred.rollout(state, V)
        times.append(time.perf_counter() - t0)
    return {"ms_median": 1e3 * float(np.median(times)),
            "ms_p99": 1e3 * float(np.percentile(times, 99)), "strains": nz,
            "model_steps": pred.horizon * pred.sim.substeps}


def measure_baseline(checkout: str, segments: int, repeats: int) -> dict:
    """:func:`measure` with the rodocp of ``checkout`` (a subprocess, its source first)."""
    return measured_elsewhere(__file__, segments, "--repeats", repeats, checkout=checkout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--segments", default="1,2,3")
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--baseline", help="source tree of an earlier rodocp to compare with")
    parser.add_argument("--measure", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        print(json.dumps(measure(args.measure, args.repeats)))
        return
    rows, figures = [], {}
    for n in (int(s) for s in args.segments.split(",")):
        new = measure(n, args.repeats)
        base = measure_baseline(args.baseline, n, args.repeats) if args.baseline else None
        figures[f"{n}seg"] = dict(new, baseline=base)
        text = f"{new['ms_median']:.2f} ms median, p99 {new['ms_p99']:.2f} ms"
        if base:
            ratio = new["ms_median"] / base["ms_median"]
            figures[f"{n}seg"]["ratio_to_baseline"] = ratio
            text += f"; {ratio:.2f}× the baseline's {base['ms_median']:.2f} ms"
        rows.append(row(f"mechanical strain model, {n} segment(s) ({new['strains']} strains): "
                        f"one rollout with sensitivities, {new['model_steps']} model steps",
                        text, "part of the preparation's p99 ≤ 20 ms"))
        print(f"{rows[-1]['what']}: {text}", flush=True)
    if args.baseline:
        figures["baseline"] = "a checkout of an earlier commit (--baseline)"
    write("mechanical_rollout", rows, figures)


if __name__ == "__main__":
    main()
