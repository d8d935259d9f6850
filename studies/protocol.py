"""The study protocol: scenarios and true robots, targets, data and models, controllers, metrics.

One home for what the comparison studies share (issue #28):

* **the world** (:func:`world`): a named scenario (``ideal``, ``noisy``, ``mismatch``,
  ``realistic``, :mod:`rodocp.control.scenario`) and :data:`TRUE_ROBOTS` seeded true robots per
  nominal robot; target seed ``s`` is run on true robot ``s mod TRUE_ROBOTS``, so that a result
  is not one lucky draw;
* **targets**: the true robot's own static shape at tensions U(0, 8) N seeded by the target
  seed (:func:`rodocp.control.random_target`);
* **data and models**: a data-driven controller's Koopman model is fitted on data collected
  from the *true* robot, with the scenario's sensor noise in them (:data:`DATA_TRAJECTORIES`), as on
  hardware; cached per true robot under ``<data>/<world key>/``;
* **controllers** (:data:`CONTROLLERS`): every model-based controller is built from the
  **nominal** robot (NMPC, RTI, quasi-static, and the open loop, whose tensions are the nominal
  robot's inverse statics of the target); the oracle holds the true robot's own target
  tensions;
* **metrics** (:func:`summarize_runs`): the final RMS shape error in mm (mean over the last
  :data:`~rodocp.control.closed_loop.FINAL_WINDOW` steps), the steps until it stays within
  2 mm, the compute per step and the runs an error stopped; reductions are capped at the floor
  (:func:`floor_mse`).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from common import (
    RESULTS_BY_DYNAMICS,
    add_logged_options,
    counter_totals,
    random_streams,
    study_parser,
    study_robot,
)

from rodocp.random_streams import Stream

TRUE_ROBOTS = 3
"""True robots per nominal robot (seeds 0, 1, 2 of the scenario)."""
POINTS_PER_SEGMENT = 10
DT = 0.01

MPC_SETTINGS = {"horizon": 60, "blocks": [5, 5, 10, 20, 20], "r": 300.0, "u_max": 8.0}
"""Chosen on tuning targets (seeds 1000–1002, disjoint from the study's) of the 1- and
2-segment robots; see the module docstring of rodocp.control.linear_mpc."""
OFFSET_FREE_GAIN = 0.03
"""Gain β of the offset-free Koopman MPC's integral action (``LinearMPC(integral=β)``). Tried:
0.01, 0.03, 0.1 on 1 segment (5 targets of true robot 0: 4.7, 0.42, 2.4 mm median final RMS)
and 0.03, 0.06 on 2 segments (4 targets: 1.3, 0.96 mm); those targets are among the study's,
so its figures are tuned in-sample (the docs say so where they show them)."""
OBSERVER_GAIN = 0.02
"""Gain of the input-disturbance observer (``LinearMPC(offset_free=β)``, the ideal scenario's
offset-free controller of studies/offset_free.py)."""
NMPC_SETTINGS = {"dt": 0.02, "horizon": 25, "blocks": "auto", "du_max": 1.0, "r": 30.0,
                 "q": "weighted", "max_iter": 10}
"""NonlinearMPC's defaults, written out so the results record them: 0.5 s horizon of 0.02 s
steps in blocks 1, 1, 1, 1, 1, 5, 5, 5, 5, |Δu| ≤ 1 N per step, r = 30."""
RTI_SETTINGS = {k: v for k, v in NMPC_SETTINGS.items() if k != "max_iter"}
"""The real-time iteration's settings: the NMPC's problem, one QP per re-plan (OSQP)."""
RTI_SHORT_SETTINGS = dict(RTI_SETTINGS, horizon=15, nodes_per_segment=3, solver="qpoases")
"""A smaller real-time iteration: a 3-node model, 15 prediction steps (0.3 s) and its QP by
qpOASES (the fastest setting of ``benchmarks/nmpc.py``'s sweep)."""
RTI_MULTI_SETTINGS = dict(RTI_SETTINGS, refresh=3)
"""The multi-level real-time iteration (issue #29): the RTI's problem with the sensitivities
refreshed every 3 re-plans (``rodocp demo --nmpc rti``'s)."""


DATA_TRAJECTORIES = 160
"""Ramp-and-hold trajectories collected from each true robot for its Koopman model (the
issue's first try used 160; the paper 480)."""
DATA_STEPS = 250


# -- the studies' shared Koopman models (fitted on the nominal robot's data) ------------------
FITS = ("least squares", "LASSO")
"""How the studies' Koopman models are regressed: α = 0, or LASSO with α from
:func:`lasso_alpha`."""


VARIANTS = [("u", False), ("u", True), ("delta", False), ("delta", True)]
"""The liftings the accuracy studies compare: (input, projection)."""


def label(inp: str, projection: bool) -> str:
    """A lifting's name in the results: "Δu, projected" etc."""
    return f"{'Δu' if inp == 'delta' else 'u'}, {'projected' if projection else 'not projected'}"


def model_path(data: Path, segments: int, projection: bool, input: str = "delta",
               fit: str = "least squares") -> Path:
    """The cached model of one robot and lifting in ``<data>/models``."""
    tag = "ls" if fit == "least squares" else "lasso"
    return (Path(data) / "models"
            / f"koopman_{segments}seg_{input}_{'on' if projection else 'off'}_{tag}.npz")


def ensure_model(data: Path, segments: int, projection: bool, *, dynamics: str,
                 input: str = "delta", fit: str = "least squares"):
    """The one Koopman model of a robot, dynamics and lifting that every study uses: fitted
    on all complete trajectories of ``<data>/<N>seg.zarr`` (2 delays, 10 points per segment)
    and cached. A cached model of other data (another robot or dynamics) is an error."""
    from rodocp.dataset import TrajectoryDataset
    from rodocp.koopman import KoopmanModel, Lifting

    if fit not in FITS:
        raise ValueError(f"fit must be one of {FITS}, got {fit!r}")
    robot = study_robot(segments, dynamics)
    path = model_path(data, segments, projection, input, fit)
    if path.is_file():
        model = KoopmanModel.load(path)
        model.check_robot(robot)
        return model
    ds = TrajectoryDataset(Path(data) / f"{segments}seg.zarr", robot)
    lifting = Lifting(segments, ds.settings["points_per_segment"], projection, 2, input)
    alpha = 0.0 if fit == "least squares" else lasso_alpha(data, segments, dynamics)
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


def lasso_alpha(data: Path, segments: int, dynamics: str) -> float:
    """The LASSO weight of a robot: the candidate whose projected Δu model, fitted on the
    first 90 % of the training trajectories, predicts the other 10 % best at
    :data:`LASSO_SELECTION_HORIZON` steps (world-frame MSE); never the held-out test data or a
    study's targets. Cached in ``<data>/models/lasso_alpha_<N>seg.json`` with every
    candidate's score, spectral radius and fit time."""
    import time

    from rodocp.dataset import TrajectoryDataset
    from rodocp.koopman import KoopmanModel, Lifting
    from rodocp.koopman.evaluation import prediction_errors

    path = Path(data) / "models" / f"lasso_alpha_{segments}seg.json"
    if path.is_file():
        return float(json.loads(path.read_text())["alpha"])
    robot = study_robot(segments, dynamics)
    ds = TrajectoryDataset(Path(data) / f"{segments}seg.zarr", robot)
    lifting = Lifting(segments, ds.settings["points_per_segment"], True, 2, "delta")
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
        print(f"tendon_{segments}seg LASSO α = {alpha:g}: validation MSE @"
              f"{LASSO_SELECTION_HORIZON} {err[:, -1].mean():.3e}, ρ(A) = "
              f"{model.spectral_radius():.4f}", flush=True)
    # a diverging model's error overflows to inf or NaN: never the best
    best = min(scores, key=lambda a: np.nan_to_num(scores[a]["validation_mse_at_horizon"],
                                                   nan=np.inf))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"alpha": float(best), "horizon": LASSO_SELECTION_HORIZON,
                                "candidates": scores, "seconds": time.perf_counter() - t0,
                                "dataset": str(ds.path), "validation_trajectories": len(val)},
                               indent=1))
    return float(best)



