"""Reference values of robots of one topology with drawn parameters, from a rodocp checkout: for
the test that the compiled functions, parametric in the robot's parameters, give the numbers of
the code that compiled each robot's parameters in (tests/test_parameters.py, issue #27).

Run:  python tools/parameter_reference.py CHECKOUT OUT.json
      (CHECKOUT: a source tree of rodocp, e.g. a ``git worktree`` of an earlier commit)

For every draw (seeded) it records the static shape of fixed tensions, ten steps of both rod
dynamics, and the step Jacobian ∂F/∂x (the sensitivity Newton and the NMPC use) at the last
state.
"""

import argparse
import json
import sys

import numpy as np


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkout", help="a source tree of rodocp (its rodocp is imported)")
    p.add_argument("out", help="the reference JSON to write")
    return p


if __name__ == "__main__":
    ARGS = parser().parse_args()
    sys.path.insert(0, ARGS.checkout)  # the checkout's rodocp, not the installed one

import rodocp  # noqa: E402
from rodocp import Material, Robot, Segment, Tendon  # noqa: E402

DRAWS = 3
TENSIONS = (1.5, 0.0, 0.4, 0.8, 0.0, 1.2, 0.6)


def drawn_robot(seed: int) -> Robot:
    """A 2-segment robot (straight, helical and base-routed tendons, gravity, tip load, drag)
    whose every physical parameter is drawn from ``seed``; the topology never changes."""
    rng = np.random.default_rng([27, seed])

    def material() -> Material:
        return Material(youngs_modulus=float(rng.uniform(40e9, 220e9)),
                        poisson_ratio=float(rng.uniform(0.25, 0.45)),
                        density=float(rng.uniform(4000, 9000)),
                        radius=float(rng.uniform(0.8e-3, 1.4e-3)),
                        bending_damping=float(rng.uniform(1e-4, 1e-3)))

    def offset() -> float:
        return float(rng.uniform(0.006, 0.012))

    first = Segment(length=float(rng.uniform(0.3, 0.6)), nodes=12, material=material(), tendons=(
        Tendon(offset(), float(rng.uniform(-10, 10))),
        Tendon(offset(), float(rng.uniform(110, 130))),
        Tendon(offset(), float(rng.uniform(230, 250))),
        Tendon(offset(), float(rng.uniform(0, 360)), routing="helical",
               turns_per_meter=float(rng.uniform(0.2, 1.0)))))
    second = Segment(length=float(rng.uniform(0.2, 0.5)), nodes=10, material=material(),
                     tendons=(Tendon(offset(), float(rng.uniform(50, 70))),
                              Tendon(offset(), float(rng.uniform(170, 190))),
                              Tendon(offset(), float(rng.uniform(280, 300)), span="base")))
    return Robot(segments=(first, second), name=f"drawn_{seed}",
                 gravity=tuple(float(g) for g in rng.normal(0.0, 3.0, 3)),
                 tip_force=tuple(float(f) for f in rng.normal(0.0, 0.05, 3)),
                 tip_moment=tuple(float(m) for m in rng.normal(0.0, 0.002, 3)),
                 air_drag=float(rng.uniform(0.0, 0.5)))


def reference(robot: Robot) -> dict:
    """The numbers the test compares: statics, ten steps of each dynamics, ∂F/∂x."""
    out = {"statics": rodocp.solve_statics(robot, TENSIONS).positions.tolist()}
    for dynamics in ("full", "paper"):
        sim = rodocp.Simulator(robot.with_dynamics(dynamics), dt=0.01)
        sim.reset()
        for k in range(10):
            before = sim.save_state()  # the last step solves x with this state's history
            sim.step(np.asarray(TENSIONS) * min(1.0, (k + 1) / 5))
        x, hist = sim.save_state()["x"], np.asarray(before["hist"])
        J = sim.residual_jacobian(x, np.asarray(TENSIONS), hist, sim.bdf.c0)
        out[dynamics] = {"positions": sim.positions.tolist(), "x": x.tolist(),
                         "hist": hist.tolist(), "jacobian": J.tolist()}
    return out


def main() -> None:
    print(f"rodocp from {rodocp.__file__}", flush=True)
    out = {str(seed): reference(drawn_robot(seed)) for seed in range(DRAWS)}
    with open(ARGS.out, "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
