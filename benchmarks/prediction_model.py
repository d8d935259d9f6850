"""Benchmark: reduced prediction models for the real-time NMPC (issue #29, item 3).

A real-time iteration's preparation is one rollout of its prediction model with input
sensitivities; a coarser model (fewer spatial steps per segment) or a longer time step makes it
cheaper. This measures what a candidate costs in accuracy and what it saves in time:

* **accuracy**: from ``--samples`` seeded starts (the static equilibrium at tensions U(0, 8) N),
  every model is driven by the same seeded inputs (piecewise constant over 0.04 s, moves
  U(−1, 1) N per tendon, clipped to [0, 8] N) for ``--horizon`` s. At the horizon the 10 points
  per segment are compared against the RTI's model (5 nodes/segment, 0.02 s) and against the
  plant (the full 100-node rod at 0.01 s), as RMS over the points, mm. "Motion" errors compare the
  displacement from the start, which is what the NMPC's output-disturbance feedback leaves
  (it removes the model's static offset at the start).
* **cost**: the median wall time of one rollout over the horizon with the sensitivities to the
  NMPC's default input blocks (:func:`~rodocp.control.nmpc.nmpc_blocks`), from every sample's
  start: what the preparation spends on the model.

    python benchmarks/prediction_model.py [--segments 2,3] [--nodes 2,3,5] [--dts 0.02,0.04]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _results import row, write

import rodocp
from rodocp.control import Measurement
from rodocp.control.nmpc import nmpc_blocks
from rodocp.control.prediction import RodPrediction, coarse_robot
from rodocp.rod.statics import StaticsError
from rodocp.sim import SimulationError

INPUT_PERIOD = 0.04
"""The inputs' hold period, s: a multiple of every candidate's step, so all see the same input."""
REFERENCE = (5, 0.02)
"""The RTI's prediction model (nodes per segment, step in s)."""
U_MAX = 8.0
POINTS_PER_SEGMENT = 10


def inputs(seed: int, m: int, moves: int) -> tuple[np.ndarray, np.ndarray]:
    """Seeded start tensions (m,) and the held inputs over the horizon (moves, m)."""
    rng = np.random.default_rng([seed, 29])
    u0 = rng.uniform(0.0, U_MAX, m)
    u = np.clip(u0 + np.cumsum(rng.uniform(-1.0, 1.0, (moves, m)), axis=0), 0.0, U_MAX)
    return u0, u


def response(sim: rodocp.Simulator, u0: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, ...]:
    """Points (P, 3) at the start and at the end of ``u`` (held INPUT_PERIOD each)."""
    sim.reset(u0)
    start = Measurement.from_shape(sim.shape, POINTS_PER_SEGMENT).points
    per_move = int(round(INPUT_PERIOD / sim.dt))
    for tensions in u:
        for _ in range(per_move):
            sim.step(tensions)
    return start, Measurement.from_shape(sim.shape, POINTS_PER_SEGMENT).points


def rms_mm(a: np.ndarray, b: np.ndarray) -> float:
    return 1e3 * float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=-1))))


def errors(model: list, reference: list, truth: list) -> dict:
    """Median errors at the horizon over the samples both the model and the reference
    completed (``model`` and ``reference``: (start, end) points per sample, None if it failed)."""
    ok = [i for i in range(len(truth)) if model[i] is not None and reference[i] is not None]

    def median(values) -> float:
        return float(np.median(list(values))) if ok else float("nan")

    def motion(pair):
        return pair[1] - pair[0]

    return {"failed_samples": len(truth) - len(ok),
            "vs_plant_mm": median(rms_mm(model[i][1], truth[i][1]) for i in ok),
            "motion_vs_plant_mm": median(rms_mm(motion(model[i]), motion(truth[i])) for i in ok),
            "motion_vs_reference_mm": median(rms_mm(motion(model[i]), motion(reference[i]))
                                             for i in ok)}


def describe(fig: dict, horizon: float, samples: int) -> str:
    """The performance table's text of one candidate."""
    cost = f"rollout with sensitivities {fig['rollout_ms']:.1f} ms"
    if fig["failed_samples"] == samples:
        return f"the model failed on all {samples} samples; {cost}"
    return (f"motion error at {horizon:g} s: {fig['motion_vs_reference_mm']:.2f} mm vs the "
            f"RTI's model, {fig['motion_vs_plant_mm']:.2f} mm vs the plant; {cost}"
            + (f"; failed on {fig['failed_samples']} of {samples} samples"
               if fig["failed_samples"] else ""))


def rollout_ms(robot, nodes: int, dt: float, horizon: float, starts: list[np.ndarray]) -> float:
    """Median wall time of a rollout with sensitivities to the default blocks, ms."""
    steps = int(round(horizon / dt))
    blocks = nmpc_blocks(steps)
    pred = RodPrediction(coarse_robot(robot, nodes), dt,
                         [b for b, n in enumerate(blocks) for _ in range(n)])
    times = []
    for u0 in starts:
        try:
            pred.sim.reset(u0)
        except StaticsError:  # counted in the accuracy's failed samples
            continue
        state = pred.sim.save_state()
        V = np.tile(u0, len(blocks))
        for _ in range(3):
            t0 = time.perf_counter()
            pred.rollout(state, V)
            times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times)) if times else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--segments", default="2,3")
    parser.add_argument("--nodes", default="2,3,5")
    parser.add_argument("--dts", default="0.02,0.04")
    parser.add_argument("--samples", type=int, default=8)
    parser.add_argument("--horizon", type=float, default=0.48, help="s (a multiple of 0.04)")
    parser.add_argument("--dynamics", choices=("full", "paper"), default="full")
    args = parser.parse_args()
    moves = int(round(args.horizon / INPUT_PERIOD))
    if moves < 1 or abs(moves * INPUT_PERIOD - args.horizon) > 1e-9:
        parser.error(f"--horizon must be a positive multiple of {INPUT_PERIOD} s")
    candidates = [(int(n), float(dt)) for n in args.nodes.split(",") for dt in args.dts.split(",")]
    if REFERENCE not in candidates:
        candidates.append(REFERENCE)
    rows, figures = [], {}
    for segments in (int(s) for s in args.segments.split(",")):
        robot = rodocp.load_robot(f"tendon_{segments}seg", dynamics=args.dynamics)
        plant = rodocp.Simulator(robot, dt=0.01)
        sims = {c: rodocp.Simulator(coarse_robot(robot, c[0]), dt=c[1]) for c in candidates}
        samples = [inputs(seed, robot.num_tendons, moves) for seed in range(args.samples)]
        ends = {c: [] for c in candidates}
        truth = []
        for u0, u in samples:
            truth.append(response(plant, u0, u))
            for c, sim in sims.items():
                try:
                    ends[c].append(response(sim, u0, u))
                except (SimulationError, StaticsError):  # the model cannot follow
                    ends[c].append(None)
        for c in candidates:
            fig = {"nodes_per_segment": c[0], "dt": c[1],
                   **errors(ends[c], ends[REFERENCE], truth),
                   "rollout_ms": rollout_ms(robot, c[0], c[1], args.horizon,
                                            [s[0] for s in samples[:3]])}
            figures[f"{segments}seg_{c[0]}nodes_dt{c[1]:g}"] = fig
            what = (f"{segments} seg, prediction model {c[0]} nodes/segment, {c[1]:g} s step "
                    f"({args.dynamics})")
            measured = describe(fig, args.horizon, args.samples)
            print(f"{what}: {measured}", flush=True)
            rows.append(row(what, measured))
    write(f"prediction_model_{args.dynamics}", rows, figures)


if __name__ == "__main__":
    main()
