"""Benchmark: the calibration's Jacobian from the compiled sensitivities against forward
differences, both in one run, on the realistic scenario's true robot 0 (0.5 mm noise).

Run:  python benchmarks/calibration.py [--segments 1,3] [--trajectories 6] [--steps 100]

Per robot: the median seconds of one Jacobian of the training windows each way (forward
differences: one simulation of the windows per parameter; sensitivities: one pass), the
largest difference between the two Jacobians relative to the largest entry, and a whole
:func:`rodocp.calibrate.calibrate` each way (seconds, Jacobians, and the largest relative
difference of the fitted parameters). Target: the sensitivity Jacobian ≥ 3× faster than the
differences on 3 segments. Writes ``benchmarks/results/calibration.json``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from functools import partial
from pathlib import Path

import numpy as np
from _results import row, verdict, write

import rodocp
from rodocp.calibrate import (
    DEFAULT_PARAMETERS,
    CalibrationSettings,
    _differences,
    _jacobian,
    _names,
    _residual_at,
    calibrate,
)
from rodocp.collect import CollectionSettings, collect
from rodocp.control.scenario import scenario
from rodocp.dataset import TrajectoryDataset

SPEEDUP_TARGET = 3.0
"""The sensitivity Jacobian against forward differences on 3 segments, at least."""


def timed(f, repeats: int, *args) -> tuple[float, object]:
    """Median seconds of ``repeats`` calls of ``f(*args)``, and its last result."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = f(*args)
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--segments", default="1,3")
    parser.add_argument("--trajectories", type=int, default=6)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    world = scenario("realistic", 0)
    rows, figures = [], {}
    for n in (int(s) for s in args.segments.split(",")):
        nominal = rodocp.load_robot(f"tendon_{n}seg", dynamics="full")
        true = world.true_robot(nominal)
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "true.zarr"
            collect(true, path, CollectionSettings(
                trajectories=args.trajectories + 1, steps=args.steps, seed=11,
                noise_mm=world.noise_mm), progress=False)
            data = TrajectoryDataset(path)
            points, tensions = data.array("points"), data.array("tensions")
            names = _names(nominal, DEFAULT_PARAMETERS)
            x = np.zeros(len(names))
            window = (points[:args.trajectories], tensions[:args.trajectories], args.steps,
                      data.settings["points_per_segment"], data.settings["dt"])
            _jacobian(nominal, names, x, *window)  # compiles the sensitivities, once
            t_fd, J_fd = timed(_differences, args.repeats,
                               partial(_residual_at, nominal, names, window), x)
            t_s, (J_s, _) = timed(_jacobian, args.repeats, nominal, names, x, *window)
            gap = float(np.abs(J_s - J_fd).max() / np.abs(J_s).max())
            fits = {}
            for how in ("differences", "sensitivity"):
                settings = CalibrationSettings(trajectories=args.trajectories, held_out=1,
                                               steps=args.steps, jacobian=how)
                fits[how] = calibrate(nominal, data, settings)
        a, b = fits["differences"], fits["sensitivity"]
        speedup = t_fd / t_s
        fitted_gap = float(np.max(np.abs(a.values - b.values) / np.abs(a.values)))
        figures[f"{n}seg_full"] = {
            "parameters": len(names), "jacobian_seconds": {"differences": t_fd,
                                                           "sensitivity": t_s},
            "speedup": speedup, "max_relative_jacobian_difference": gap,
            "calibrate_seconds": {"differences": a.seconds, "sensitivity": b.seconds},
            "calibrate_jacobians": {"differences": a.jacobian_evaluations,
                                    "sensitivity": b.jacobian_evaluations},
            "calibrate_evaluations": {"differences": a.evaluations,
                                      "sensitivity": b.evaluations},
            "max_relative_fitted_difference": fitted_gap,
            "held_out_rms_mm": {"differences": a.held_out_rms_mm[1],
                                "sensitivity": b.held_out_rms_mm[1]}}
        target = f"≥ {SPEEDUP_TARGET:g}× on 3 segments" if n == 3 else None
        status = f" ({verdict(SPEEDUP_TARGET, speedup)})" if n == 3 else ""
        rows.append(row(f"calibration Jacobian, {n} segment(s), {len(names)} parameters, "
                        f"{args.trajectories} windows of {args.steps} steps: sensitivities / "
                        "forward differences",
                        f"{speedup:.1f}× ({t_s:.1f} vs {t_fd:.1f} s){status}; whole "
                        f"calibration {b.seconds:.0f} vs {a.seconds:.0f} s, fits equal to "
                        f"{fitted_gap:.0e}", target))
        print(f"{rows[-1]['what']}: {rows[-1]['measured']}; Jacobians differ by {gap:.1e} "
              "of their largest entry", flush=True)
    write("calibration", rows, figures)


if __name__ == "__main__":
    main()
