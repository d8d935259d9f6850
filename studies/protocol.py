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

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from common import study_robot

TRUE_ROBOTS = 3
"""True robots per nominal robot (seeds 0, 1, 2 of the scenario)."""
POINTS_PER_SEGMENT = 10
DT = 0.01

MPC_SETTINGS = {"horizon": 60, "blocks": [5, 5, 10, 20, 20], "r": 300.0, "u_max": 8.0}
"""The Koopman MPC of the paper (horizon 0.6 s, R = 300, 0 ≤ u ≤ 8 N; move blocks 5, 5, 10,
20, 20 so the QP stays small on 5 segments)."""
OFFSET_FREE_GAIN = 0.02
"""Gain of the offset-free Koopman MPC's input-disturbance observer (``LinearMPC``)."""
NMPC_SETTINGS = {"dt": 0.02, "horizon": 25, "blocks": "auto", "du_max": 1.0, "r": 30.0,
                 "q": "weighted", "max_iter": 10}
"""NonlinearMPC's defaults, written out so the results record them: 0.5 s horizon of 0.02 s
steps in blocks 1, 1, 1, 1, 1, 5, 5, 5, 5, |Δu| ≤ 1 N per step, r = 30."""
RTI_SETTINGS = {k: v for k, v in NMPC_SETTINGS.items() if k != "max_iter"}
"""The real-time iteration's settings: the NMPC's problem, one QP per re-plan (OSQP)."""
RTI_SHORT_SETTINGS = dict(RTI_SETTINGS, horizon=15, nodes_per_segment=3, solver="qpoases")
"""A smaller real-time iteration: a 3-node model, 15 prediction steps (0.3 s) and its QP by
qpOASES (the fastest setting of ``benchmarks/nmpc.py``'s sweep)."""


DATA_TRAJECTORIES = 160
"""Ramp-and-hold trajectories collected from each true robot for its Koopman model (the
issue's first try used 160; the paper 480)."""
DATA_STEPS = 250


@dataclass(frozen=True)
class ControllerSpec:
    """A study controller: whether it is data-driven, and an oracle (knows the true robot)."""

    data_driven: bool
    description: str
    oracle: bool = False


