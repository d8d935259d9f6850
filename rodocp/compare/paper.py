"""The paper's protocol: Koopman models fitted on the nominal robot's data, and the Koopman MPC
variants that the shape-control studies compare.

Unlike a :func:`~rodocp.compare.compare` run, whose models learn the scenario's true robots,
the paper fits one model per robot and lifting on ramp-and-hold data of the nominal robot
itself (``<data>/<name>.zarr``, :func:`dataset_path`, collected by ``rodocp collect``) and
controls that same robot. The models are cached in ``<data>/models/`` and checked against the
robot (its spec hash) when loaded.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from rodocp.compare.controllers import MPC_SETTINGS
from rodocp.random_streams import DISJOINT, Stream
from rodocp.robot import Robot

__all__ = ["VARIANTS", "variant_label", "FITS", "dataset_path", "model_path", "ensure_model",
           "lasso_alpha", "LASSO_ALPHAS", "LASSO_SELECTION_HORIZON", "KOOPMAN_CONTROLLERS",
           "PAPER_CONTROLLERS", "FEEDFORWARD", "LASSO_SUFFIX", "LASSO_CONTROLLERS", "NAMES",
           "tuned_settings", "mpc_settings", "controller_fit", "make_mpc", "closed_loop"]

FITS = ("least squares", "LASSO")
"""How the models are regressed: α = 0, or LASSO with α from :func:`lasso_alpha`."""
VARIANTS = [("u", False), ("u", True), ("delta", False), ("delta", True)]
"""The liftings the accuracy studies compare: (input, projection)."""
DELAYS = 2
POINTS_PER_SEGMENT = 10


def variant_label(inp: str, projection: bool) -> str:
    """A lifting's name in the results: "Δu, projected" etc."""
    return f"{'Δu' if inp == 'delta' else 'u'}, {'projected' if projection else 'not projected'}"


def _tag(robot: Robot) -> str:
    """A robot's name in file names: ``<N>seg`` for the paper's ``tendon_<N>seg``."""
    paper = f"tendon_{robot.num_segments}seg"
    return f"{robot.num_segments}seg" if robot.name == paper else robot.name


def dataset_path(data: str | Path, robot: Robot) -> Path:
    """The nominal robot's training data: ``<data>/<N>seg.zarr`` for the paper's robots,
    ``<data>/<name>.zarr`` for any other."""
    return Path(data) / f"{_tag(robot)}.zarr"


def model_path(data: str | Path, robot: Robot, projection: bool, input: str = "delta",
               fit: str = "least squares") -> Path:
    """The cached model of one robot and lifting in ``<data>/models``."""
    tag = "ls" if fit == "least squares" else "lasso"
    return (Path(data) / "models"
            / f"koopman_{_tag(robot)}_{input}_{'on' if projection else 'off'}_{tag}.npz")


def ensure_model(data: str | Path, robot: Robot, projection: bool, *, input: str = "delta",
                 fit: str = "least squares"):
    """The one Koopman model of a robot and lifting that every study uses.

    Fitted on all complete trajectories of :func:`dataset_path` (2 delays, 10 points per
    segment) and cached; a cached model of other data (another robot or dynamics) is an error.
    """
    from rodocp.dataset import TrajectoryDataset
    from rodocp.koopman import KoopmanModel, Lifting

    if fit not in FITS:
        raise ValueError(f"fit must be one of {FITS}, got {fit!r}")
    path = model_path(data, robot, projection, input, fit)
    if path.is_file():
        model = KoopmanModel.load(path)
        model.check_robot(robot)
        return model
    ds = TrajectoryDataset(dataset_path(data, robot), robot)
    lifting = Lifting(robot.num_segments, ds.settings["points_per_segment"], projection,
                      DELAYS, input)
    alpha = 0.0 if fit == "least squares" else lasso_alpha(data, robot)
    model = KoopmanModel.fit(ds, lifting, alpha=alpha, validation_fraction=0.0)
    model.save(path)
    return model


LASSO_ALPHAS = (1e-8, 1e-7, 1e-6, 1e-5, 1e-4)
"""Candidate L1 weights (per snapshot, scaled features) of the LASSO models."""
LASSO_SELECTION_HORIZON = 200
"""α is chosen on the open-loop prediction error at this horizon, the closed loops' length.
One-step residuals favour the smallest α, whose models can be unstable (ρ(A) = 1.46 on 1
segment at α = 1e-9); at horizon 50 an unstable 3-segment model (ρ(A) = 1.12, α = 1e-8) still
scored best and then diverged by horizon 197."""


