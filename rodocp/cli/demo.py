"""``rodocp demo``: the paper's claim and where it stops, end to end, with a report.

Two presets of ``rodocp compare`` on one robot: first on **the paper's dynamics** (no
translational inertia: the shape follows the tensions), where the Koopman MPC works as the
paper says, then on the **full physics** (an inertial rod that rings for seconds), where it
does not. Each part compiles, collects a reduced ramp-and-hold data set, fits the projected Δu
Koopman model, drives the simulated robot to seeded random targets with the Koopman MPC, with
the nonlinear MPC on the rod physics (the refresh-3 real-time iteration) and with the open
loop, and writes its own report; ``report.md`` in the output folder gives both tables and
each part's verdict line.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rodocp.cli.common import add_command
from rodocp.cli.compare import add_comparison_options, run_comparison, settings_from_args

DEMO_CONTROLLERS = "koopman,nmpc,open-loop"
"""The demo's controllers: the Koopman MPC, the NMPC users meet first (the real-time iteration
with its sensitivities refreshed every 3 re-plans: deterministic, and 3–6× faster than IPOPT
capped at 0.5 s per re-plan, whose result depends on the machine's load) and the open loop."""
NMPC_CHOICES = {"rti": "nmpc", "ipopt": "nmpc-ipopt"}
PARTS = (("paper", "the paper's dynamics"), ("full", "the full physics"))
"""The demo's two parts: (rod dynamics, what the report calls it)."""
EXPECTED_FAILURES = {("full", "Koopman MPC")}
"""What the demo shows failing: the paper's method on the inertial rod. Any other controller
that fails on every target makes the demo exit with status 1."""


def add_parser(sub) -> None:
    """Register the ``demo`` sub-command."""
    p = add_command(sub, "demo", "the paper's claim and where it stops: Koopman MPC against "
                    "NMPC on the paper's dynamics and on the full physics, with a report (two "
                    "presets of 'rodocp compare')", [
                        "rodocp demo",
                        "rodocp demo --nmpc ipopt",
                        "rodocp demo --model tendon_2seg --out demo-2seg --targets 5"])
    p.add_argument("--model", default="tendon_1seg",
                   help="robot: a shipped name or a .toml file (default: tendon_1seg)")
    p.add_argument("--out", default="rodocp-demo", help="report folder (default: rodocp-demo)")
    # no --resume: a demo always continues its own folder's runs
    add_comparison_options(p, scenario="realistic", targets=3, trajectories=40,
                           controllers=DEMO_CONTROLLERS, resume=False)
    p.add_argument("--nmpc", choices=tuple(NMPC_CHOICES), default="rti",
                   help="how the NMPC is solved: the real-time iteration (one Gauss-Newton QP "
                        "per re-plan, sensitivities every 3 re-plans; default) or IPOPT (the "
                        "same problem, 'nmpc-ipopt' in --controllers)")
    p.set_defaults(func=cmd_demo)


def verdict(results: dict, label: str) -> str:
    """One line on a part of the demo: does the Koopman MPC control the robot, by how much,
    against the open loop and the NMPC on the same targets."""
    from rodocp.compare.controllers import KOOPMAN, OPEN_LOOP, short_name

    table = results["table"]
    koopman, open_loop = table.get(KOOPMAN), table.get(OPEN_LOOP)
    others = [f"{short_name(n)} {_mm(row['final_rms_mm_median'])}" for n, row in table.items()
              if n not in (KOOPMAN, OPEN_LOOP)]
    rest = f"; {', '.join(others)}" if others else ""
    if koopman is None or open_loop is None:
        return f"{label}: no verdict (it needs the koopman and open-loop rows){rest}."
    k, o = koopman["final_rms_mm_median"], open_loop["final_rms_mm_median"]
    failed, runs = koopman["failed_runs"], koopman["runs"]
    if k is not None and o is not None and not failed:
        return (f"{label}: the Koopman MPC controls the robot, as the paper says: "
                f"{_mm(k)} median final RMS, {o / max(k, 1e-12):.3g}× closer than the open "
                f"loop's {_mm(o)}{rest}.")
    first = koopman["failures"][0]
    return (f"{label}: the Koopman MPC does not control the robot: {failed} of its {runs} runs "
            f"failed (target {first['seed']}: {first['reason'].split(': the controller')[0]}); "
            f"median final RMS {_mm(k)}, the open loop's {_mm(o)}{rest}.")


def _mm(x: float | None) -> str:
    return "failed" if x is None else f"{x:.3g} mm"


def cmd_demo(args: argparse.Namespace) -> int:
    from rodocp.compare.report import TABLE_HEADER, table_rows
    from rodocp.robot import load_robot

    names = args.controllers.split(",")
    args.controllers = ",".join(NMPC_CHOICES[args.nmpc] if n == "nmpc" else n for n in names)
    settings = settings_from_args(args)
    # a second demo in the same folder reuses the finished runs (and starts afresh when the
    # settings changed, if the demo wrote them): a preset, not an experiment to protect
    args.resume = True
    out, failing, lines = Path(args.out), [], []
    for dynamics, label in PARTS:
        robot = load_robot(args.model, dynamics=dynamics)
        print(f"\n== {label} ({robot.name}) ==", flush=True)
        part = out / dynamics
        run_comparison(robot, str(part), settings, args, "demo", restart_on_change=True)
        results = json.loads((part / "results.json").read_text())
        failing += [(dynamics, n) for n in results["failing_controllers"]
                    if (dynamics, n) not in EXPECTED_FAILURES]
        line = verdict(results, label[0].upper() + label[1:])
        print(f"verdict: {line}", flush=True)
        lines += [f"## {label[0].upper() + label[1:]}", "", f"**Verdict.** {line}", "",
                  "| " + " | ".join(TABLE_HEADER) + " |", "|" + "---|" * len(TABLE_HEADER),
                  *("| " + " | ".join(row) + " |" for row in table_rows(results)), "",
                  f"![RMS error over time]({dynamics}/error_over_time.png)", "",
                  f"Everything of this part: [{dynamics}/report.md]({dynamics}/report.md).", ""]
    head = [f"# rodocp demo: {args.model}", "",
            f"The paper's method (projected Δu Koopman model, linear MPC) against the NMPC on "
            f"the rod model and the open loop, {settings.targets} seeded targets of "
            f"{settings.steps} steps, scenario {settings.scenario}, on two rod dynamics: the "
            f"paper's (no translational inertia: the shape follows the tensions) and the full "
            f"physics (an inertial rod, lightly damped).", ""]
    (out / "report.md").write_text("\n".join(head + lines))
    print(f"\nreport: {out / 'report.md'}")
    for dynamics, name in failing:
        print(f"FAILED on every target ({dynamics} dynamics): {name}", file=sys.stderr)
    return 1 if failing else 0
