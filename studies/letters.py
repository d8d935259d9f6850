"""Study: the 4-segment robot driven to the letters "R" and "S" (the paper's title figure).

Each letter stroke (rodocp/models/letters/*.csv, 4 m) is turned into the closest reachable
static shape by arclength-matched inverse statics (IPOPT); the robot is then driven there from
rest by the Koopman MPC (projected, Q = 20 I), its offset-free variant, and the quasi-static
controller, and the nonlinear MPC on the rod physics (5 nodes per segment, koopman_vs_nmpc's
settings). Records the RMS distance to the reachable shape and to the letter over time, and
writes one ``.rrd`` per run.

    python studies/letters.py --data DATA [--steps 200] [--rrd-dir DATA/rrd]

Writes studies/results/letters.json and .png.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np

import rodocp
from rodocp.control import (
    NonlinearMPC,
    QuasiStaticController,
    curve_target,
    letter,
    run_closed_loop,
)

sys.path.insert(0, str(Path(__file__).parent))
from common import (  # noqa: E402
    command,
    results_folder,
    rollout_parser,
    rrd_folder,
    study_robot,
    tuning_results,
    write_results,
)

from rodocp.compare.controllers import MPC_SETTINGS, NMPC_SETTINGS  # noqa: E402
from rodocp.compare.paper import make_mpc  # noqa: E402

SEGMENTS = 4
"""The paper draws the letters with the 4-segment robot."""


CONTROLLERS = ("Koopman MPC (projected, Q = 20 I)", "Koopman MPC (projected, Q = 20 I, "
               "offset-free)", "Koopman MPC (projected, weighted Q)", "quasi-static (IPOPT)",
               "NMPC (5 nodes/segment)")


def controllers(data: Path, robot, wanted: list[str] | None = None):
    """(label, controller) of every controller in ``wanted`` (default: all)."""
    unknown = set(wanted or ()) - set(CONTROLLERS)
    if unknown:
        raise SystemExit(f"unknown controllers {sorted(unknown)}; known: {list(CONTROLLERS)}")
    for label in CONTROLLERS:
        if wanted is not None and label not in wanted:
            continue
        if label.startswith("Koopman"):
            name = label[len("Koopman MPC ("):-1]
            yield label, make_mpc(data, robot, name, tuning_results(robot.dynamics))
        elif label.startswith("quasi"):
            yield label, QuasiStaticController(robot)
        else:
            yield label, NonlinearMPC(robot, nodes_per_segment=5, **NMPC_SETTINGS)


def main(argv=None) -> int:
    parser = rollout_parser(__doc__)
    parser.add_argument("--segments", type=int, default=SEGMENTS, help="robot: tendon_<N>seg")
    parser.add_argument("--letters", default="R,S", help="comma-separated letters")
    parser.add_argument("--controllers", help="names separated by ';' (default: all)")
    args = parser.parse_args(argv)
    data = Path(args.data)
    rrd_dir = rrd_folder(args)
    robot = study_robot(args.segments, args.dynamics)
    sim = rodocp.Simulator(robot, dt=0.01)
    out = results_folder(args) / "letters.json"
    earlier = json.loads(out.read_text()) if out.is_file() else {}
    if earlier.get("robot") != robot.name or earlier.get("dynamics") != args.dynamics:
        earlier = {}
    results = {"command": command(argv), "robot": robot.name, "dynamics": args.dynamics,
               "mpc_settings": MPC_SETTINGS,
               "nmpc_settings": NMPC_SETTINGS, "letters": {}}
    if earlier:  # runs of controllers not re-run now are kept, with the commands behind them
        results["earlier_commands"] = earlier.get("earlier_commands", []) + [earlier["command"]]
    wanted = args.controllers.split(";") if args.controllers else None
    for name in args.letters.split(","):
        ct = curve_target(robot, letter(name))
        before = earlier.get("letters", {}).get(name, {})
        same_target = np.allclose(before.get("tensions", np.nan), ct.target.tensions)
        entry = {"tensions": ct.target.tensions.tolist(), "reachable_rms_to_letter":
                 ct.residual_rms, "letter_points": ct.curve_points.tolist(),
                 "reachable_points": ct.target.points.tolist(),
                 "runs": dict(before.get("runs", {})) if same_target else {}}
        print(f"{name}: closest reachable shape {ct.residual_rms * 1e3:.1f} mm RMS from the "
              f"letter", flush=True)
        for label, ctrl in controllers(data, robot, wanted):
            slug = re.sub(r"[^a-z0-9]+", "_", label.lower()).strip("_")
            rrd = rrd_dir / f"letter_{name}_{slug}.rrd"
            res = run_closed_loop(robot, ctrl, ct.target, args.steps, simulator=sim, rrd=rrd)
            to_shape = np.sqrt(res.mse)
            to_letter = np.sqrt(np.mean(np.sum((res.points - ct.curve_points) ** 2, -1), -1))
            entry["runs"][label] = {
                "rms_to_reachable": to_shape.tolist(), "rms_to_letter": to_letter.tolist(),
                "final_points": res.points[-1].tolist(), "rrd": str(rrd),
                **{k: v for k, v in res.summary().items()}}
            print(f"   {label}: final RMS to the reachable shape {to_shape[-1] * 1e3:.1f} mm "
                  f"(lowest {to_shape.min() * 1e3:.1f}), to the letter {to_letter[-1] * 1e3:.1f}"
                  f" mm; solve median {res.summary()['solve_ms_median']:.2f} ms", flush=True)
        results["letters"][name] = entry
    write_results(results_folder(args), "letters", results, plot)
    return 0


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    letters = results["letters"]
    fig, axes = plt.subplots(2, len(letters), figsize=(5.5 * len(letters), 8),
                             gridspec_kw={"height_ratios": [2, 1]}, squeeze=False)
    for j, (name, e) in enumerate(letters.items()):
        ax = axes[0, j]
        base = np.zeros((1, 3))
        lp = np.vstack([base, e["letter_points"]])
        rp = np.vstack([base, e["reachable_points"]])
        ax.plot(lp[:, 0], lp[:, 2], "k:", lw=2, label=f"letter {name}")
        ax.plot(rp[:, 0], rp[:, 2], "k--", lw=1.2, label="closest reachable shape")
        for label, r in e["runs"].items():
            fp = np.vstack([base, r["final_points"]])
            ax.plot(fp[:, 0], fp[:, 2], lw=1.2, label=f"{label}, final")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("z [m]")
        ax.legend(fontsize=7)
        ax.set_title(f"{name}: reachable shape {e['reachable_rms_to_letter'] * 1e3:.0f} mm RMS "
                     "from the letter", fontsize=9)
        ax = axes[1, j]
        for label, r in e["runs"].items():
            ax.semilogy(r["rms_to_reachable"], label=label)
        ax.set_xlabel("time step")
        ax.set_ylabel("RMS distance to reachable shape [m]")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.suptitle(f"{results['robot']} driven to letter strokes")
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
