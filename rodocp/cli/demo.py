"""``rodocp demo``: the whole pipeline on a small robot, with a report.

A preset of ``rodocp compare``: compile → collect a reduced ramp-and-hold data set → fit the
projected Δu Koopman model → drive the simulated robot to seeded random targets with the
Koopman MPC, with the nonlinear MPC on the rod physics (the refresh-3 real-time iteration) and
with the open loop → write ``report.md`` with the table, a figure and the Rerun ``.rrd``
rollouts.
"""

from __future__ import annotations

import argparse

from rodocp.cli.common import add_command, add_dynamics_option
from rodocp.cli.compare import add_comparison_options, run_comparison, settings_from_args

DEMO_CONTROLLERS = "koopman,nmpc,open-loop"
"""The demo's controllers: the Koopman MPC, the NMPC users meet first (the real-time iteration
with its sensitivities refreshed every 3 re-plans: deterministic, and 3–6× faster than IPOPT
capped at 0.5 s per re-plan, whose result depends on the machine's load) and the open loop."""
NMPC_CHOICES = {"rti": "nmpc", "ipopt": "nmpc-ipopt"}


def add_parser(sub) -> None:
    """Register the ``demo`` sub-command."""
    p = add_command(sub, "demo", "the whole pipeline end to end, with a report (a preset of "
                    "'rodocp compare')", [
                        "rodocp demo",
                        "rodocp demo --nmpc ipopt",
                        "rodocp demo --model tendon_1seg --dynamics paper --out demo-paper "
                        "--targets 5"])
    p.add_argument("--model", default="tendon_2seg",
                   help="robot: a shipped name or a .toml file (default: tendon_2seg)")
    add_dynamics_option(p)
    p.add_argument("--out", default="rodocp-demo", help="report folder (default: rodocp-demo)")
    # no --resume: a demo always continues its own folder's runs
    add_comparison_options(p, scenario="ideal", targets=3, trajectories=60,
                           controllers=DEMO_CONTROLLERS, resume=False)
    p.add_argument("--nmpc", choices=tuple(NMPC_CHOICES), default="rti",
                   help="how the NMPC is solved: the real-time iteration (one Gauss-Newton QP "
                        "per re-plan, sensitivities every 3 re-plans; default) or IPOPT (the "
                        "same problem, 'nmpc-ipopt' in --controllers)")
    p.set_defaults(func=cmd_demo)


def cmd_demo(args: argparse.Namespace) -> int:
    from rodocp.robot import load_robot

    names = args.controllers.split(",")
    args.controllers = ",".join(NMPC_CHOICES[args.nmpc] if n == "nmpc" else n for n in names)
    settings = settings_from_args(args)
    robot = load_robot(args.model, dynamics=args.dynamics)
    # a second demo in the same folder reuses the finished runs (and starts afresh when the
    # settings changed, if the demo wrote them): a preset, not an experiment to protect
    args.resume = True
    return run_comparison(robot, args.out, settings, args, "demo", restart_on_change=True)
