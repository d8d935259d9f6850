"""Study: the mechanical strain model against the linear one, as the strain RTI's prediction
(issue #47), on the tuning targets.

Both models are fitted on the same ramp-and-hold data of the nominal robot with 0.5 mm sensor
noise (the noisy scenario's world 0); each drives :class:`rodocp.learned.StrainRTI` (the
comparison's settings, :data:`rodocp.compare.controllers.STRAIN_RTI_SETTINGS`) from rest
towards the tuning targets (:data:`rodocp.random_streams.Stream.TUNING_TARGETS`) with the
same noisy sensor. Per run: the final RMS (mean over the last 20 steps), the closed loop's
own prediction errors 0.1 / 0.24 / 0.5 s ahead, the preparation's p99 and the failed
rollouts; per model its held-out open-loop errors.

    python studies/mechanical_strain.py --data DATA --segments 2,3 --targets 3

Writes ``mechanical_strain.json`` and ``.png`` into the dynamics' results folder.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import recorded_commands, results_folder, study_parser, study_robot  # noqa: E402

MODELS = ("mechanical", "linear")


def fit(kind: str, data, robot, held_out: int):
    from rodocp.compare.settings import STRAIN_MODEL_SETTINGS
    from rodocp.learned.mechanics import MechanicalStrainModel
    from rodocp.learned.model import StrainModel

    P, U = data.array("points"), data.array("tensions")
    common = {"dt": float(data.settings["dt"]), "num_segments": robot.num_segments,
              "points_per_segment": int(data.settings["points_per_segment"])}
    if kind == "mechanical":
        return MechanicalStrainModel.fit_arrays(P, U, gravity=robot.gravity,
                                                validation_trajectories=held_out, **common)
    return StrainModel.fit_arrays(P, U, validation_trajectories=held_out, **common,
                                  **STRAIN_MODEL_SETTINGS)


def run(robot, model, seed: int, steps: int, world) -> dict:
    import numpy as np

    from rodocp.compare.controllers import STRAIN_RTI_SETTINGS
    from rodocp.control.closed_loop import run_closed_loop
    from rodocp.control.targets import random_target
    from rodocp.learned import StrainRTI
    from rodocp.provenance import code_version
    from rodocp.random_streams import Stream

    target = random_target(robot, seed, stream=Stream.TUNING_TARGETS)
    ctl = StrainRTI(model, **STRAIN_RTI_SETTINGS)
    t0 = time.perf_counter()
    res = run_closed_loop(robot, ctl, target, steps, sensor=world.sensor(10, run=seed))
    return {"seed": seed, "commit": code_version(),
            "final_rms_mm": 1e3 * float(np.sqrt(np.mean(res.mse[-20:]))),
            "initial_rms_mm": 1e3 * float(np.sqrt(res.mse[0])),
            "prediction_errors_mm": ctl.prediction_errors_mm(),
            "preparation_ms_p99": 1e3 * float(np.percentile(ctl.preparation_seconds, 99)),
            "feedback_ms_median": 1e3 * float(np.median(ctl.feedback_seconds)),
            "rollouts_failed": int(ctl.prediction.steps_failed), "failed_solves": ctl.failed,
            "wall_seconds": round(time.perf_counter() - t0, 1)}


def plot(results: dict, path: Path) -> None:
    """Final RMS per tuning target, each model, per robot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = results["cells"]
    fig, axes = plt.subplots(1, len(cells), figsize=(4.5 * len(cells), 3.5), squeeze=False)
    for ax, cell in zip(axes[0], cells, strict=True):
        for i, kind in enumerate(MODELS):
            runs = cell["models"][kind]["runs"]
            ax.semilogy([r["seed"] + 0.15 * i for r in runs],
                        [r["final_rms_mm"] for r in runs], "o", label=kind)
        ax.set_title(f"{cell['robot']}: strain RTI, noisy, tuning targets", fontsize=9)
        ax.set_xlabel("tuning target")
        ax.set_ylabel("final RMS, mm")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def main(argv=None) -> int:
    import numpy as np
    from common import write_results

    from rodocp.collect import CollectionSettings, collect
    from rodocp.control.scenario import scenario
    from rodocp.dataset import TrajectoryDataset

    parser = study_parser(__doc__)
    parser.add_argument("--segments", default="2")
    parser.add_argument("--targets", type=int, default=3)
    parser.add_argument("--trajectories", type=int, default=60,
                        help="trajectories of the training data (10 %% held out)")
    parser.set_defaults(plot_only=False, interrupted=[])
    args = parser.parse_args(argv)
    world = scenario("noisy", 0)
    cells = []
    for n in (int(s) for s in args.segments.split(",")):
        robot = study_robot(n, args.dynamics)
        path = Path(args.data) / f"mechanical_strain_{robot.name}_{robot.dynamics}_" \
                                 f"{args.trajectories}.zarr"
        settings = CollectionSettings(trajectories=args.trajectories, steps=250, seed=1,
                                      noise_mm=world.noise_mm)
        # continued, not trusted, when it exists: an interrupted collection leaves fewer
        collect(robot, path, settings, progress=False, resume=path.exists())
        data = TrajectoryDataset(path)
        held_out = max(2, args.trajectories // 10)
        cell = {"robot": robot.name, "segments": n, "models": {}}
        for kind in MODELS:
            t0 = time.perf_counter()
            model = fit(kind, data, robot, held_out)
            runs = [run(robot, model, seed, args.steps, world) for seed in range(args.targets)]
            finals = [r["final_rms_mm"] for r in runs]
            cell["models"][kind] = {
                "held_out": model.provenance.get("validation"),
                "fit_seconds": round(model.provenance.get("fit_seconds", 0.0), 1),
                "median_final_rms_mm": float(np.median(finals)), "runs": runs,
                "seconds": round(time.perf_counter() - t0, 1)}
            print(f"{robot.name}, {kind}: final RMS " + " / ".join(f"{f:.3g}" for f in finals)
                  + f" mm (median {np.median(finals):.3g}); held-out "
                  f"{model.provenance.get('validation')}", flush=True)
        cells.append(cell)
    out = results_folder(args) / "mechanical_strain.json"
    results = {"commands": recorded_commands(out, argv, args), "dynamics": args.dynamics,
               "scenario": "noisy", "noise_mm": world.noise_mm, "steps": args.steps,
               "targets": "tuning stream (Stream.TUNING_TARGETS), seeds 0..targets-1",
               "data": {"trajectories": args.trajectories, "steps": 250, "seed": 1},
               "cells": cells}
    write_results(results_folder(args), "mechanical_strain", results, plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