def lasso_alpha(data: str | Path, robot: Robot) -> float:
    """The LASSO weight of a robot.

    The candidate whose projected Δu model, fitted on the first 90 % of the training
    trajectories, predicts the other 10 % best at :data:`LASSO_SELECTION_HORIZON` steps
    (world-frame MSE); never the held-out test data or a study's targets. Cached in
    ``<data>/models/lasso_alpha_<N>seg.json`` with every candidate's score, spectral radius
    and fit time.
    """
    from rodocp.dataset import TrajectoryDataset
    from rodocp.koopman import KoopmanModel, Lifting
    from rodocp.koopman.evaluation import prediction_errors

    path = Path(data) / "models" / f"lasso_alpha_{_tag(robot)}.json"
    if path.is_file():
        return float(json.loads(path.read_text())["alpha"])
    ds = TrajectoryDataset(dataset_path(data, robot), robot)
    lifting = Lifting(robot.num_segments, ds.settings["points_per_segment"], True, DELAYS,
                      "delta")
    val = ds.complete[-int(round(0.1 * ds.complete.size)):]
    scores, t0 = {}, time.perf_counter()
    for alpha in LASSO_ALPHAS:
        model = KoopmanModel.fit(ds, lifting, alpha=alpha, validation_fraction=0.1)
        with np.errstate(over="ignore", invalid="ignore"):  # diverging candidates
            err, _ = prediction_errors(model, ds, LASSO_SELECTION_HORIZON, indices=val)
        scores[f"{alpha:g}"] = {"validation_mse_at_horizon": float(err[:, -1].mean()),
                                "one_step_validation_mse": model.provenance["validation_mse"],
                                "spectral_radius": model.spectral_radius(),
                                "fit_seconds": model.provenance["fit_seconds"]}
        print(f"{robot.name} LASSO α = {alpha:g}: validation MSE @{LASSO_SELECTION_HORIZON} "
              f"{err[:, -1].mean():.3e}, ρ(A) = {model.spectral_radius():.4f}", flush=True)
    # a diverging model's error overflows to inf or NaN: never the best
    best = min(scores, key=lambda a: np.nan_to_num(scores[a]["validation_mse_at_horizon"],
                                                   nan=np.inf))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"alpha": float(best), "horizon": LASSO_SELECTION_HORIZON,
                                "candidates": scores, "seconds": time.perf_counter() - t0,
                                "dataset": str(ds.path), "validation_trajectories": len(val)},
                               indent=1))
    return float(best)


# -- the Koopman MPC variants of the shape-control studies ------------------------------------
KOOPMAN_CONTROLLERS = {  # name: (projection, Q preset, extra LinearMPC settings)
    "not projected, weighted Q": (False, "weighted", {}),
    "projected, Q = 20 I": (True, "identity", {}),
    "projected, weighted Q": (True, "weighted", {}),
    # beyond the paper (issue #8): the input-disturbance observer, gain chosen on seeds 1000+
    "projected, Q = 20 I, offset-free": (True, "identity", {"offset_free": 0.02}),
    "projected, weighted Q, offset-free": (True, "weighted", {"offset_free": 0.02}),
    # an oracle pregain: the input reference is the target's own tensions (what a perfect
    # static map's inverse would give); w = r, not tuned
    "projected, Q = 20 I, pregain": (True, "identity", {"input_target_weight": 300.0}),
    # the paper's projected controllers with R and H chosen per robot on tuning targets
    # (studies/mpc_tuning.py; the paper gives no R)
    "projected, Q = 20 I, tuned R": (True, "identity", {"tuned_from": "projected, Q = 20 I"}),
    "projected, weighted Q, tuned R": (True, "weighted",
                                       {"tuned_from": "projected, weighted Q"}),
    # both: the tuned controller with the observer (gain as above, not re-tuned)
    "projected, weighted Q, tuned R, offset-free": (
        True, "weighted", {"tuned_from": "projected, weighted Q", "offset_free": 0.02}),
}
PAPER_CONTROLLERS = list(KOOPMAN_CONTROLLERS)[:3]
FEEDFORWARD = "open loop: target tensions"
"""Baseline without feedback (rodocp.control.TargetTensions): how fast the rod itself settles."""
LASSO_SUFFIX = ", LASSO"
"""A controller name ending in this uses the LASSO model instead of least squares."""
LASSO_CONTROLLERS = [f"{c}{LASSO_SUFFIX}" for c in PAPER_CONTROLLERS[1:]]
"""The projected paper controllers with the LASSO model (the paper's regression)."""
NAMES = [*KOOPMAN_CONTROLLERS, *LASSO_CONTROLLERS, FEEDFORWARD]


