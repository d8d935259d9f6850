"""Study: what the paper's omission of the shear coupling e3 × n changes (issue #19).

The paper's printed moment balance has no e3 × n term; rodocp keeps it, as its statics needs
it. This runs the 3-segment robot twice, with the term and without it
(``Robot(shear_coupling=False)``), through the same inputs, and records how far apart the two
backbones are (every node, world frame):

* steps from rest to the tensions of targets 0, 1, 2 (the shape_control targets), after 5 and
  after 30 steps;
* ramp-and-hold trajectory 0 of seed 0 (the training inputs), over 250 steps.

Also recorded: the size of the term itself, max |e3 × Rᵀn| over the nodes relative to max |n|.

    python studies/shear_coupling.py --dynamics paper
    python studies/shear_coupling.py --dynamics full

Writes shear_coupling.json and .png to the dynamics' results folder.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import (  # noqa: E402
    command,
    random_streams,
    results_folder,
    study_parser,
    study_robot,
    write_results,
)

STEPS = (5, 30)


def shear_term(shape) -> float:
    """max over the nodes of |e3 × Rᵀn| / max |n| (0: the internal force is tangent)."""
    nb = np.einsum("nji,nj->ni", shape.rotations, shape.force)
    return float(np.max(np.hypot(nb[:, 0], nb[:, 1])) / max(np.abs(shape.force).max(), 1e-300))


def compare(robot, inputs: np.ndarray) -> dict:
    """Run ``inputs`` (steps × m) with and without the term; node distances per step."""
    import rodocp

    sims = {keep: rodocp.Simulator(robot.with_changes(shear_coupling=keep))
            for keep in (True, False)}
    for sim in sims.values():
        sim.reset()
    distance, term = [], []
    for tau in inputs:
        with_term, without = (sims[k].step(tau) for k in (True, False))
        distance.append(float(np.max(np.linalg.norm(with_term.positions - without.positions,
                                                    axis=1))))
        term.append(shear_term(with_term))
    return {"max_node_distance_m": distance, "max_shear_term_ratio": term}


def main(argv=None) -> int:
    from rodocp.control import random_target
    from rodocp.data import RampHoldSchedule

    parser = study_parser(__doc__)
    parser.add_argument("--segments", type=int, default=3)
    args = parser.parse_args(argv)
    robot = study_robot(args.segments, args.dynamics)
    results = {"command": command(argv), "robot": robot.name, "dynamics": args.dynamics,
               "steps_to_targets": {}, "ramp_hold": {}}
    for seed in range(3):
        tau = random_target(robot, seed, random_streams=random_streams()).tensions
        run = compare(robot, np.tile(tau, (max(STEPS), 1)))
        results["steps_to_targets"][str(seed)] = dict(
            run, **{f"after_{k}_steps_m": run["max_node_distance_m"][k - 1] for k in STEPS})
        apart = ", ".join(f"{1e3 * run['max_node_distance_m'][k - 1]:.3g} mm after {k} steps"
                          for k in STEPS)
        print(f"target {seed}: backbones apart by {apart}; |e3 × n| / |n| ≤ "
              f"{max(run['max_shear_term_ratio']):.2g}", flush=True)
    schedule = RampHoldSchedule(robot.num_tendons, seed=0)
    run = compare(robot, np.array([schedule.tension(k) for k in range(250)]))
    results["ramp_hold"] = dict(run, max_m=max(run["max_node_distance_m"]))
    print(f"ramp-and-hold 0: at most {1e3 * results['ramp_hold']['max_m']:.3g} mm apart",
          flush=True)
    everything = [d for r in results["steps_to_targets"].values()
                  for d in r["max_node_distance_m"]] + run["max_node_distance_m"]
    results["max_node_distance_m"] = max(everything)
    results["max_shear_term_ratio"] = max(
        max(r["max_shear_term_ratio"]) for r in [*results["steps_to_targets"].values(), run])
    write_results(results_folder(args), "shear_coupling", results, plot)
    return 0


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4))
    dt = 0.01
    for seed, r in results["steps_to_targets"].items():
        d = np.array(r["max_node_distance_m"]) * 1e3
        ax.semilogy(dt * np.arange(1, d.size + 1), np.maximum(d, 1e-12),
                    label=f"step to target {seed}")
    d = np.array(results["ramp_hold"]["max_node_distance_m"]) * 1e3
    ax.semilogy(dt * np.arange(1, d.size + 1), np.maximum(d, 1e-12), "k", lw=1,
                label="ramp-and-hold 0")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("max node distance, with vs without e3 × n [mm]")
    ax.set_title(f"{results['robot']}, {results['dynamics']} dynamics", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
