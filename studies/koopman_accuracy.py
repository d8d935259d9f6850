"""Study: Koopman prediction accuracy vs horizon for {u, Δu} × {projected, not projected}.

The paper's Fig. koopman-accuracy: world-frame shape MSE of open-loop predictions from the
start of held-out trajectories, mean and ±1 std over trajectories, for each horizon. Projected
models are rebuilt from their own predicted state (relative base rotations included) and, as a
dashed comparison, with the measured segment base frames (an oracle the model does not have).

The models are the studies' shared ones (:func:`rodocp.compare.paper.ensure_model`: fitted on all of
``<data>/<N>seg.zarr`` and cached in ``<data>/models``); the test data is
``<data>/<N>seg_test.zarr``:

    rodocp collect tendon_<N>seg --trajectories 200 --steps 200 --seed 1 \\
        --out DATA/<N>seg_test.zarr

    python studies/koopman_accuracy.py --data DATA --segments 3 [--lasso]
    python studies/koopman_accuracy.py --data DATA_PAPER --dynamics paper --segments 3

Writes studies/results/koopman_accuracy_<robot>.json and .png (paper dynamics:
studies/results/paper_dynamics/); ``--table`` collects the robots' results into
koopman_accuracy_table.json.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from rodocp.dataset import TrajectoryDataset
from rodocp.koopman.evaluation import prediction_errors

sys.path.insert(0, str(Path(__file__).parent))
from common import (  # noqa: E402
    command,
    results_folder,
    study_parser,
    study_robot,
    write_results,
)

from rodocp.compare.paper import VARIANTS, ensure_model  # noqa: E402
from rodocp.compare.paper import variant_label as label  # noqa: E402

DELAYS = 2
"""Delays of the studies' shared models (rodocp.compare.paper.ensure_model)."""


def table(folder: Path) -> dict:
    """The five-robot table (MSE at horizons 1, 10, 50, 200) from the per-robot results."""
    rows = {}
    for path in sorted(folder.glob("koopman_accuracy_tendon_*seg.json")):
        r = json.loads(path.read_text())
        def at(mean):  # horizons 1, 10, 50 and 200 (or the longest the test data allows)
            return {str(min(h, len(mean))): float(mean[min(h, len(mean)) - 1])
                    for h in (1, 10, 50, 200)}

        rows[r["robot"]] = {name: at(v["mse_mean"]) for name, v in r["variants"].items()}
        for name, v in r.get("with_measured_base_frames", {}).items():
            rows[r["robot"]][f"{name} (measured base frames)"] = at(v["mse_mean"])
    out = {"command": "koopman_accuracy.py --table", "sources": "koopman_accuracy_<robot>.json",
           "mse_at_horizon": rows}
    (folder / "koopman_accuracy_table.json").write_text(json.dumps(out, indent=1))
    for robot, variants in rows.items():
        for name, at in variants.items():
            print(f"{robot:12s} {name:44s} " + "  ".join(f"@{h} {m:.2e}" for h, m in at.items()))
    return out


