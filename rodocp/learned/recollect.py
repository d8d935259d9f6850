"""Data where the controller goes: a learned model refined on its own closed loops (DAgger).

A strain model learned from ramp-and-hold trajectories is accurate where those trajectories
went, and the closed loop of :class:`~rodocp.learned.controller.StrainRTI` leaves them: on the
2-segment inertial rod its prediction error along the closed loop is several times its
held-out open-loop error (docs/learned.md). :func:`refine_by_closed_loop` runs the controller
on the plant towards tuning targets, adds every closed loop's measured points and applied
tensions to the training data, fits the model again on all of it and repeats: dataset
aggregation (DAgger, Ross et al. 2011) with the controller as its own expert-free policy.

The closed loops' targets come from the tuning-target stream and their sensor noise from its
own stream (:mod:`rodocp.random_streams`): no evaluation target and no evaluation run's noise
is ever training data. The held-out trajectories of the first fit stay held out, so the
refined model's recorded open-loop errors are on the same trajectories as the first model's.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from rodocp.learned.model import FittedOnData
from rodocp.progress import Progress, progress_bar

__all__ = ["RecordingSensor", "refine_by_closed_loop"]


class RecordingSensor:
    """A sensor that keeps what it measured: :class:`~rodocp.control.scenario.NoisySensor`'s
    reading, recorded in ``points`` (one (P·S, 3) array per measurement)."""

    def __init__(self, sensor):
        self.sensor = sensor
        self.points_per_segment = sensor.points_per_segment
        self.points: list[np.ndarray] = []

    def perturb(self, exact):
        measured = self.sensor.perturb(exact)
        self.points.append(np.array(measured.points, float))
        return measured


def refine_by_closed_loop(model: FittedOnData, plant, points: np.ndarray, tensions: np.ndarray,
                          *, validation: tuple[np.ndarray, np.ndarray] | None = None,
                          iterations: int = 4, loops: int = 30, steps: int = 250,
                          noise_mm: float = 0.0, seed: int = 0,
                          controller_settings: dict | None = None,
                          store: str | Path | None = None,
                          progress: Progress = False) -> FittedOnData:
    """Refine ``model`` on closed loops of :class:`~rodocp.learned.StrainRTI` on ``plant``.

    Parameters
    ----------
    model
        The model fitted on (``points``, ``tensions``): a
        :class:`~rodocp.learned.model.StrainModel` or a
        :class:`~rodocp.learned.mechanics.MechanicalStrainModel`; its settings are kept in
        every refit (:meth:`~rodocp.learned.model.FittedOnData.refit`).
    plant
        The robot the closed loops run on (the true robot).
    points, tensions
        The training trajectories, (N, T+1, P·S, 3) measured and (N, T+1, m) applied
        (``tensions[:, k]`` drove step k − 1 → k), as
        :meth:`~rodocp.learned.model.StrainModel.fit_arrays` takes them.
    validation
        Held-out (points, tensions) on which every refit's open-loop errors are recorded
        (never trained on); T must be the training data's.
    iterations
        Rounds of closed loops and refits.
    loops
        Closed loops per round, each towards its own tuning target.
    steps
        Steps per closed loop: T, so that its data line up with the training trajectories.
    noise_mm
        σ of the sensor noise of the closed loops' measurements (the recorded data are what
        the controller measured).
    seed
        Seed of the closed loops' sensor noise
        (:data:`~rodocp.random_streams.Stream.RECOLLECTION_NOISE`); the
        targets are tuning targets ``round·loops + j`` (``Stream.TUNING_TARGETS``).
    controller_settings
        :class:`~rodocp.learned.StrainRTI`'s keyword arguments.
    store
        A folder for every round's closed loops (``round_<i>.npz``, written as the round
        ends). A round found there is read instead of run, so an interrupted refinement
        resumes where it stopped, with the same result (the refits are deterministic).
    progress
        A progress report of each round's closed loops (see
        :func:`rodocp.progress.progress_bar`), and a line per round.

    Returns
    -------
    FittedOnData
        The last refit, of ``model``'s kind; its ``provenance["recollection"]`` has the
        settings and, per round, the trajectories trained on, the closed loops that failed
        and the median final RMS of the round's closed loops (true shape error, mean over the
        last 20 steps).

    Raises
    ------
    ValueError
        If ``steps`` is not the training trajectories' length, or ``iterations``/``loops``
        is not positive.
    """
    from rodocp.sim import Simulator

    points, tensions = np.asarray(points, float), np.asarray(tensions, float)
    if points.shape[1] != steps + 1:
        raise ValueError(f"steps ({steps}) must be the training trajectories' length "
                         f"({points.shape[1] - 1}) so that the closed loops line up with them")
    if int(iterations) < 1 or int(loops) < 1:
        raise ValueError(f"iterations and loops must be >= 1, got {iterations!r}, {loops!r}")
    model.check_robot(plant)
    settings = dict(controller_settings or {})
    val_points, val_tensions = validation if validation is not None else (points[:0],
                                                                         tensions[:0])
    sim = Simulator(plant, dt=model.dt)
    store = Path(store) if store is not None else None
    made_by = json.dumps({"robot": plant.spec_hash(), "loops": int(loops), "steps": int(steps),
                          "noise_mm": float(noise_mm), "seed": int(seed),
                          "controller": settings, "data": len(points)}, sort_keys=True)
    rounds = []
    for r in range(int(iterations)):
        t0 = time.perf_counter()
        saved = store / f"round_{r}.npz" if store is not None else None
        if saved is not None and saved.is_file():
            with np.load(saved) as f:
                if str(f["settings"]) != made_by:
                    raise ValueError(f"{saved} holds closed loops made with other settings "
                                     f"({f['settings']}, not {made_by}): use another store")
                new_points, new_tensions = list(f["points"]), list(f["tensions"])
                finals, failed = list(f["final_rms_mm"]), int(f["failed"])
        else:
            new_points, new_tensions, finals, failed = _round(
                model, plant, sim, r, int(loops), steps, noise_mm, seed, settings,
                progress=progress, desc=f"closed-loop round {r + 1}/{iterations}")
            if saved is not None:
                store.mkdir(parents=True, exist_ok=True)
                np.savez(saved, points=np.array(new_points).reshape(-1, *points.shape[1:]),
                         tensions=np.array(new_tensions).reshape(-1, *tensions.shape[1:]),
                         final_rms_mm=np.array(finals), failed=failed, settings=made_by)
        if new_points:
            points = np.concatenate([points, np.array(new_points)])
            tensions = np.concatenate([tensions, np.array(new_tensions)])
        n_val = len(val_points)
        provenance = model.provenance  # the data set's, which a refit does not know
        model = model.refit(np.concatenate([points, val_points]),
                            np.concatenate([tensions, val_tensions]),
                            validation_trajectories=n_val)
        model.provenance = {**{k: v for k, v in provenance.items() if k.startswith("dataset")
                               or k in ("robot", "dynamics")}, **model.provenance}
        rounds.append({"trajectories": int(len(points)), "failed_loops": failed,
                       "closed_loop_final_rms_mm_median":
                           float(np.median(finals)) if finals else None,
                       "seconds": round(time.perf_counter() - t0, 1)})
        if progress:
            print(f"closed-loop round {r + 1}/{iterations}: {len(finals)} loops, median final "
                  f"RMS {rounds[-1]['closed_loop_final_rms_mm_median']} mm, refit on "
                  f"{len(points)} trajectories", flush=True)
    model.provenance["recollection"] = {
        "iterations": int(iterations), "loops": int(loops), "steps": int(steps),
        "noise_mm": float(noise_mm), "seed": int(seed), "controller": settings,
        "rounds": rounds,
        "note": "rounds[i] are the closed loops of the model of round i (the first: the "
                "ramp-and-hold fit) towards tuning targets, and the refit after them"}
    return model


def _round(model: FittedOnData, plant, sim, r: int, loops: int, steps: int, noise_mm: float,
           seed: int, settings: dict, *, progress: Progress = False,
           desc: str = "") -> tuple[list, list, list, int]:
    """Round ``r``'s closed loops: what was measured, the tensions (with the zero row before
    the first step), the final RMS (mm) of each and how many failed."""
    from rodocp.control.closed_loop import run_closed_loop
    from rodocp.control.scenario import NoisySensor
    from rodocp.control.targets import random_target
    from rodocp.learned.controller import StrainRTI
    from rodocp.random_streams import Stream, generator

    P = model.kinematics.points_per_segment
    new_points, new_tensions, finals, failed = [], [], [], 0
    for j in progress_bar(range(loops), desc=desc, unit="loop", progress=progress):
        target_seed = r * loops + j
        target = random_target(plant, target_seed, points_per_segment=P,
                               stream=Stream.TUNING_TARGETS)
        sensor = RecordingSensor(NoisySensor(
            P, 1e-3 * noise_mm, generator(Stream.RECOLLECTION_NOISE, seed, target_seed)))
        res = run_closed_loop(plant, StrainRTI(model, **settings), target, steps,
                              simulator=sim, points_per_segment=P, sensor=sensor)
        if res.error or len(sensor.points) != steps + 1:
            failed += 1
            continue
        new_points.append(np.array(sensor.points))
        new_tensions.append(np.vstack([np.zeros((1, res.tensions.shape[1])), res.tensions]))
        finals.append(1e3 * float(np.sqrt(np.mean(res.mse[-20:]))))
    return new_points, new_tensions, finals, failed
