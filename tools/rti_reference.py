"""Reference closed loop of the exact RTI, for the test that the multi-level option keeps it
(tests/test_rti.py; made with the code before that option).

Run:  python tools/rti_reference.py OUT.json     (in a checkout of the commit to record)
"""

import argparse
import json
import subprocess


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("out", help="the reference JSON to write")
    args = parser.parse_args(argv)

    import rodocp
    from rodocp.control import RealTimeNMPC, random_target, run_closed_loop

    robot = rodocp.load_robot("tendon_1seg")
    rti = RealTimeNMPC(robot, nodes_per_segment=5)
    res = run_closed_loop(robot, rti, random_target(robot, 0), 60)
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                            cwd=rodocp.__path__[0]).stdout.strip()
    with open(args.out, "w") as f:
        json.dump({"what": "RealTimeNMPC(tendon_1seg, nodes_per_segment=5) closed loop to "
                           "random_target(robot, 0), 60 steps, full physics",
                   "commit": commit,
                   "command": "python tools/rti_reference.py OUT.json (in a checkout of that "
                              "commit)",
                   "tensions": res.tensions.tolist(), "mse": res.mse.tolist()}, f, indent=1)
    print("reduction", res.reduction)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