# -- the Koopman MPC variants of shape_control and the studies built on it -------------------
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


def tuning_results(dynamics: str) -> Path:
    """The mpc_tuning results of one rod dynamics (the "tuned R" controllers read them)."""
    return RESULTS_BY_DYNAMICS[dynamics] / "mpc_tuning.json"


def tuned_settings(segments: int, controller: str, results_file: Path) -> dict:
    """The ``{"r", "horizon", "blocks"}`` that studies/mpc_tuning.py chose for one robot and
    projected paper controller (the best median reduction on its tuning targets)."""
    if not results_file.is_file():
        raise FileNotFoundError(f"{results_file} not found: run studies/mpc_tuning.py first")
    best = json.loads(results_file.read_text())["best"]
    try:
        row = best[f"tendon_{segments}seg"][controller]
    except KeyError:
        raise KeyError(f"{results_file} has no tuned setting for {segments} segments and "
                       f"{controller!r}") from None
    return {"r": row["r"], "horizon": row["horizon"], "blocks": "auto"}


_CACHE: dict = {}


def mpc_settings(segments: int, controller: str, tuning: Path | None = None,
                 override: dict | None = None) -> tuple[bool, str, dict]:
    """(projection, Q preset, LinearMPC keyword settings) of a named controller on a robot:
    :data:`MPC_SETTINGS` with the controller's extras, then its R and H tuned in ``tuning``
    or, if given, ``override`` (the tuning file is then not read)."""
    projection, q, extra = KOOPMAN_CONTROLLERS[controller]
    extra = dict(extra)
    base = extra.pop("tuned_from", None)
    if base and override is None and tuning is None:
        raise ValueError(f"{controller!r} needs the tuning results (mpc_tuning.json)")
    tuned = tuned_settings(segments, base, tuning) if base and override is None else {}
    return projection, q, {**MPC_SETTINGS, **extra, **tuned, **(override or {})}


