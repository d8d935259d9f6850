"""Reference ramp-and-hold node positions of a rodocp checkout, for the test that the simulator's
steps do not change (tests/test_robustness.py).

Run:  python tools/ramp_hold_reference.py CHECKOUT OUT.json
      (CHECKOUT: a source tree of rodocp, e.g. a ``git worktree`` of an earlier commit)
"""

import argparse
import json
import sys

_parser = argparse.ArgumentParser(description=__doc__,
                                  formatter_class=argparse.RawDescriptionHelpFormatter)
_parser.add_argument("checkout", help="a source tree of rodocp (its rodocp is imported)")
_parser.add_argument("out", help="the reference JSON to write")
ARGS = _parser.parse_args()
sys.path.insert(0, ARGS.checkout)  # the checkout's rodocp, not the installed one

import rodocp  # noqa: E402
from rodocp.collect import CollectionSettings  # noqa: E402

CASES = (("tendon_1seg", "full", 3), ("tendon_1seg", "paper", 3), ("tendon_3seg", "paper", 5),
         ("tendon_3seg", "full", 5))


def main() -> None:
    print(f"rodocp from {rodocp.__file__}")
    out = {}
    for name, dynamics, index in CASES:
        robot = rodocp.load_robot(name, dynamics=dynamics)
        sim = rodocp.Simulator(robot, dt=0.01)
        schedule = CollectionSettings().schedule(robot.num_tendons, index)
        sim.reset()
        nodes = {}
        for k in range(250):
            shape = sim.step(schedule.tension(k))
            if (k + 1) % 50 == 0:
                nodes[str(k + 1)] = shape.positions[::25].tolist()
        out[f"{name}_{dynamics}_{index}"] = nodes
        print(name, dynamics, "done", flush=True)
    with open(ARGS.out, "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