def tuned_settings(robot_name: str, controller: str, results_file: Path) -> dict:
    """The ``{"r", "horizon", "blocks"}`` that studies/mpc_tuning.py chose for one robot and
    projected paper controller (the best median reduction on its tuning targets)."""
    results_file = Path(results_file)
    if not results_file.is_file():
        raise FileNotFoundError(f"{results_file} not found: run studies/mpc_tuning.py first")
    best = json.loads(results_file.read_text())["best"]
    try:
        row = best[robot_name][controller]
    except KeyError:
        raise KeyError(f"{results_file} has no tuned setting for {robot_name} and "
                       f"{controller!r}") from None
    return {"r": row["r"], "horizon": row["horizon"], "blocks": "auto"}


def mpc_settings(robot: Robot, controller: str, tuning: Path | None = None,
                 override: dict | None = None) -> tuple[bool, str, dict]:
    """(projection, Q preset, LinearMPC keyword settings) of a named controller on a robot:
    :data:`~rodocp.compare.controllers.MPC_SETTINGS` with the controller's extras, then its R
    and H tuned in ``tuning`` (an mpc_tuning results file) or, if given, ``override`` (the
    tuning file is then not read)."""
    projection, q, extra = KOOPMAN_CONTROLLERS[controller]
    extra = dict(extra)
    base = extra.pop("tuned_from", None)
    if base and override is None and tuning is None:
        raise ValueError(f"{controller!r} needs the tuning results (mpc_tuning.json)")
    tuned = tuned_settings(robot.name, base, tuning) if base and override is None else {}
    return projection, q, {**MPC_SETTINGS, **extra, **tuned, **(override or {})}


def controller_fit(controller: str) -> tuple[str, str]:
    """(base controller name, "least squares" | "LASSO") of a controller name."""
    if controller.endswith(LASSO_SUFFIX):
        return controller[:-len(LASSO_SUFFIX)], "LASSO"
    return controller, "least squares"


def make_mpc(data: str | Path, robot: Robot, controller: str, tuning: Path | None = None):
    """The LinearMPC of a named controller on a robot, with its (cached or fitted) model."""
    from rodocp.control import LinearMPC

    base, fit = controller_fit(controller)
    projection, q, settings = mpc_settings(robot, base, tuning)
    model = ensure_model(data, robot, projection, fit=fit)
    return LinearMPC(model, q=q, **settings)


_CACHE: dict = {}


def closed_loop(data: str | Path, robot: Robot, controller: str, seed: int, steps: int, *,
                tuning: Path | None = None, model_file: Path | None = None,
                settings: dict | None = None, tuning_target: bool = False,
                random_streams: str = DISJOINT):
    """One closed loop of ``controller`` on ``robot`` to target ``seed``.

    Simulators and MPCs are cached per process. ``tuning``: the mpc_tuning results file (the
    "tuned R" controllers read it); ``model_file``: another model than the protocol's own;
    ``settings``: LinearMPC settings replacing the controller's (a "tuned R" controller's are
    then not read from the tuning file); ``tuning_target``: the target is a tuning target (its
    own random stream).
    """
    from rodocp.control import LinearMPC, TargetTensions, random_target, run_closed_loop
    from rodocp.koopman import KoopmanModel
    from rodocp.sim import Simulator

    sim_key = ("sim", robot.spec_hash())
    if sim_key not in _CACHE:
        _CACHE[sim_key] = Simulator(robot, dt=0.01)
    sim = _CACHE[sim_key]
    target = random_target(robot, seed, random_streams=random_streams,
                           stream=Stream.TUNING_TARGETS if tuning_target else Stream.TARGETS)
    if controller == FEEDFORWARD:
        return run_closed_loop(robot, TargetTensions(robot.num_tendons), target, steps,
                               simulator=sim)
    base, fit = controller_fit(controller)
    projection, q, mpc = mpc_settings(robot, base, tuning, override=settings)
    path = model_file or model_path(data, robot, projection, fit=fit)
    key = ("mpc", robot.spec_hash(), controller, str(path), repr(sorted(mpc.items())))
    if key not in _CACHE:
        model = (KoopmanModel.load(model_file) if model_file else
                 ensure_model(data, robot, projection, fit=fit))
        _CACHE[key] = LinearMPC(model, q=q, **mpc)
    _CACHE[key].input_target = target.tensions
    return run_closed_loop(robot, _CACHE[key], target, steps, simulator=sim)