def controller_fit(controller: str) -> tuple[str, str]:
    """(base controller name, "least squares" | "LASSO") of a study controller name."""
    if controller.endswith(LASSO_SUFFIX):
        return controller[:-len(LASSO_SUFFIX)], "LASSO"
    return controller, "least squares"


def make_mpc(data: Path, segments: int, controller: str, dynamics: str):
    """The LinearMPC of a named controller on a robot, with its (cached or fitted) model."""
    from rodocp.control import LinearMPC

    base, fit = controller_fit(controller)
    projection, q, settings = mpc_settings(segments, base, tuning_results(dynamics))
    model = ensure_model(data, segments, projection, dynamics=dynamics, fit=fit)
    return LinearMPC(model, q=q, **settings)


def closed_loop(data: Path, segments: int, controller: str, seed: int, steps: int,
                dynamics: str, model_file: Path | None = None, settings: dict | None = None,
                tuning: bool = False):
    """One closed loop of ``controller`` to target ``seed`` (worker process; simulators and
    MPCs are cached per process). ``model_file``: another model than the study's own;
    ``settings``: LinearMPC settings replacing the controller's (a "tuned R" controller's are
    then not read from the tuning file); ``tuning``: a tuning target (its own stream)."""
    import rodocp
    from rodocp.control import LinearMPC, TargetTensions, random_target, run_closed_loop
    from rodocp.koopman import KoopmanModel

    robot = study_robot(segments, dynamics)
    if ("sim", segments, dynamics) not in _CACHE:
        _CACHE["sim", segments, dynamics] = rodocp.Simulator(robot, dt=0.01)
    sim = _CACHE["sim", segments, dynamics]
    target = random_target(robot, seed, random_streams=random_streams(),
                           stream=Stream.TUNING_TARGETS if tuning else Stream.TARGETS)
    if controller == FEEDFORWARD:
        return run_closed_loop(robot, TargetTensions(robot.num_tendons), target, steps,
                               simulator=sim)
    base, fit = controller_fit(controller)
    projection, q, settings = mpc_settings(segments, base, tuning_results(dynamics),
                                           override=settings)
    path = model_file or model_path(data, segments, projection, fit=fit)
    key = ("mpc", segments, controller, str(path), repr(sorted(settings.items())))
    if key not in _CACHE:
        model = (KoopmanModel.load(model_file) if model_file else
                 ensure_model(data, segments, projection, dynamics=dynamics, fit=fit))
        _CACHE[key] = LinearMPC(model, q=q, **settings)
    _CACHE[key].input_target = target.tensions
    return run_closed_loop(robot, _CACHE[key], target, steps, simulator=sim)


def run_koopman_target(item: tuple) -> dict:
    """One closed loop of the study, as a JSON-able record."""
    # settings: resolved by main()
    data, segments, controller, seed, steps, settings, dynamics = item
    res = closed_loop(Path(data), segments, controller, seed, steps, dynamics,
                      settings=settings)
    out = {"segments": segments, "controller": controller, "seed": seed, **res.summary(),
           "mse": res.mse.tolist(), "solve_seconds": res.solve_seconds.tolist(),
           "sim_ms_median": 1e3 * float(np.median(res.sim_seconds))}
    if settings:
        out["settings"] = settings
    return out


