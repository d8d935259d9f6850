"""Benchmark: wall time of trajectory collection, and scaling from 1 to 2 workers.

Run:  python benchmarks/collect.py [--trajectories 20] [--models tendon_1seg tendon_5seg]
          [--dynamics full|paper]

Times a reduced collection (default 20 × 250) with 1 and 2 local workers and extrapolates to
the paper's 480 × 250 set. Targets (issue #4): the 5-segment set in <= 10 min on 2 cores, the
1-segment set in <= 1 min (the paper's dynamics: the 5-segment set in <= 10 min, issue #19).
The full sets are made with `rodocp collect` (see README). Writes the figures to
benchmarks/results/collect_<dynamics>.json as well.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

from _results import row, verdict, write

import rodocp
import rodocp.sim
from rodocp.collect import CollectionSettings, collect

TARGET_MIN = {"tendon_1seg": 1.0, "tendon_5seg": 10.0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trajectories", type=int, default=20)
    parser.add_argument("--models", nargs="+", default=["tendon_1seg", "tendon_5seg"])
    parser.add_argument("--dynamics", choices=("full", "paper"), default="full")
    args = parser.parse_args()
    rows, figures = [], {}
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}")
    for name in args.models:
        robot = rodocp.load_robot(name, dynamics=args.dynamics)
        rodocp.sim.Simulator(robot)  # compile (or load) once, outside the timing
        walls = {}
        for workers in (1, 2):
            with tempfile.TemporaryDirectory() as tmp:
                settings = CollectionSettings(trajectories=args.trajectories, seed=0)
                t0 = time.perf_counter()
                collect(robot, Path(tmp) / "d.zarr", settings, workers=workers, progress=False)
                walls[workers] = time.perf_counter() - t0
        full = walls[2] * 480 / args.trajectories / 60
        target = TARGET_MIN.get(name)
        note = "" if target is None else (
            f" (target <= {target:g} min, {'met' if full <= target else 'MISSED'})")
        print(f"{name}: {args.trajectories} x 250 steps: 1 worker {walls[1]:.1f} s, 2 workers "
              f"{walls[2]:.1f} s (speed-up {walls[1] / walls[2]:.2f}x); 480 x 250 on 2 workers "
              f"~ {full:.1f} min{note}")
        figures[name] = {"trajectories": args.trajectories, "wall_s_1_worker": walls[1],
                         "wall_s_2_workers": walls[2], "full_set_min_2_workers": full}
        rows.append(row(f"collection 480 × 250, {name.removeprefix('tendon_')}, 2 workers, "
                        f"{args.dynamics} dynamics (extrapolated from {args.trajectories})",
                        f"{full:.1f} min (speed-up {walls[1] / walls[2]:.2f}× over 1 worker)",
                        None if target is None else f"≤ {target:g} min ({verdict(full, target)})"))
    write(f"collect_{args.dynamics}", rows, figures)


if __name__ == "__main__":
    main()
