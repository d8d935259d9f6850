"""Benchmark: robots that differ only in their parameters reuse the compiled code (issue #27).

Run:  python benchmarks/parameters.py --baseline CHECKOUT [--segments 1,3] [--dynamics paper]
                                      [--cold]

For each shipped robot it measures, all in one run:

* the **set-up of an edited robot** whose topology is cached (E + 10 %, a tendon moved by
  1 mm, a tip load): ``StaticsSolver`` plus ``Simulator`` construction, in a fresh process.
  Target ≤ 2 s.
* the **step and statics times** of this code against the code that compiled the parameters
  in (``--baseline CHECKOUT``: a source tree of that rodocp, e.g. a ``git worktree`` of
  25d7163), ramp-and-hold steps and warm statics solves, medians. Target ≤ 1.1×.
* with ``--cold``, the **cold compile** (statics and dynamics, an empty cache) of this code
  and of the baseline.

Writes ``benchmarks/results/parameters.json``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

import numpy as np
from _results import measured_elsewhere, row, verdict, write

SETUP_TARGET_S, RATIO_TARGET = 2.0, 1.1


def edited(robot, edit: str):
    """The robot with one parameter edit (the variants a designer tries)."""
    from dataclasses import replace

    first = robot.segments[0]
    if edit == "youngs_modulus":
        material = replace(first.material, youngs_modulus=1.1 * first.material.youngs_modulus)
        segment = replace(first, material=material)
    elif edit == "tendon_offset":
        tendon = replace(first.tendons[0], offset=first.tendons[0].offset + 1e-3)
        segment = replace(first, tendons=(tendon, *first.tendons[1:]))
    elif edit == "tip_load":
        return replace(robot, tip_force=(0.05, 0.0, -0.1))
    else:
        raise ValueError(edit)
    return replace(robot, segments=(segment, *robot.segments[1:]))


def measure_setup(name: str, dynamics: str, edit: str) -> dict:
    """Seconds to construct the statics solver and the simulator of an edited robot."""
    import rodocp

    robot = edited(rodocp.load_robot(name, dynamics=dynamics), edit)
    t0 = time.perf_counter()
    statics = rodocp.StaticsSolver(robot)
    sim = rodocp.Simulator(robot, dt=0.01)
    return {"seconds": time.perf_counter() - t0, "statics_cached": statics.compile_info["cached"],
            "dynamics_cached": sim.compile_info["cached"]}


def measure_speed(name: str, dynamics: str, steps: int) -> dict:
    """Median ms per ramp-and-hold step and per warm statics solve (the robot's own code)."""
    import rodocp
    from rodocp.data import RampHoldSchedule

    robot = rodocp.load_robot(name, dynamics=dynamics)
    t0 = time.perf_counter()
    sim = rodocp.Simulator(robot, dt=0.01)
    setup = time.perf_counter() - t0
    schedule = RampHoldSchedule(robot.num_tendons, seed=0)
    sim.reset()
    step_ms, statics_ms, shapes = [], [], []
    for k in range(steps):
        sim.advance(schedule.tension(k))
        step_ms.append(1e3 * sim.last_stats.seconds)
    solver = rodocp.StaticsSolver(robot)
    previous = solver.solve(schedule.tension(0))
    for k in range(1, min(steps, 100)):
        t0 = time.perf_counter()
        previous = solver.solve(schedule.tension(k), initial_guess=previous)
        statics_ms.append(1e3 * (time.perf_counter() - t0))
        shapes.append(previous.tip_position.tolist())
    return {"step_ms_median": float(np.median(step_ms)),
            "statics_ms_median": float(np.median(statics_ms)), "setup_s": setup,
            "tip_last": sim.positions[-1].tolist()}


def measure_cold(name: str, dynamics: str) -> dict:
    """Seconds to build statics and dynamics from an empty compile cache."""
    import rodocp

    robot = rodocp.load_robot(name, dynamics=dynamics)
    t0 = time.perf_counter()
    rodocp.StaticsSolver(robot)
    statics = time.perf_counter() - t0
    rodocp.Simulator(robot, dt=0.01)
    return {"statics_s": statics, "dynamics_s": time.perf_counter() - t0 - statics}


def in_subprocess(what: str, args: list[str], checkout: str | None = None,
                  cache: str | None = None) -> dict:
    """Run ``measure_<what>`` in a fresh process (``checkout``'s rodocp first on the path)."""
    return measured_elsewhere(__file__, what, *args, checkout=checkout, cache=cache)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--baseline", help="source tree of the rodocp that compiled the "
                                           "parameters in")
    parser.add_argument("--segments", default="1,3")
    parser.add_argument("--dynamics", default="paper")
    parser.add_argument("--steps", type=int, default=250)
    parser.add_argument("--cold", action="store_true", help="also time cold compiles")
    parser.add_argument("--name", default="parameters", help="results file name")
    parser.add_argument("--measure", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        what, *rest = args.measure
        if what == "setup":
            print(json.dumps(measure_setup(rest[0], rest[1], rest[2])))
        elif what == "speed":
            print(json.dumps(measure_speed(rest[0], rest[1], int(rest[2]))))
        else:
            print(json.dumps(measure_cold(rest[0], rest[1])))
        return
    rows, figures = [], {}
    for n in (int(s) for s in args.segments.split(",")):
        name, dyn = f"tendon_{n}seg", args.dynamics
        fig = figures[f"{n}seg_{dyn}"] = {}
        in_subprocess("speed", [name, dyn, "1"])  # the topology compiled (or cached) first
        setups = {e: in_subprocess("setup", [name, dyn, e])
                  for e in ("youngs_modulus", "tendon_offset", "tip_load")}
        fig["edited_setup"] = setups
        worst = max(s["seconds"] for s in setups.values())
        cached = all(s["statics_cached"] and s["dynamics_cached"] for s in setups.values())
        rows.append(row(f"edited {n}-segment robot ({dyn}): set-up, statics + dynamics",
                        f"{worst:.2f} s (worst of E +10 %, tendon +1 mm, tip load; "
                        f"{'no compile' if cached else 'COMPILED'})",
                        f"≤ {SETUP_TARGET_S:g} s ({verdict(worst, SETUP_TARGET_S)})"))
        new = in_subprocess("speed", [name, dyn, str(args.steps)])
        fig["speed"] = new
        if args.baseline:
            base = in_subprocess("speed", [name, dyn, str(args.steps)], args.baseline)
            fig["speed_baseline"] = base
            for key, label in (("step_ms_median", "step"), ("statics_ms_median",
                                                             "warm statics solve")):
                ratio = new[key] / base[key]
                fig[f"{key}_ratio"] = ratio
                rows.append(row(f"{n}-segment ({dyn}): {label}, parametric / specialised code",
                                f"{ratio:.2f}× ({new[key]:.2f} vs {base[key]:.2f} ms)",
                                f"≤ {RATIO_TARGET:g}× ({verdict(ratio, RATIO_TARGET)})"))
            fig["tip_difference_m"] = float(np.max(np.abs(np.subtract(new["tip_last"],
                                                                      base["tip_last"]))))
        if args.cold:
            with tempfile.TemporaryDirectory() as a, tempfile.TemporaryDirectory() as b:
                cold = in_subprocess("cold", [name, dyn], cache=a)
                fig["cold"] = cold
                text = f"{cold['statics_s']:.0f} s + {cold['dynamics_s']:.0f} s"
                if args.baseline:
                    cold_base = in_subprocess("cold", [name, dyn], args.baseline, cache=b)
                    fig["cold_baseline"] = cold_base
                    text += (f" (specialised code: {cold_base['statics_s']:.0f} s + "
                             f"{cold_base['dynamics_s']:.0f} s)")
            rows.append(row(f"{n}-segment ({dyn}): cold compile, statics + dynamics", text))
        for r in rows[-4:]:
            print(f"{r['what']}: {r['measured']}  [target {r['target']}]", flush=True)
    write(args.name, rows, figures)


if __name__ == "__main__":
    main()