def protocol_parser(doc: str) -> argparse.ArgumentParser:
    """Options of the shape_control protocol (shared with offset_free)."""
    parser = study_parser(doc, "folder with <N>seg.zarr datasets")
    parser.add_argument("--segments", default="1,2,3,4,5")
    parser.add_argument("--targets", type=int, default=200)
    add_logged_options(parser, also_from=True)  # the log is shared with offset_free
    return parser



# -- the comparison of controllers in a scenario (control_quality) ----------------------------
@dataclass(frozen=True)
class ControllerSpec:
    """A study controller: whether it is data-driven, and an oracle (knows the true robot)."""

    data_driven: bool
    description: str
    oracle: bool = False


KOOPMAN = "Koopman MPC"
OFFSET_FREE = "offset-free Koopman MPC"
OBSERVER = "Koopman MPC, input-disturbance observer"
NMPC = "NMPC (IPOPT), 5 nodes/segment"
RTI = "NMPC, RTI, 5 nodes/segment"
RTI_SHORT = "NMPC, RTI, 3 nodes/segment, 0.3 s horizon, qpOASES"
RTI_MULTI = "NMPC, RTI, 5 nodes/segment, refresh 3"
RTI_VARIANTS = {RTI: dict(RTI_SETTINGS, nodes_per_segment=5), RTI_SHORT: RTI_SHORT_SETTINGS,
                RTI_MULTI: dict(RTI_MULTI_SETTINGS, nodes_per_segment=5)}
"""``RealTimeNMPC``'s arguments (besides the robot) of every real-time iteration the studies
name."""
QUASI_STATIC = "quasi-static"
OPEN_LOOP = "open loop"
ORACLE = "oracle: true target tensions"
CONTROLLERS = {
    KOOPMAN: ControllerSpec(True, "projected Δu Koopman model (2 delays, least squares), "
                                  "weighted Q, LinearMPC(MPC_SETTINGS)"),
    OFFSET_FREE: ControllerSpec(True, f"the Koopman MPC with integral action on the measured "
                                      f"shape error (integral={OFFSET_FREE_GAIN})"),
    OBSERVER: ControllerSpec(True, f"the Koopman MPC with an input-disturbance observer "
                                   f"(offset_free={OBSERVER_GAIN})"),
    NMPC: ControllerSpec(False, "NonlinearMPC(nominal robot, 5 nodes/segment, NMPC_SETTINGS)"),
    RTI: ControllerSpec(False, "RealTimeNMPC(nominal robot, 5 nodes/segment, RTI_SETTINGS)"),
    RTI_SHORT: ControllerSpec(False, "RealTimeNMPC(nominal robot, RTI_SHORT_SETTINGS)"),
    RTI_MULTI: ControllerSpec(False, "RealTimeNMPC(nominal robot, 5 nodes/segment, "
                                     "RTI_MULTI_SETTINGS): sensitivities every 3 re-plans"),
    QUASI_STATIC: ControllerSpec(False, "QuasiStaticController(nominal robot): inverse "
                                        "statics by IPOPT every step, feed-forward (it "
                                        "never reads the measurement)"),
    OPEN_LOOP: ControllerSpec(False, "holds the nominal robot's inverse statics of the "
                                     "target from the first step"),
    ORACLE: ControllerSpec(False, "holds the true robot's own target tensions (an oracle: "
                                  "no real controller knows them)", oracle=True),
}
"""The controllers of the comparison studies, by name."""


def world(scenario_name: str, target_seed: int, *, mismatch: float | None = None,
          payload_g: float | None = None):
    """The scenario of target ``target_seed``: its true robot is number
    ``target_seed mod TRUE_ROBOTS``; ``mismatch`` and ``payload_g`` override the named
    scenario's (the mismatch sweep)."""
    from rodocp.control.scenario import scenario

    w = scenario(scenario_name, int(target_seed) % TRUE_ROBOTS, random_streams())
    if mismatch is not None:
        w = replace(w, mismatch=float(mismatch))
    if payload_g is not None:
        w = replace(w, payload_g=float(payload_g))
    return w


