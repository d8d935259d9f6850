"""The true robots' data and Koopman models of a comparison, cached per true robot.

A data-driven controller's Koopman model is fitted on data collected from the *true* robot,
with the scenario's sensor noise in them, as on hardware. Data and models are cached in
``<data>/<world key>/`` under keys that hold everything that made them: a data set's key is the
true robot's name and spec hash and a hash of its collection settings
(:meth:`rodocp.collect.CollectionSettings.record`: trajectories, steps, seed, noise and the
random-stream layout); a model's key is its data set's key and a hash of its kind and every
setting of its fit (:func:`model_settings`). Two robots, two versions of one TOML, two layouts
or two settings of a fit never share a cache entry, and a cached data set whose stored
settings are not the asked ones is refused.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

from rodocp.compare.settings import (
    DATA_STEPS,
    KOOPMAN_MODEL_SETTINGS,
    RECOLLECTION_SETTINGS,
    STRAIN_MODEL_SETTINGS,
)
from rodocp.compare.world import POINTS_PER_SEGMENT, world_key
from rodocp.control.scenario import Scenario
from rodocp.koopman.model import KoopmanModel
from rodocp.robot import Robot

__all__ = ["STRAIN_KINDS", "MECHANICAL", "MODEL_KINDS", "collection_settings", "model_settings",
           "settings_hash",
           "data_path", "ensure_true_data", "true_model_file", "ensure_true_model",
           "true_model_descriptions", "strain_model_record"]

STRAIN_KINDS = ("strain", "strain-dagger")
"""The kinds of learned strain model of :func:`ensure_true_model`."""
CALIBRATED = "calibrated"
"""The kind of :func:`ensure_true_model` that is the nominal robot calibrated on the data
(:func:`rodocp.calibrate.calibrate`)."""
MECHANICAL = "strain-mechanical"
"""The kind of :func:`ensure_true_model` that is the mechanical strain model
(:class:`rodocp.learned.mechanics.MechanicalStrainModel`)."""
MODEL_KINDS = ("koopman", *STRAIN_KINDS, MECHANICAL, CALIBRATED)
"""Every kind of model of :func:`ensure_true_model`."""


def settings_hash(record: dict) -> str:
    """A short SHA-256 of a JSON-able settings record (its canonical JSON, sorted keys)."""
    blob = json.dumps(record, sort_keys=True, default=list).encode()
    return hashlib.sha256(blob).hexdigest()[:10]


def collection_settings(w: Scenario, trajectories: int):
    """The :class:`~rodocp.collect.CollectionSettings` of a world's true-robot data:
    ``trajectories`` of :data:`~rodocp.compare.settings.DATA_STEPS` steps, the schedules'
    seed the true robot's number, the world's sensor noise and random-stream layout."""
    from rodocp.collect import CollectionSettings

    return CollectionSettings(trajectories=trajectories, steps=DATA_STEPS, seed=w.seed,
                              noise_mm=w.noise_mm, random_streams=w.random_streams)


def model_settings(kind: str, w: Scenario) -> dict:
    """Every setting of a ``kind`` model's fit, as recorded in its cache key.

    ``koopman``: :data:`~rodocp.compare.settings.KOOPMAN_MODEL_SETTINGS`; ``strain``:
    :data:`~rodocp.compare.settings.STRAIN_MODEL_SETTINGS` and the held-out fraction;
    ``strain-dagger``: the strain model's, the re-collection's
    (:data:`~rodocp.compare.settings.RECOLLECTION_SETTINGS`), its controller's
    (:data:`~rodocp.compare.controllers.STRAIN_RTI_SETTINGS`), noise, seed and random-stream
    layout.
    """
    if kind == "koopman":
        return {"kind": kind, **KOOPMAN_MODEL_SETTINGS}
    if kind == CALIBRATED:
        from rodocp.compare.settings import CALIBRATION_SETTINGS

        return {"kind": kind, **CALIBRATION_SETTINGS.record()}
    if kind == MECHANICAL:
        from rodocp.compare.settings import MECHANICAL_MODEL_SETTINGS

        return {"kind": kind, **MECHANICAL_MODEL_SETTINGS, "validation_fraction": 0.1}
    strain = {"kind": "strain", **STRAIN_MODEL_SETTINGS, "validation_fraction": 0.1}
    if kind == "strain":
        return strain
    if kind == "strain-dagger":
        from rodocp.compare.controllers import STRAIN_RTI_SETTINGS

        return {**strain, "kind": kind, "recollection": RECOLLECTION_SETTINGS,
                "controller": STRAIN_RTI_SETTINGS, "noise_mm": w.noise_mm, "seed": w.seed,
                "random_streams": w.random_streams}
    raise ValueError(f"kind must be one of {', '.join(MODEL_KINDS)}, got {kind!r}")


def _stem(plant: Robot, w: Scenario, trajectories: int) -> str:
    key = settings_hash(collection_settings(w, trajectories).record())
    return f"{plant.name}_{plant.dynamics}_{plant.spec_hash()[:12]}_c{key}"


def data_path(data: str | Path, plant: Robot, w: Scenario, trajectories: int) -> Path:
    """The data set of a world's true robot ``plant`` (collected by :func:`ensure_true_data`),
    keyed by the robot and the collection's settings."""
    return Path(data) / world_key(w) / f"{_stem(plant, w, trajectories)}.zarr"


