"""Benchmark: the step time of code compiled for this CPU (``-march=native``) against code
compiled for the compiler's portable baseline (no ``-march``), in one run.

Run:  python benchmarks/cflags.py [--segments 1,3] [--dynamics full] [--steps 250] [--repeats 5]

Both builds of each robot's step are loaded into one process and timed alternately on the same
ramp-and-hold trajectory (seed 0), so the machine's load hits both alike; the figure is the
median over the repeats of each build's median step time, and their ratio. Issue #35 asks to
choose between keying the compile cache by the CPU (native code) and building for a portable
baseline, on these figures. Writes ``benchmarks/results/cflags.json``.
"""

from __future__ import annotations

import argparse

import numpy as np
from _results import row, write
from robustness import ramp_hold_median

import rodocp
import rodocp.compile as compile_module
from rodocp.sim import Simulator

BUILDS = {"native": ("-march=native",), "portable": ()}


def simulator(robot: rodocp.Robot, march: tuple[str, ...]) -> Simulator:
    """A simulator whose compiled step was built with ``march`` (its own cache entry)."""
    saved = compile_module.CFLAGS
    compile_module.CFLAGS = (*compile_module.BASE_CFLAGS, *march)
    try:
        return Simulator(robot, dt=0.01)
    finally:
        compile_module.CFLAGS = saved


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--segments", default="1,3")
    parser.add_argument("--dynamics", default="full")
    parser.add_argument("--steps", type=int, default=250)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    figures, rows = {}, []
    for dynamics in args.dynamics.split(","):
        for n in (int(v) for v in args.segments.split(",")):
            robot = rodocp.load_robot(f"tendon_{n}seg", dynamics=dynamics)
            sims = {name: simulator(robot, march) for name, march in BUILDS.items()}
            medians = {name: [] for name in BUILDS}
            for _ in range(args.repeats):  # alternately: the machine's load hits both alike
                for name, sim in sims.items():
                    medians[name].append(ramp_hold_median(sim, args.steps, seed=0))
            ms = {name: 1e3 * float(np.median(t)) for name, t in medians.items()}
            ratio = ms["portable"] / ms["native"]
            figures[f"{n}seg_{dynamics}"] = {"step_ms_median": ms, "portable_over_native": ratio}
            print(f"{n} seg, {dynamics}: native {ms['native']:.3f} ms, portable "
                  f"{ms['portable']:.3f} ms per step (portable / native {ratio:.2f})", flush=True)
            rows.append(row(f"{n}-segment {dynamics} step, portable build / -march=native",
                            f"{ratio:.2f}× ({ms['portable']:.2f} / {ms['native']:.2f} ms)"))
    write("cflags", rows, dict(vars(args), cells=figures))


if __name__ == "__main__":
    main()