KOOPMAN = "Koopman MPC"
OFFSET_FREE = "offset-free Koopman MPC"
NMPC = "NMPC (IPOPT), 5 nodes/segment"
RTI = "NMPC, RTI, 5 nodes/segment"
RTI_SHORT = "NMPC, RTI, 3 nodes/segment, 0.3 s horizon, qpOASES"
QUASI_STATIC = "quasi-static"
OPEN_LOOP = "open loop"
ORACLE = "oracle: true target tensions"
CONTROLLERS = {
    KOOPMAN: ControllerSpec(True, "projected Δu Koopman model (2 delays, least squares), "
                                  "weighted Q, LinearMPC(MPC_SETTINGS)"),
    OFFSET_FREE: ControllerSpec(True, f"the Koopman MPC with an input-disturbance observer "
                                      f"(offset_free={OFFSET_FREE_GAIN})"),
    NMPC: ControllerSpec(False, "NonlinearMPC(nominal robot, 5 nodes/segment, NMPC_SETTINGS)"),
    RTI: ControllerSpec(False, "RealTimeNMPC(nominal robot, 5 nodes/segment, RTI_SETTINGS)"),
    RTI_SHORT: ControllerSpec(False, "RealTimeNMPC(nominal robot, RTI_SHORT_SETTINGS)"),
    QUASI_STATIC: ControllerSpec(False, "QuasiStaticController(nominal robot): inverse "
                                        "statics by IPOPT every step"),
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

    w = scenario(scenario_name, int(target_seed) % TRUE_ROBOTS)
    if mismatch is not None:
        w = replace(w, mismatch=float(mismatch))
    if payload_g is not None:
        w = replace(w, payload_g=float(payload_g))
    return w


def world_key(w) -> str:
    """Folder name of a world's data and models: what the plant and the sensor are (the
    scenario's name does not matter: ``ideal`` and ``noisy`` share a plant, and a world without
    parameter errors has one true robot, the nominal one)."""
    mismatched = w.mismatch > 0 or w.payload_g > 0
    robot = f"true{w.seed}_m{w.mismatch:g}_p{w.payload_g:g}g" if mismatched else "nominal"
    return f"{robot}_noise{w.noise_mm:g}mm"


def true_robot(segments: int, dynamics: str, w):
    """(nominal robot, true robot) of a world."""
    nominal = study_robot(segments, dynamics)
    return nominal, w.true_robot(nominal)


def data_path(data: Path, segments: int, w, trajectories: int) -> Path:
    """The data set of a world's true robot (collected by :func:`ensure_data`)."""
    return Path(data) / f"{world_key(w)}_{trajectories}traj" / f"{segments}seg.zarr"


def ensure_data(data: Path, segments: int, dynamics: str, w, trajectories: int,
                workers: int = 1) -> Path:
    """Collect (or resume) the true robot's ramp-and-hold data with the world's sensor
    noise: ``trajectories`` of :data:`DATA_STEPS` steps, seed = the true robot's number."""
    from rodocp.collect import CollectionSettings, collect
    from rodocp.dataset import TrajectoryDataset

    _, plant = true_robot(segments, dynamics, w)
    path = data_path(data, segments, w, trajectories)
    settings = CollectionSettings(trajectories=trajectories, steps=DATA_STEPS,
                                  seed=w.seed, noise_mm=w.noise_mm)
    if path.exists():
        ds = TrajectoryDataset(path, plant)
        if ds.complete.size + len(ds.failures) >= trajectories:
            return path
    print(f"collecting {trajectories} trajectories of {plant.name} ({dynamics} "
          f"dynamics, noise {w.noise_mm:g} mm) into {path}", flush=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    collect(plant, path, settings, workers=workers, resume=path.exists(), progress=False)
    return path


def model_file(data: Path, segments: int, w, trajectories: int) -> Path:
    """The cached Koopman model of a world's true robot (:func:`ensure_model`)."""
    return data_path(data, segments, w, trajectories).with_name(f"koopman_{segments}seg.npz")


def ensure_model(data: Path, segments: int, dynamics: str, w, trajectories: int):
    """The Koopman model of a world's true robot: projected, Δu input, 2 delays, least
    squares, fitted on all its data (cached beside the data)."""
    from rodocp.dataset import TrajectoryDataset
    from rodocp.koopman import KoopmanModel, Lifting

    _, plant = true_robot(segments, dynamics, w)
    path = model_file(data, segments, w, trajectories)
    if path.is_file():
        model = KoopmanModel.load(path)
        model.check_robot(plant)
        return model
    ds = TrajectoryDataset(data_path(data, segments, w, trajectories), plant)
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
    if name in (KOOPMAN, OFFSET_FREE):
        model = ensure_model(data, segments, dynamics, w, trajectories)
        extra = {"offset_free": OFFSET_FREE_GAIN} if name == OFFSET_FREE else {}
        return LinearMPC(model, q="weighted", **MPC_SETTINGS, **extra)
    if name == NMPC:
        return NonlinearMPC(nominal, nodes_per_segment=5, **NMPC_SETTINGS)
    if name == RTI:
        return RealTimeNMPC(nominal, nodes_per_segment=5, **RTI_SETTINGS)
    if name == RTI_SHORT:
        return RealTimeNMPC(nominal, **RTI_SHORT_SETTINGS)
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
               w, trajectories: int = DATA_TRAJECTORIES) -> dict:
    """One closed loop of ``name`` towards target ``seed`` of the world ``w`` (its true robot
    and sensor), as a JSON-able record; simulators and controllers are cached per process."""
    import rodocp
    from rodocp.control import random_target, run_closed_loop

    _, plant = true_robot(segments, dynamics, w)
    sim_key = ("sim", plant.spec_hash())
    if sim_key not in _CACHE:
        _CACHE[sim_key] = rodocp.Simulator(plant, dt=DT)
    target = random_target(plant, seed)
    key = (name, segments, dynamics, world_key(w) if CONTROLLERS[name].data_driven else "")
    if not reusable(name) or key not in _CACHE:
        ctrl = make_controller(name, data, segments, dynamics, w, target, trajectories)
        if not reusable(name):
            return _record(name, segments, seed, w, ctrl, run_closed_loop(
                plant, ctrl, target, steps, simulator=_CACHE[sim_key],
                sensor=w.sensor(POINTS_PER_SEGMENT, run=seed)))
        _CACHE[key] = ctrl
    ctrl = _CACHE[key]
    res = run_closed_loop(plant, ctrl, target, steps, simulator=_CACHE[sim_key],
                          sensor=w.sensor(POINTS_PER_SEGMENT, run=seed))
    return _record(name, segments, seed, w, ctrl, res)


def _record(name: str, segments: int, seed: int, w, ctrl, res) -> dict:
    rms_mm = 1e3 * np.sqrt(res.mse)
    return {"segments": segments, "controller": name, "seed": seed,
            "true_robot": w.seed, "world": world_key(w), **res.summary(),
            "rms_mm": np.round(rms_mm, 4).tolist(),
            "solves_seconds": res.solves.tolist(),
            "model_resets": int(getattr(ctrl, "model_resets", 0)),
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
    ok = [r for r in rs if not r["error"]] or rs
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
            "offset_free_gain": OFFSET_FREE_GAIN, "nmpc": NMPC_SETTINGS, "rti": RTI_SETTINGS,
            "rti_short": RTI_SHORT_SETTINGS,
            "controllers": {n: {"data_driven": s.data_driven, "oracle": s.oracle,
                                "description": s.description}
                            for n, s in CONTROLLERS.items()}}


def model_descriptions(data: Path, segments: list[int], worlds, trajectories: int) -> dict:
    """How every cached model of the study was made, from its own provenance."""
    from rodocp.koopman import KoopmanModel

    out = {}
    for n in segments:
        for w in worlds:
            path = model_file(data, n, w, trajectories)
            if path.is_file():
                out[f"tendon_{n}seg, {world_key(w)}"] = KoopmanModel.load(path).describe()
    return out


def read_json(path: Path) -> dict:
    return json.loads(path.read_text()) if path.is_file() else {}
