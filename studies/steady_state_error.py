"""Study: the Koopman models' steady-state error (the paper's Fig. steady_err).

From the robot's rest shape with zero tension (a true equilibrium: the plant does not move),
every model variant {u, Δu} × {projected, not projected} predicts open loop with the inputs held
at zero; the figure shows how far the predicted world-frame shape drifts from the rest shape,
‖P̂_k − P_0‖_F (and the RMS point distance), over time.

    python studies/steady_state_error.py --data DATA --segments 3 [--steps 1000]
    python studies/steady_state_error.py --data DATA_PAPER --dynamics paper --segments 3

Writes studies/results/steady_state_error_<robot>.json and .png.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import rodocp
from rodocp.control import Measurement
from rodocp.koopman import KoopmanModel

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


def drift(model: KoopmanModel, rest: Measurement, steps: int) -> np.ndarray:
    """‖P̂_k − P_0‖_F for k = 1 … steps under zero input from the stationary rest history."""
    lif = model.lifting
    x0 = lif.state(rest.points, rest.base_positions, rest.base_rotations)
    history = np.repeat(x0[None, :], lif.delays + 1, axis=0)
    pred = model.predict(history, np.zeros((steps, model.num_inputs)),
                         previous_tension=np.zeros(model.num_inputs))
    return np.linalg.norm(pred - rest.points, axis=(1, 2))


def main(argv=None) -> int:
    parser = study_parser(__doc__, "folder with <N>seg.zarr and the cached models")
    parser.set_defaults(steps=1000)
    parser.add_argument("--segments", type=int, default=3, help="robot: tendon_<N>seg")
    args = parser.parse_args(argv)
    data, n = Path(args.data), args.segments
    robot = study_robot(n, args.dynamics)
    pps = 10
    rest = Measurement.from_shape(rodocp.solve_statics(robot, np.zeros(robot.num_tendons)), pps)
    results = {"command": command(argv), "dynamics": args.dynamics,
               "robot": robot.name, "train": str(data / f"{n}seg.zarr"), "steps": args.steps,
               "variants": {}}
    for inp, proj in VARIANTS:
        model = ensure_model(data, robot, proj, input=inp)
        d = drift(model, rest, args.steps)
        results["variants"][label(inp, proj)] = {
            "model": model.describe(),
            "deviation_norm": d.tolist(), "spectral_radius": model.spectral_radius(),
            "deviation_at": {str(k): float(d[k - 1]) for k in (10, 50, 200, 1000)
                             if k <= args.steps},
            "rms_point_distance_at_end": float(d[-1] / np.sqrt(rest.points.shape[0]))}
        print(f"{label(inp, proj):>24}: ‖ΔP‖ after 50 steps {d[min(49, d.size - 1)]:.3e} m, "
              f"after {args.steps}: {d[-1]:.3e} m (ρ(A) = {model.spectral_radius():.4f})",
              flush=True)
    write_results(results_folder(args), f"steady_state_error_{robot.name}", results, plot)
    return 0


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for name, v in results["variants"].items():
        d = np.array(v["deviation_norm"])
        ax.semilogy(np.arange(1, d.size + 1), d, label=name)
    ax.set_xlabel("time step (inputs held at zero)")
    ax.set_ylabel("‖predicted − rest shape‖_F [m]")
    ax.set_title(f"Koopman steady-state error from rest, {results['robot']}")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
