"""Study: would another structure of the learned strain model predict the inertial rod better?

The linear strain ARX model (:class:`rodocp.learned.StrainModel`) predicts the full-physics
2- and 3-segment rods too poorly for its RTI to come near the rod-model RTI (docs/learned.md).
This study fits, on the same strains of the same true robot's data, model structures that a
controller could use, and compares their held-out open-loop point errors 0.1 / 0.25 / 0.5 s
ahead (as ``StrainModel.open_loop_errors``: from the measured strains every 10 steps of the
held-out trajectories, the last 10 % of the data set, the data's own tensions):

* ``linear ARX``: the committed model's structure (one ridge least squares);
* ``piecewise ARX, K regions``: k-means (seeded) on the scaled current strains of the training
  rows, one ARX per region; the region of the prediction's start is kept over the horizon (an
  RTI's prediction stays linear);
* ``piecewise ARX, K regions, switching``: the region chosen again at every step (nonlinear);
* ``ARX + tension × strain``: the rows gain u_k ⊗ z_k, an input-dependent (bilinear) term.

With ``--closed-loop-targets N`` the RTI of the comparison (``StrainRTI``,
``STRAIN_RTI_SETTINGS``) also runs on the true robot, with the scenario's sensor noise, to N
tuning targets (seeds 100, 101, …; their noise from the runs of the same seeds): on the linear
ARX, and on each piecewise ARX with the region of the measured strains chosen again at every
re-plan (fresh sensitivities when it changes).

    python studies/strain_model_structure.py --data DATA --segments 2,3 --closed-loop-targets 6

``DATA`` is the comparison's data folder (``studies/control_quality.py --data``): true robot
0's data set and strain model are collected and fitted there if missing. Writes
strain_model_structure.json and .png to studies/results/learned.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import command, random_streams, study_parser, study_robot, write_results  # noqa: E402

from rodocp.learned import StrainRTI  # noqa: E402
from rodocp.learned.prediction import LearnedSim  # noqa: E402

HORIZONS = (10, 25, 50)
"""Prediction steps of the errors (0.1, 0.25 and 0.5 s at the data's 0.01 s step)."""
STRIDE = 10
"""Steps between two prediction starts along a held-out trajectory."""
TUNING_SEED = 100
"""The first tuning target (and noise run) of the closed loops."""


def linear_features(x: np.ndarray, z: np.ndarray, u: np.ndarray) -> np.ndarray:
    return x


def bilinear_features(x: np.ndarray, z: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The ARX row and u ⊗ z, for rows (n, ·) or one row."""
    return np.concatenate([x, (u[..., :, None] * z[..., None, :]).reshape(*x.shape[:-1], -1)],
                          axis=-1)


class Structure:
    """A fitted strain-model structure: gains per region, the regions' centres, features."""

    def __init__(self, name: str, gains: list[np.ndarray], centres: np.ndarray | None = None,
                 scale: np.ndarray | None = None, switching: bool = False,
                 features=linear_features):
        self.name, self.gains, self.centres, self.scale = name, gains, centres, scale
        self.switching, self.features = switching, features

    def region(self, z: np.ndarray) -> int:
        if self.centres is None:
            return 0
        return int(np.argmin(np.sum((z / self.scale - self.centres) ** 2, axis=1)))


def fit_structures(Z: np.ndarray, U: np.ndarray, delays: tuple[int, int], ridge: float,
                   regions: list[int], seed: int) -> list[Structure]:
    """Every structure of the study, fitted on training strains Z (N, T+1, nz) and inputs U."""
    from scipy.cluster.vq import kmeans2

    from rodocp.learned.model import arx_regression, ridge_least_squares

    na, nb = delays
    nz, m = Z.shape[2], U.shape[2]
    X, Y = arx_regression(Z, U, na, nb)
    current, tension = X[:, :nz], X[:, na * nz:na * nz + m]
    linear = ridge_least_squares(X, Y, ridge)
    out = [Structure("linear ARX", [linear])]
    scale = current.std(axis=0) + 1e-12
    rng = np.random.default_rng(seed)
    for K in regions:
        centres, label = kmeans2(current / scale, K, seed=rng, minit="++")
        # a region with too few rows for its regression keeps the linear model
        gains = [ridge_least_squares(X[label == c], Y[label == c], ridge)
                 if np.sum(label == c) > 3 * X.shape[1] else linear for c in range(K)]
        for switching in (False, True):
            out.append(Structure(f"piecewise ARX, {K} regions" + (", switching" if switching
                                                                  else ""),
                                 gains, centres, scale, switching))
    out.append(Structure("ARX + tension × strain",
                         [ridge_least_squares(bilinear_features(X, current, tension), Y, ridge)],
                         features=bilinear_features))
    return out


def held_out_errors(structure: Structure, kin, lengths: np.ndarray, points: np.ndarray,
                    Z: np.ndarray, U: np.ndarray, delays: tuple[int, int], dt: float) -> dict:
    """Median open-loop point RMS (mm) after each of :data:`HORIZONS` steps."""
    na, nb = delays
    k0, H = max(na, nb) - 1, max(HORIZONS)
    errors: dict[int, list[float]] = {h: [] for h in HORIZONS}
    for Yi, Zi, Ui in zip(points, Z, U, strict=True):
        Yi = Yi.reshape(len(Yi), -1)
        for k in range(k0, len(Ui) - H, STRIDE):
            strains = [Zi[k - i] for i in range(na)]  # newest first
            inputs = [Ui[k - j] for j in range(1, nb)]
            region = structure.region(Zi[k])
            predicted = []
            for h in range(H):
                u = Ui[k + h]
                if structure.switching:
                    region = structure.region(strains[0])
                x = structure.features(np.concatenate(strains + [u] + inputs), strains[0], u)
                strains = [structure.gains[region] @ x] + strains[:-1]
                inputs = ([u] + inputs)[:nb - 1]
                predicted.append(strains[0])
            P = kin.evaluate(np.array(predicted), lengths)
            for h in HORIZONS:
                e = (P[h - 1] - Yi[k + h]).reshape(-1, 3)
                errors[h].append(float(np.sqrt(np.mean(np.sum(e ** 2, axis=1)))))
    return {f"{h * dt:.2f} s": 1e3 * float(np.median(v)) for h, v in errors.items()}


def region_models(base, structure: Structure) -> list:
    """The strain models of a piecewise ARX structure's regions (``base`` with their gains)."""
    from rodocp.learned.model import arx_coefficients

    out = []
    for G in structure.gains:
        A_z, B_u = arx_coefficients(G, *base.delays)
        out.append(replace(base, A_z=A_z, B_u=B_u))
    return out


class RegionSwitchingRTI(StrainRTI):
    """:class:`~rodocp.learned.StrainRTI` on a piecewise ARX structure: at every re-plan its
    prediction takes the model of the region of the last measured strains."""

    def __init__(self, base, structure: Structure, **settings):
        self.models, self.structure = region_models(base, structure), structure
        super().__init__(self.models[0], **settings)
        self.sims = [LearnedSim(model, self.prediction.sim.substeps) for model in self.models]
        self.region, self.switches = 0, 0

    def _use(self, region: int) -> None:
        if region == self.region:
            return
        prediction, sim = self.prediction, self.sims[region]
        prediction.model = prediction.sim.model = self.strain_model = self.models[region]
        prediction.sim.A, prediction.sim.B, prediction.sim.E = sim.A, sim.B, sim.E
        prediction.__dict__.pop("_CA", None)  # the state sensitivity's powers of A
        self._explain = np.linalg.pinv(prediction.sim.C @ prediction.sim.E)
        self._linearization = None  # new sensitivities at this re-plan
        self.region, self.switches = region, self.switches + 1

    def control(self, measurement):
        if self.reference is not None and self._calls % self.substeps == 0 \
                and self._z is not None:
            self._use(self.structure.region(self._z))
        return super().control(measurement)


def closed_loops(plant, w, base, structures: list[Structure], targets: int, steps: int
                 ) -> dict:
    """Final RMS (mm) of the RTI on the linear ARX and on each frozen-region piecewise ARX
    (switching at re-plans), on the true robot to ``targets`` tuning targets."""
    from rodocp.compare.controllers import STRAIN_RTI_SETTINGS
    from rodocp.compare.world import DT, POINTS_PER_SEGMENT
    from rodocp.control import random_target, run_closed_loop
    from rodocp.random_streams import Stream
    from rodocp.sim import Simulator

    simulator = Simulator(plant, dt=DT)
    seeds = [TUNING_SEED + j for j in range(targets)]
    out = {}
    for s in structures:
        if s.features is not linear_features or s.switching:
            continue
        final, switches = [], []
        for seed in seeds:
            ctrl = (StrainRTI(base, **STRAIN_RTI_SETTINGS) if s.centres is None
                    else RegionSwitchingRTI(base, s, **STRAIN_RTI_SETTINGS))
            target = random_target(plant, seed, stream=Stream.TUNING_TARGETS,
                                   random_streams=w.random_streams)
            res = run_closed_loop(plant, ctrl, target, steps, simulator=simulator,
                                  sensor=w.sensor(POINTS_PER_SEGMENT, run=seed))
            final.append(float(res.final_rms_mm()))
            switches.append(int(getattr(ctrl, "switches", 0)))
        out[s.name] = {"seeds": seeds, "final_rms_mm": final,
                       "final_rms_mm_median": float(np.median(final)),
                       "region_switches": switches}
        print(f"  closed loop, {s.name:32s} median final RMS "
              f"{out[s.name]['final_rms_mm_median']:7.1f} mm", flush=True)
    return out


def study(data: Path, segments: int, dynamics: str, trajectories: int, regions: list[int],
          seed: int, targets: int = 0, steps: int = 200) -> dict:
    """The structures' held-out errors on true robot 0's data of one robot."""
    from rodocp.compare.data import ensure_true_data, ensure_true_model
    from rodocp.compare.settings import STRAIN_MODEL_SETTINGS
    from rodocp.compare.world import world
    from rodocp.dataset import TrajectoryDataset
    from rodocp.learned.model import dataset_strains

    w = world("realistic", 0, random_streams=random_streams())
    plant = w.true_robot(study_robot(segments, dynamics))
    path = ensure_true_data(data, plant, w, trajectories, workers=2)
    model = ensure_true_model(data, plant, w, trajectories, kind="strain")
    ds = TrajectoryDataset(path, plant)
    points, tensions = ds.array("points"), ds.array("tensions")
    kin, lengths, delays = model.kinematics, model.lengths, model.delays
    Z, _ = dataset_strains(kin, points, lengths, progress=True)
    U = tensions[:, 1:]
    held = int(model.provenance["validation_trajectories"])
    train, test = slice(0, len(Z) - held), slice(len(Z) - held, len(Z))
    rows = {}
    structures = fit_structures(Z[train], U[train], delays, STRAIN_MODEL_SETTINGS["ridge"],
                                regions, seed)
    for s in structures:
        rows[s.name] = held_out_errors(s, kin, lengths, points[test], Z[test], U[test], delays,
                                       model.dt)
        print(f"tendon_{segments}seg  {s.name:40s} "
              + "  ".join(f"{k}: {v:6.1f} mm" for k, v in rows[s.name].items()), flush=True)
    recorded = model.provenance.get("validation") or {}
    for h in HORIZONS:  # the same errors as the library's, for the same model
        ours, theirs = rows["linear ARX"][f"{h * model.dt:.2f} s"], recorded.get(f"h{h}_rms_mm")
        if theirs is not None and not np.isclose(ours, theirs, rtol=1e-6):
            raise RuntimeError(f"the linear ARX's held-out error {h} steps ahead, {ours:.6g} "
                               f"mm, is not the strain model's recorded {theirs:.6g} mm")
    out = {"robot": plant.name, "trajectories": int(len(Z)), "held_out": held,
           "delays": list(delays), "model_validation": model.provenance.get("validation"),
           "held_out_rms_mm": rows}
    if targets:
        out["closed_loop"] = closed_loops(plant, w, model, structures, targets, steps)
    return out


def plot(results: dict, path: Path) -> None:
    """Held-out error 0.25 s ahead per structure, one group of bars per robot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    robots = list(results["table"])
    names = list(results["table"][robots[0]]["held_out_rms_mm"])
    looped = [r for r in robots if results["table"][r].get("closed_loop")]
    fig, axes = plt.subplots(1, 2 if looped else 1, figsize=(14 if looped else 9, 4.2),
                             squeeze=False, layout="constrained")
    ax = axes[0, 0]
    width = 0.8 / len(names)
    colour = {name: f"C{i}" for i, name in enumerate(names)}  # the same in both panels
    top = 0.0
    for i, name in enumerate(names):
        values = [results["table"][r]["held_out_rms_mm"][name]["0.25 s"] for r in robots]
        ax.bar(np.arange(len(robots)) + i * width, values, width, label=name,
               color=colour[name])
        top = max(top, *values)
    ax.set_ylim(0, 1.5 * top)  # room for the legend
    ax.set_xticks(np.arange(len(robots)) + 0.4 - width / 2, robots)
    ax.set_ylabel("held-out open-loop RMS 0.25 s ahead [mm]")
    ax.set_title(f"Strain-model structures, {results['dynamics']} dynamics, true robot 0")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7, ncol=2, loc="upper left")
    if looped:
        ax = axes[0, 1]
        loop_names = list(results["table"][looped[0]]["closed_loop"])
        width = 0.8 / len(loop_names)
        for i, name in enumerate(loop_names):
            values = [results["table"][r]["closed_loop"][name]["final_rms_mm_median"]
                      for r in looped]
            ax.bar(np.arange(len(looped)) + i * width, values, width, label=name,
                   color=colour[name])
        ax.set_xticks(np.arange(len(looped)) + 0.4 - width / 2, looped)
        ax.set_ylabel("RTI on the model: median final RMS [mm]")
        ax.set_title(f"Closed loops on the true robot, {results['closed_loop_targets']} "
                     f"tuning targets, {results['steps']} steps")
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=7)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv=None) -> int:
    parser = study_parser(__doc__, data_help="the comparison's data folder")
    parser.add_argument("--segments", default="2,3")
    parser.add_argument("--regions", default="4,8,16", help="numbers of k-means regions")
    parser.add_argument("--seed", type=int, default=0, help="seed of the k-means start")
    parser.add_argument("--closed-loop-targets", type=int, default=0,
                        help="also run the RTI on the linear and piecewise models to this "
                             "many tuning targets (--steps steps)")
    parser.add_argument("--trajectories", type=int, default=None,
                        help="data trajectories per true robot (default: the comparison's)")
    parser.set_defaults(results="studies/results/learned")
    args = parser.parse_args(argv)
    from rodocp.compare.settings import DATA_TRAJECTORIES

    regions = [int(k) for k in args.regions.split(",")]
    trajectories = args.trajectories or DATA_TRAJECTORIES
    table = {f"tendon_{n}seg": study(Path(args.data), int(n), args.dynamics, trajectories,
                                     regions, args.seed, args.closed_loop_targets, args.steps)
             for n in args.segments.split(",")}
    results = {"command": command(argv), "dynamics": args.dynamics, "scenario": "realistic",
               "true_robot": 0, "trajectories": trajectories, "horizons_steps": list(HORIZONS),
               "stride": STRIDE,
               "regions": regions, "kmeans_seed": args.seed,
               "closed_loop_targets": args.closed_loop_targets, "steps": args.steps,
               "table": table}
    write_results(args.results, "strain_model_structure", results, plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