def main(argv=None) -> int:
    parser = study_parser(__doc__, "folder with <N>seg.zarr (training), <N>seg_test.zarr "
                                   "(held-out) and the cached models")
    parser.add_argument("--table", action="store_true",
                        help="only rebuild the five-robot table from the saved results")
    parser.add_argument("--segments", type=int, help="robot: tendon_<N>seg")
    parser.add_argument("--lasso", action="store_true",
                        help="add the projected Δu model fitted by LASSO (α chosen on the "
                             "training data's validation split)")
    parser.add_argument("--horizon", type=int, default=197)
    args = parser.parse_args(argv)
    folder = results_folder(args)
    if args.table:
        table(folder)
        return 0
    if not args.segments:
        parser.error("--segments is required (or --table)")
    data, n = Path(args.data), args.segments
    robot = study_robot(n, args.dynamics)
    test = TrajectoryDataset(data / f"{n}seg_test.zarr", robot)
    horizon = min(args.horizon, test.settings["steps"] - DELAYS)
    results = {"command": command(argv), "dynamics": args.dynamics,
               "robot": robot.name, "train": str(data / f"{n}seg.zarr"), "test": str(test.path),
               "test_trajectories": len(test), "delays": DELAYS, "horizon": horizon,
               "variants": {}}
    variants = [(inp, proj, "least squares") for inp, proj in VARIANTS]
    if args.lasso:
        variants.append(("delta", True, "LASSO"))
    for inp, proj, fit in variants:
        t0 = time.perf_counter()
        model = ensure_model(data, study_robot(n, args.dynamics), proj, input=inp, fit=fit)
        load_s = time.perf_counter() - t0
        name = label(inp, proj) + (", LASSO" if fit == "LASSO" else "")
        results["train_trajectories"] = model.provenance["trajectories"]
        err, err_measured = prediction_errors(model, test, horizon)
        mean, std = err.mean(axis=0), err.std(axis=0)
        if err_measured is not None and fit == "least squares":
            mm = err_measured.mean(axis=0)
            results.setdefault("with_measured_base_frames", {})[name] = {
                "mse_mean": mm.tolist(), "mse_std": err_measured.std(axis=0).tolist(),
                "mse_at": {str(h): float(mm[h - 1]) for h in (1, 10, 50, 200) if h <= horizon}}
            print(f"{'(measured base frames)':>24}: MSE@10 {mm[min(9, horizon - 1)]:.2e}, "
                  f"@50 {mm[min(49, horizon - 1)]:.2e}", flush=True)
        results["variants"][name] = {
            "input": inp, "projection": proj, "fit": fit, "model": model.describe(),
            "alpha": model.provenance.get("alpha", 0.0),
            "fit_seconds": model.provenance["fit_seconds"],
            "spectral_radius": model.spectral_radius(), "train_mse": model.provenance["train_mse"],
            "nonzero_coefficients": int(np.count_nonzero(model.A[:model.lifting.state_dim]))
            + int(np.count_nonzero(model.B[:model.lifting.state_dim])),
            "mse_mean": mean.tolist(), "mse_std": std.tolist(),
            "mse_at": {str(h): float(mean[h - 1]) for h in (1, 10, 50, 200) if h <= horizon},
        }
        print(f"{name:>30}: MSE@1 {mean[0]:.2e}, @10 {mean[min(9, horizon-1)]:.2e}, "
              f"@50 {mean[min(49, horizon-1)]:.2e}, @{horizon} {mean[-1]:.2e} "
              f"(fit {model.provenance['fit_seconds']:.1f} s, loaded in {load_s:.1f} s, "
              f"ρ(A) = {model.spectral_radius():.4f})", flush=True)
    write_results(folder, f"koopman_accuracy_{robot.name}", results, plot)
    return 0


def plot(results: dict, path: Path) -> None:
    """Mean ± 1 std of the MSE vs horizon (semilog), from the saved results."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for name, v in results["variants"].items():
        mean, std = np.array(v["mse_mean"]), np.array(v["mse_std"])
        h = np.arange(1, mean.size + 1)
        ax.semilogy(h, mean, label=name)
        ax.fill_between(h, np.maximum(mean - std, mean * 1e-3), mean + std, alpha=0.2)
    for name, v in results.get("with_measured_base_frames", {}).items():
        mean = np.array(v["mse_mean"])
        ax.semilogy(np.arange(1, mean.size + 1), mean, "--", lw=1,
                    label=f"{name} (measured base frames)")
    ax.set_xlabel("prediction horizon [steps]")
    ax.set_ylabel("world-frame shape MSE [m²]")
    ax.set_title(f"Koopman prediction accuracy, {results['robot']} "
                 f"({results['test_trajectories']} held-out trajectories)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