def world_key(w) -> str:
    """Folder name of a world's data and models: what the plant and the sensor are (the
    scenario's name does not matter: ``ideal`` and ``noisy`` share a plant, and a world without
    parameter errors has one true robot, the nominal one)."""
    if w.mismatch > 0:
        robot = f"true{w.seed}_m{w.mismatch:g}_p{w.payload_g:g}g"
    else:  # every seed gives the same plant
        robot = f"nominal_p{w.payload_g:g}g" if w.payload_g > 0 else "nominal"
    return f"{robot}_noise{w.noise_mm:g}mm"


def true_robot(segments: int, dynamics: str, w):
    """(nominal robot, true robot) of a world."""
    nominal = study_robot(segments, dynamics)
    return nominal, w.true_robot(nominal)


def data_path(data: Path, segments: int, dynamics: str, w, trajectories: int) -> Path:
    """The data set of a world's true robot (collected by :func:`ensure_true_data`)."""
    return Path(data) / f"{world_key(w)}_{trajectories}traj" / f"{segments}seg_{dynamics}.zarr"


def ensure_true_data(data: Path, segments: int, dynamics: str, w, trajectories: int,
                workers: int = 1) -> Path:
    """Collect (or resume) the true robot's ramp-and-hold data with the world's sensor
    noise: ``trajectories`` of :data:`DATA_STEPS` steps, seed = the true robot's number."""
    from rodocp.collect import CollectionSettings, collect
    from rodocp.dataset import TrajectoryDataset

    _, plant = true_robot(segments, dynamics, w)
    path = data_path(data, segments, dynamics, w, trajectories)
    settings = CollectionSettings(trajectories=trajectories, steps=DATA_STEPS,
                                  seed=w.seed, noise_mm=w.noise_mm,
                                  random_streams=w.random_streams)
    if path.exists():
        ds = TrajectoryDataset(path, plant)
        if ds.complete.size + len(ds.failures) >= trajectories:
            return path
    print(f"collecting {trajectories} trajectories of {plant.name} ({dynamics} "
          f"dynamics, noise {w.noise_mm:g} mm) into {path}", flush=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    collect(plant, path, settings, workers=workers, resume=path.exists(), progress=False)
    return path


def true_model_file(data: Path, segments: int, dynamics: str, w, trajectories: int) -> Path:
    """The cached Koopman model of a world's true robot (:func:`ensure_true_model`)."""
    return data_path(data, segments, dynamics, w, trajectories).with_name(
        f"koopman_{segments}seg_{dynamics}.npz")


def ensure_true_model(data: Path, segments: int, dynamics: str, w, trajectories: int):
    """The Koopman model of a world's true robot: projected, Δu input, 2 delays, least
    squares, fitted on all its data (cached beside the data)."""
    from rodocp.dataset import TrajectoryDataset
    from rodocp.koopman import KoopmanModel, Lifting

    _, plant = true_robot(segments, dynamics, w)
    path = true_model_file(data, segments, dynamics, w, trajectories)
    if path.is_file():
        model = KoopmanModel.load(path)
        model.check_robot(plant)
        return model
    ds = TrajectoryDataset(data_path(data, segments, dynamics, w, trajectories), plant)
    lifting = Lifting(segments, POINTS_PER_SEGMENT, True, 2, "delta")
    model = KoopmanModel.fit(ds, lifting, alpha=0.0, validation_fraction=0.0)
    model.save(path)
    return model


def make_controller(name: str, data: Path, segments: int, dynamics: str, w, target,
                    trajectories: int = DATA_TRAJECTORIES):
    """A study controller for one run (see :data:`CONTROLLERS` for what each is built from)."""
    from rodocp.control import (
        LinearMPC,
        QuasiStaticController,
        RealTimeNMPC,
        TargetTensions,
    )
    from rodocp.control.nmpc import NonlinearMPC
    from rodocp.control.quasi_static import inverse_statics

    nominal, plant = true_robot(segments, dynamics, w)
    if name in (KOOPMAN, OFFSET_FREE, OBSERVER):
        model = ensure_true_model(data, segments, dynamics, w, trajectories)
        extra = ({"integral": OFFSET_FREE_GAIN} if name == OFFSET_FREE
                 else {"offset_free": OBSERVER_GAIN} if name == OBSERVER else {})
        return LinearMPC(model, q="weighted", **MPC_SETTINGS, **extra)
    if name == NMPC:
        return NonlinearMPC(nominal, nodes_per_segment=5, **NMPC_SETTINGS)
    if name in RTI_VARIANTS:
        return RealTimeNMPC(nominal, **RTI_VARIANTS[name])
    if name == QUASI_STATIC:
        return QuasiStaticController(nominal)
    if name == OPEN_LOOP:
        u, _ = inverse_statics(nominal, target.points)
        return TargetTensions(nominal.num_tendons, u)
    if name == ORACLE:
        return TargetTensions(plant.num_tendons)
    raise ValueError(f"unknown controller {name!r}; known: {list(CONTROLLERS)}")


def reusable(name: str) -> bool:
    """Whether a controller may be reused across runs of one process (its reset starts it
    afresh); the open loop is made for its target."""
    return name not in (OPEN_LOOP, ORACLE)


_CACHE: dict = {}


def run_target(data: Path, segments: int, dynamics: str, name: str, seed: int, steps: int,
               w, trajectories: int = DATA_TRAJECTORIES, exact_sensor: bool = False) -> dict:
    """One closed loop of ``name`` towards target ``seed`` of the world ``w`` (its true robot
    and sensor), as a JSON-able record; simulators and controllers are cached per process.
    ``exact_sensor``: the controller measures exactly (its model still comes from the world's
    noisy data), which separates what the noise costs at run time."""
    import time

    import rodocp
    from rodocp.control import random_target, run_closed_loop
    from rodocp.rod.statics import StaticsError

    t0 = time.perf_counter()
    _, plant = true_robot(segments, dynamics, w)
    sim_key = ("sim", plant.spec_hash())
    if sim_key not in _CACHE:
        _CACHE[sim_key] = rodocp.Simulator(plant, dt=DT)
    try:
        target = random_target(plant, seed, random_streams=w.random_streams)
    except StaticsError as exc:  # no target to run to: a failed run, with the reason
        return {"segments": segments, "controller": name, "seed": seed,
                "true_robot": w.seed, "world": world_key(w),
                "wall_seconds": round(time.perf_counter() - t0, 2),
                "error": f"target: {exc}", "final_rms_mm": None, "settle_steps": None,
                "initial_mse": None, "final_mse": None, "failed_solves": 0,
                "solve_ms_median": 0.0, "rms_mm": [], "solves_seconds": []}
    # a data-driven controller is its model's: of this true robot (its parameters, not its
    # name, which the random-stream layouts share) and of this data folder
    key = (name, segments, dynamics,
           (plant.spec_hash(), str(data)) if CONTROLLERS[name].data_driven else "")
    if not reusable(name) or key not in _CACHE:
        ctrl = make_controller(name, data, segments, dynamics, w, target, trajectories)
        if reusable(name):
            _CACHE[key] = ctrl
    else:
        ctrl = _CACHE[key]
    res = run_closed_loop(plant, ctrl, target, steps, simulator=_CACHE[sim_key],
                          sensor=None if exact_sensor else w.sensor(POINTS_PER_SEGMENT, run=seed))
    return _record(name, segments, seed, w, ctrl, res, time.perf_counter() - t0)


def _record(name: str, segments: int, seed: int, w, ctrl, res, seconds: float) -> dict:
    rms_mm = 1e3 * np.sqrt(res.mse)
    return {"segments": segments, "controller": name, "seed": seed,
            "true_robot": w.seed, "world": world_key(w), "wall_seconds": round(seconds, 2),
            **res.summary(),
            "rms_mm": np.round(rms_mm, 4).tolist(),
            "solves_seconds": res.solves.tolist(),
            "sim_seconds": float(np.sum(res.sim_seconds))}


FLOOR_RMS_MM_IDEAL = 1e-3
"""Below 1 µm RMS an ideal-scenario error says only that the loop met the solver's tolerance:
tables write "≤ floor" there."""


def floor_rms_mm(noise_mm: float) -> float:
    """The smallest RMS shape error a table shows: the sensor noise σ (the MSE floor σ² of
    issue #28), or :data:`FLOOR_RMS_MM_IDEAL` without noise."""
    return max(float(noise_mm), FLOOR_RMS_MM_IDEAL)


def floor_mse(noise_mm: float) -> float:
    """Floor of the shape MSE, m² (:func:`floor_rms_mm` squared)."""
    return (1e-3 * floor_rms_mm(noise_mm)) ** 2


def summarize_runs(rs: list[dict], noise_mm: float) -> dict:
    """One table row from the runs of one controller on one robot: median and p90 over
    targets of the final RMS error (mm), the median steps to stay within 2 mm (null if most
    runs never do), the compute per step, and the failed runs (stopped by an error; their
    errors are left out of the RMS figures)."""
    failed = [r for r in rs if r["error"]]
    ok = [r for r in rs if not r["error"]]
    if not ok:  # every run failed: nothing to measure
        return {"runs": len(rs), "failed_runs": len(failed), "seeds": [r["seed"] for r in rs],
                "final_rms_mm_median": None, "final_rms_mm_p90": None,
                "settle_steps_median": None, "settled_fraction": 0.0,
                "median_reduction_capped": None, "solve_ms_median": None,
                "solve_ms_p99": None, "failed_solves": 0, **counter_totals(rs),
                "final_rms_mm": [], "rms_mm_median": [],
                "errors": sorted({r["error"] for r in failed})}
    final = np.array([r["final_rms_mm"] for r in ok])
    settle = np.array([np.inf if r["settle_steps"] is None else r["settle_steps"] for r in ok])
    settle_median = float(np.median(settle))
    solves = np.concatenate([r["solves_seconds"] for r in rs]) * 1e3
    floor = floor_mse(noise_mm)
    reductions = [r["initial_mse"] / max(r["final_mse"], floor) for r in ok]
    rms = np.array([r["rms_mm"] for r in ok if len(r["rms_mm"]) == len(ok[0]["rms_mm"])])
    return {
        "runs": len(rs), "failed_runs": len(failed), "seeds": [r["seed"] for r in rs],
        "final_rms_mm_median": float(np.median(final)),
        "final_rms_mm_p90": float(np.percentile(final, 90)),
        "settle_steps_median": None if not np.isfinite(settle_median) else settle_median,
        "settled_fraction": float(np.mean(np.isfinite(settle))),
        "median_reduction_capped": float(np.median(reductions)),
        "solve_ms_median": float(np.median(solves)),
        "solve_ms_p99": float(np.percentile(solves, 99)),
        "failed_solves": int(sum(r["failed_solves"] for r in rs)),
        **counter_totals(rs),
        "final_rms_mm": final.tolist(),
        "rms_mm_median": np.median(rms, axis=0).round(4).tolist() if rms.size else [],
    }


def summarize(runs: list[dict], noise_mm: float) -> dict:
    """Per robot and controller, the row of :func:`summarize_runs`, with ``data_driven`` and
    ``oracle`` from :data:`CONTROLLERS`."""
    table: dict = {}
    for segments in sorted({r["segments"] for r in runs}):
        rows = table.setdefault(f"tendon_{segments}seg", {})
        for name, spec in CONTROLLERS.items():
            rs = sorted((r for r in runs if r["segments"] == segments
                         and r["controller"] == name), key=lambda r: r["seed"])
            if rs:
                rows[name] = {"data_driven": spec.data_driven, "oracle": spec.oracle,
                              **summarize_runs(rs, noise_mm)}
    return table


def settings_record(trajectories: int) -> dict:
    """The protocol's settings, as recorded in every results file."""
    return {"true_robots": TRUE_ROBOTS, "points_per_segment": POINTS_PER_SEGMENT, "dt": DT,
            "data": {"trajectories": trajectories, "steps": DATA_STEPS},
            "koopman_mpc": MPC_SETTINGS,
            "integral_gain": OFFSET_FREE_GAIN, "observer_gain": OBSERVER_GAIN,
            "nmpc": NMPC_SETTINGS, "rti": RTI_SETTINGS,
            "rti_short": RTI_SHORT_SETTINGS,
            "controllers": {n: {"data_driven": s.data_driven, "oracle": s.oracle,
                                "description": s.description}
                            for n, s in CONTROLLERS.items()}}


def true_model_descriptions(data: Path, segments: list[int], dynamics: str, worlds,
                            trajectories: int) -> dict:
    """How every cached model of the study was made, from its own provenance."""
    from rodocp.koopman import KoopmanModel

    out = {}
    for n in segments:
        for w in worlds:
            path = true_model_file(data, n, dynamics, w, trajectories)
            if path.is_file():
                out[f"tendon_{n}seg, {world_key(w)}"] = KoopmanModel.load(path).describe()
    return out