def ensure_true_data(data: str | Path, plant: Robot, w: Scenario, trajectories: int, *,
                     workers: int = 1, scheduler: str | None = None,
                     progress=False) -> Path:
    """Collect (or resume) the true robot's ramp-and-hold data with the world's sensor noise.

    ``trajectories`` of :data:`~rodocp.compare.settings.DATA_STEPS` steps; the schedules'
    seed is the true robot's number. Returns the data set's path.
    """
    from rodocp.collect import collect
    from rodocp.dataset import DatasetError, TrajectoryDataset

    path = data_path(data, plant, w, trajectories)
    settings = collection_settings(w, trajectories)
    if path.exists():
        ds = TrajectoryDataset(path, plant)
        stored = ds.attrs.get("settings")
        if stored != json.loads(json.dumps(settings.record())):
            raise DatasetError(f"{path} holds data collected with other settings ({stored}) "
                               f"than its key's ({settings.record()}): remove it")
        if ds.complete.size + len(ds.failures) >= trajectories:
            return path
    print(f"collecting {trajectories} trajectories of {plant.name} ({plant.dynamics} "
          f"dynamics, noise {w.noise_mm:g} mm) into {path}", flush=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    collect(plant, path, settings, workers=workers, scheduler=scheduler, resume=path.exists(),
            progress=progress)
    return path


def true_model_file(data: str | Path, plant: Robot, w: Scenario, trajectories: int,
                    kind: str = "koopman") -> Path:
    """The cached model of a world's true robot (:func:`ensure_true_model`), keyed by its data
    set's key and every setting of its fit (:func:`model_settings`)."""
    key = settings_hash(model_settings(kind, w))
    suffix = ".toml" if kind == CALIBRATED else ".npz"
    return data_path(data, plant, w, trajectories).with_suffix(f".{kind}_m{key}{suffix}")


def ensure_true_model(data: str | Path, plant: Robot, w: Scenario, trajectories: int, *,
                      report: bool = False, kind: str = "koopman",
                      nominal: Robot | None = None):
    """The model of a world's true robot, fitted on its data and cached beside them.

    ``kind="koopman"``: the Koopman model, projected, Δu input, 2 delays, least squares,
    fitted on all the data. With ``report``, a newly fitted model's quality warnings
    (:class:`rodocp.koopman.quality.KoopmanFitWarning`) are printed, and a cached model's
    recorded ones. ``kind="strain"``: the learned strain model
    (:class:`rodocp.learned.model.StrainModel`,
    :data:`~rodocp.compare.settings.STRAIN_MODEL_SETTINGS`), fitted on the first 90 % of the
    trajectories; the last 10 % give its recorded open-loop errors.
    ``kind="strain-dagger"``: that model refined on its own closed loops on the true robot
    (:func:`rodocp.learned.recollect.refine_by_closed_loop`,
    :data:`~rodocp.compare.settings.RECOLLECTION_SETTINGS`, the world's sensor noise), the same
    trajectories held out. ``kind="calibrated"``: ``nominal`` (required) calibrated on the
    data (:data:`~rodocp.compare.settings.CALIBRATION_SETTINGS`), cached as its TOML with the
    calibration's report beside it (``.json``).
    """
    from rodocp.dataset import TrajectoryDataset
    from rodocp.koopman import Lifting
    from rodocp.koopman.quality import KoopmanFitWarning

    if kind in (*STRAIN_KINDS, MECHANICAL):
        return _ensure_strain_model(data, plant, w, trajectories, report, kind)
    if kind == CALIBRATED:
        return _ensure_calibrated(data, plant, w, trajectories, report, nominal)
    if kind != "koopman":
        raise ValueError(f"kind must be one of {', '.join(MODEL_KINDS)}, got {kind!r}")
    path = true_model_file(data, plant, w, trajectories)
    if path.is_file():
        model = KoopmanModel.load(path)
        model.check_robot(plant)
        return model
    ds = TrajectoryDataset(data_path(data, plant, w, trajectories), plant)
    fit = dict(KOOPMAN_MODEL_SETTINGS)
    lifting = Lifting(plant.num_segments, POINTS_PER_SEGMENT, **fit.pop("lifting"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", KoopmanFitWarning)
        model = KoopmanModel.fit(ds, lifting, **fit)
    model.save(path)
    if report:
        print(f"fitted the Koopman model of {plant.name} ({world_key(w)}): "
              f"{model.describe()}", flush=True)
        for warning in caught:
            print(f"  fit warning: {warning.message}", flush=True)
    else:
        for warning in caught:
            warnings.warn(warning.message, warning.category, stacklevel=2)
    return model


def _ensure_strain_model(data, plant: Robot, w: Scenario, trajectories: int, report: bool,
                         kind: str):
    """A strain model of a world's true robot (a kind of :data:`STRAIN_KINDS`, or
    :data:`MECHANICAL`: the mechanical one, its gravity the robot's, which is physics, not
    learned), fitted on the first 90 % of its data."""
    from rodocp.dataset import TrajectoryDataset
    from rodocp.learned import StrainModel
    from rodocp.learned.mechanics import MechanicalStrainModel

    path = true_model_file(data, plant, w, trajectories, kind)
    if path.is_file():
        model = (MechanicalStrainModel if kind == MECHANICAL else StrainModel).load(path)
        model.check_robot(plant)
        return model
    ds = TrajectoryDataset(data_path(data, plant, w, trajectories), plant)
    if kind == MECHANICAL:
        settings = {k: v for k, v in model_settings(kind, w).items() if k != "kind"}
        model = MechanicalStrainModel.fit(ds, gravity=plant.gravity, **settings)
    elif kind == "strain":
        settings = model_settings(kind, w)
        model = StrainModel.fit(ds, validation_fraction=settings["validation_fraction"],
                                **STRAIN_MODEL_SETTINGS)
    else:
        from rodocp.compare.controllers import STRAIN_RTI_SETTINGS
        from rodocp.learned.recollect import refine_by_closed_loop

        first = _ensure_strain_model(data, plant, w, trajectories, report, "strain")
        points, tensions = ds.array("points"), ds.array("tensions")
        train = len(points) - int(first.provenance["validation_trajectories"])
        if report:
            print(f"refining the strain model of {plant.name} ({world_key(w)}) on its closed "
                  f"loops", flush=True)
        model = refine_by_closed_loop(
            first, plant, points[:train], tensions[:train],
            validation=(points[train:], tensions[train:]), noise_mm=w.noise_mm, seed=w.seed,
            controller_settings=STRAIN_RTI_SETTINGS, progress=report,
            store=path.with_suffix(".rounds"), **RECOLLECTION_SETTINGS)
    model.save(path)
    if report:
        print(f"fitted the {kind} model of {plant.name} ({world_key(w)}): "
              f"{model.describe()}", flush=True)
    return model


def _ensure_calibrated(data, plant: Robot, w: Scenario, trajectories: int, report: bool,
                       nominal: Robot | None) -> Robot:
    """The nominal robot calibrated on the true robot's data, cached as its TOML."""
    import json

    from rodocp.calibrate import calibrate
    from rodocp.compare.settings import CALIBRATION_SETTINGS
    from rodocp.dataset import TrajectoryDataset
    from rodocp.robot import load_robot, robot_to_toml

    if nominal is None:
        raise ValueError("a calibrated model needs the nominal robot (nominal=)")
    path = true_model_file(data, plant, w, trajectories, CALIBRATED)
    # keyed by the nominal robot too: another nominal robot starts another calibration
    path = path.with_name(path.name.replace(".toml", f"_n{nominal.spec_hash()[:10]}.toml"))
    if path.is_file():
        return load_robot(str(path))
    ds = TrajectoryDataset(data_path(data, plant, w, trajectories), plant)
    if report:
        print(f"calibrating {nominal.name} on the data of {plant.name} ({world_key(w)})",
              flush=True)
    fit = calibrate(nominal, ds, CALIBRATION_SETTINGS)
    path.with_suffix(".json").write_text(json.dumps(fit.record(), indent=1))
    path.write_text(robot_to_toml(fit.robot))
    if report:
        print(f"calibrated {nominal.name} ({world_key(w)}): held-out RMS "
              f"{fit.held_out_rms_mm[0]:.3g} -> {fit.held_out_rms_mm[1]:.3g} mm", flush=True)
    return load_robot(str(path))


def true_model_descriptions(data: str | Path, plants: dict[str, tuple[Robot, Scenario]],
                            trajectories: int) -> dict:
    """How every cached model of a comparison was made, from its own provenance: the Koopman
    model's description under the label, a strain model's (description and held-out open-loop
    errors) under ``"<label>, strain model"``.

    ``plants`` maps a label to (true robot, world); labels without a cached model are left out.
    """
    from rodocp.learned import StrainModel

    out = {}
    for label, (plant, w) in plants.items():
        path = true_model_file(data, plant, w, trajectories)
        if path.is_file():
            out[label] = KoopmanModel.load(path).describe()
        for kind in STRAIN_KINDS:
            path = true_model_file(data, plant, w, trajectories, kind)
            if path.is_file():
                out[f"{label}, {kind} model"] = strain_model_record(StrainModel.load(path))
        path = true_model_file(data, plant, w, trajectories, MECHANICAL)
        if path.is_file():
            from rodocp.learned.mechanics import MechanicalStrainModel

            model = MechanicalStrainModel.load(path)
            out[f"{label}, {MECHANICAL} model"] = {
                "description": model.describe(),
                "held_out_open_loop": model.provenance.get("validation")}
    return out


def strain_model_record(model) -> dict:
    """What a results file says about a learned strain model: its description, spectral
    radius, held-out open-loop errors and, when refined on closed loops, their rounds."""
    record = {"description": model.describe(), "spectral_radius": model.spectral_radius(),
              "held_out_open_loop": model.provenance.get("validation")}
    if "recollection" in model.provenance:
        record["recollection_rounds"] = model.provenance["recollection"]["rounds"]
    return record
