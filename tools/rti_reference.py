"""Reference closed loop of the exact RTI (run with the code before the multi-level option)."""
import json
import subprocess
import sys

import rodocp
from rodocp.control import RealTimeNMPC, random_target, run_closed_loop

robot = rodocp.load_robot("tendon_1seg")
rti = RealTimeNMPC(robot, nodes_per_segment=5)
res = run_closed_loop(robot, rti, random_target(robot, 0), 60)
commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                        cwd=rodocp.__path__[0]).stdout.strip()
json.dump({"what": "RealTimeNMPC(tendon_1seg, nodes_per_segment=5) closed loop to "
                   "random_target(robot, 0), 60 steps, full physics",
           "commit": commit,
           "command": "python tools/rti_reference.py OUT.json (in a checkout of that commit)",
           "tensions": res.tensions.tolist(), "mse": res.mse.tolist()},
          open(sys.argv[1], "w"), indent=1)
print("reduction", res.reduction)
