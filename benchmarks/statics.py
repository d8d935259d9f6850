"""Benchmark: statics solve times (cold and warm-started) and compile/start-up times.

Run:  python benchmarks/statics.py [--repeats 50]

Targets (issue #2): 5-segment warm-started solve <= 5 ms, 1-segment <= 0.5 ms,
cached start-up <= 1 s. Prints medians (this machine is shared and noisy).
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time

import numpy as np
from _results import row, verdict, write

import rodocp
from rodocp.rod.statics import StaticsSolver

TARGETS_MS = {1: 0.5, 5: 5.0}


def bench_robot(n: int, repeats: int, cache: str) -> dict:
    robot = rodocp.load_robot(f"tendon_{n}seg")
    os.environ["RODOCP_CACHE"] = cache
    t0 = time.perf_counter()
    StaticsSolver(robot)
    compile_cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    solver = StaticsSolver(robot)
    startup_cached = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    cold, warm, warm_iters, public = [], [], [], []
    for _ in range(repeats):
        tau = rng.uniform(0, 8, robot.num_tendons)
        t0 = time.perf_counter()
        shape = solver.solve(tau)
        cold.append(time.perf_counter() - t0)
        # warm start: the next sample of a smooth tension trajectory (10 ms of a 40-step ramp)
        tau2 = np.clip(tau + rng.uniform(-0.2, 0.2, tau.size), 0, 8)
        t0 = time.perf_counter()
        solver.solve(tau2, initial_guess=shape)
        warm.append(time.perf_counter() - t0)
        warm_iters.append(solver.last_result.iterations)
        # the same warm start through the public function (its solver cache, argument checks)
        rodocp.solve_statics(robot, tau)
        t0 = time.perf_counter()
        rodocp.solve_statics(robot, tau2, initial_guess=shape)
        public.append(time.perf_counter() - t0)
    return {
        "segments": n,
        "compile_cold_s": compile_cold,
        "startup_cached_s": startup_cached,
        "cold_ms": 1e3 * float(np.median(cold)),
        "warm_ms": 1e3 * float(np.median(warm)),
        "warm_iterations": float(np.median(warm_iters)),
        "warm_public_ms": 1e3 * float(np.median(public)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=50)
    args = parser.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}")
    rows, figures = [], {}
    with tempfile.TemporaryDirectory() as cache:
        for n in (1, 5):
            r = bench_robot(n, args.repeats, cache)
            figures[f"{n}seg"] = r
            rows.append(row(f"statics, {n}-segment, warm start", f"{r['warm_ms']:.2f} ms",
                            f"≤ {TARGETS_MS[n]:g} ms ({verdict(r['warm_ms'], TARGETS_MS[n])})"))
            ratio = r["warm_public_ms"] / r["warm_ms"]
            rows.append(row(f"statics, {n}-segment, warm start through rodocp.solve_statics",
                            f"{r['warm_public_ms']:.2f} ms ({ratio:.2f}× the solver's)",
                            f"≤ 1.5× ({verdict(ratio, 1.5)})"))
            rows.append(row(f"statics, {n}-segment, cold start", f"{r['cold_ms']:.1f} ms"))
            rows.append(row(f"statics, {n}-segment: compile (empty cache) / cached start-up",
                            f"{r['compile_cold_s']:.1f} s / {1e3 * r['startup_cached_s']:.0f} ms",
                            f"— / ≤ 1 s ({verdict(r['startup_cached_s'], 1.0)})"))
            target = TARGETS_MS[n]
            print(f"{n}-segment: warm {r['warm_ms']:.3f} ms (target <= {target} ms, "
                  f"{'met' if r['warm_ms'] <= target else 'MISSED'}; median "
                  f"{r['warm_iterations']:.0f} Newton iterations; through solve_statics "
                  f"{r['warm_public_ms']:.3f} ms), cold {r['cold_ms']:.2f} ms, "
                  f"compile {r['compile_cold_s']:.1f} s, cached start-up "
                  f"{r['startup_cached_s'] * 1e3:.1f} ms (target <= 1000 ms, "
                  f"{'met' if r['startup_cached_s'] <= 1 else 'MISSED'})")
    write("statics", rows, figures)


if __name__ == "__main__":
    main()
