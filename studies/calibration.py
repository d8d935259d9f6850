"""Study: does the calibration recover the true robots' parameters (issue #47)?

The realistic scenario's true robots have known, seeded parameter errors (Young's modulus
±10 %, damping ×[0.5, 2], lengths ±1 %, offsets ±1 mm). Each is calibrated from the nominal
robot on the comparison's data of it (0.5 mm sensor noise; :mod:`rodocp.compare.data`), with
:data:`rodocp.compare.settings.CALIBRATION_SETTINGS` unless told otherwise, and every fitted
parameter is compared with the drawn one: relative error (offsets: in mm), standard error and
whether the calibration called it identifiable.

    python studies/calibration.py --data DATA --segments 1,2 --true-robots 0,1,2

Writes ``calibration.json`` and ``.png`` into the dynamics' results folder. While a cell
runs, its best parameters so far are kept in ``logs/calibration_<robot>_true<k>.json`` there
(commit it to carry a long cell over to another machine): a re-run resumes from it, and it is
removed once the cell is written.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import recorded_commands, results_folder, study_parser, study_robot  # noqa: E402

from rodocp.calibrate import JACOBIANS, _names, _values, calibrate  # noqa: E402
from rodocp.compare.data import data_path, ensure_true_data  # noqa: E402
from rodocp.compare.settings import CALIBRATION_SETTINGS, DATA_TRAJECTORIES  # noqa: E402
from rodocp.compare.world import world  # noqa: E402

TARGETS = {"youngs_modulus": 1.0, "length": 0.2, "offset": 0.2, "bending_damping": 20.0}
"""Issue #47's targets: % for Young's modulus, lengths and damping, mm for the offsets."""


def checkpoint_path(folder: Path, robot: str, k: int) -> Path:
    """Where the cell of ``robot`` on true robot ``k`` keeps its progress."""
    return folder / "logs" / f"calibration_{robot}_true{k}.json"


def one(data: Path, segments: int, dynamics: str, k: int, trajectories: int, settings, *,
        workers: int = 1, folder: Path | None = None) -> dict:
    """Calibrate the nominal robot on true robot ``k``'s data; every parameter's error (its
    progress checkpointed in ``folder``, if given)."""
    from rodocp.dataset import TrajectoryDataset

    nominal = study_robot(segments, dynamics)
    w = world("realistic", k)
    true = w.true_robot(nominal)
    ensure_true_data(data, true, w, trajectories)
    fit = calibrate(nominal, TrajectoryDataset(data_path(data, true, w, trajectories), true),
                    settings, workers=workers, progress=True,
                    checkpoint=None if folder is None else checkpoint_path(folder, nominal.name,
                                                                           k))
    truth = _values(true, _names(nominal, settings.parameters))
    params = {}
    for name, value, std, drawn in zip(fit.names, fit.values, fit.std, truth, strict=True):
        kind = name.split(".")[1]
        offset = kind == "offset"
        error = 1e3 * (value - drawn) if offset else 100 * (value - drawn) / drawn
        params[name] = {"fitted": float(value), "true": float(drawn),
                        "nominal": float(fit.nominal[fit.names.index(name)]),
                        "std": float(std), "error": float(error),
                        "unit": "mm" if offset else "%", "target": TARGETS[kind],
                        "met": bool(abs(error) <= TARGETS[kind]),
                        "identifiable": name not in fit.unidentifiable}
    # the calibration's own time, over every run of it when it resumed from its checkpoint
    return {"robot": nominal.name, "true_robot": k, "seconds": round(fit.seconds, 1),
            "workers": workers,
            "parameters": params, "unidentifiable": fit.unidentifiable,
            "train_rms_mm": fit.train_rms_mm, "held_out_rms_mm": fit.held_out_rms_mm,
            "status": fit.status, "evaluations": fit.evaluations,
            "jacobian_evaluations": fit.jacobian_evaluations,
            **({"resumed_after": fit.resumed_after} if fit.resumed_after else {}),
            "settings": settings.record()}


def plot(results: dict, path: Path) -> None:
    """Each parameter's error over its target, per robot and true robot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = results["cells"]
    fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(cells)), 4))
    colors = {"youngs_modulus": "C0", "bending_damping": "C1", "length": "C2", "offset": "C3"}
    for i, cell in enumerate(cells):
        for j, (name, p) in enumerate(cell["parameters"].items()):
            kind = name.split(".")[1]
            x = i + 0.8 * (j + 0.5) / len(cell["parameters"]) - 0.4
            ax.semilogy(x, max(abs(p["error"]) / p["target"], 1e-4), "o", color=colors[kind],
                        mfc="none" if not p["identifiable"] else colors[kind],
                        label=kind if i == 0 and name.startswith(("segment0", "tendon0")) else None)
    ax.axhline(1.0, color="k", ls="--", lw=0.8)
    ax.set_xticks(range(len(cells)),
                  [f"{c['robot']}\ntrue robot {c['true_robot']}" for c in cells], fontsize=7)
    ax.set_ylabel("|error| / target (1: the issue's target)")
    ax.set_title("calibration: fitted against the drawn parameters (open: not identifiable)",
                 fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def main(argv=None) -> int:
    from common import write_results

    parser = study_parser(__doc__)
    parser.add_argument("--segments", default="1,2")
    parser.add_argument("--true-robots", default="0")
    parser.add_argument("--trajectories", type=int, default=CALIBRATION_SETTINGS.trajectories,
                        help="training trajectories per calibration")
    parser.add_argument("--held-out", type=int, default=CALIBRATION_SETTINGS.held_out)
    parser.add_argument("--fit-steps", type=int, default=CALIBRATION_SETTINGS.steps,
                        help="steps of each trajectory fitted")
    parser.add_argument("--data-trajectories", type=int, default=DATA_TRAJECTORIES,
                        help="trajectories of each true robot's data set (the comparison's)")
    parser.add_argument("--jacobian", choices=JACOBIANS, default=CALIBRATION_SETTINGS.jacobian,
                        help="the least squares' Jacobian (rodocp.calibrate)")
    parser.add_argument("--workers", type=int, default=1,
                        help="processes that simulate the calibration's windows in parallel")
    parser.set_defaults(plot_only=False, interrupted=[])  # no run log: every run is this one
    args = parser.parse_args(argv)
    settings = replace(CALIBRATION_SETTINGS, trajectories=args.trajectories,
                       held_out=args.held_out, steps=args.fit_steps, jacobian=args.jacobian)
    cells = []
    for n in (int(s) for s in args.segments.split(",")):
        for k in (int(s) for s in args.true_robots.split(",")):
            cell = one(Path(args.data), n, args.dynamics, k, args.data_trajectories, settings,
                       workers=args.workers, folder=results_folder(args))
            worst = {kind: max(abs(p["error"]) for name, p in cell["parameters"].items()
                               if name.endswith(kind)) for kind in TARGETS}
            print(f"{cell['robot']}, true robot {k}: {cell['seconds']:.0f} s; worst error "
                  + ", ".join(f"{kind} {v:.3g} {'mm' if kind == 'offset' else '%'}"
                              for kind, v in worst.items())
                  + f"; held-out RMS {cell['held_out_rms_mm'][0]:.3g} -> "
                    f"{cell['held_out_rms_mm'][1]:.3g} mm", flush=True)
            cells.append(cell)
    out = results_folder(args) / "calibration.json"
    if out.is_file():  # the cells of earlier runs (other robots) stay; a re-run replaces its own
        import json

        mine = {(c["robot"], c["true_robot"]) for c in cells}
        cells = [c for c in json.loads(out.read_text())["cells"]
                 if (c["robot"], c["true_robot"]) not in mine] + cells
        cells.sort(key=lambda c: (c["robot"], c["true_robot"]))
    results = {"commands": recorded_commands(out, argv, args), "dynamics": args.dynamics,
               "scenario": "realistic", "settings": settings.record(),
               "data_trajectories": args.data_trajectories, "targets": TARGETS, "cells": cells,
               "all_met": all(p["met"] for c in cells for p in c["parameters"].values())}
    write_results(results_folder(args), "calibration", results, plot)
    for c in cells:
        checkpoint_path(results_folder(args), c["robot"], c["true_robot"]).unlink(missing_ok=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
