"""One closed loop of a comparison, as a JSON-able record, and the resumable run log.

:func:`run_target` drives a world's true robot towards one seeded target with one controller
and returns the run's record. :func:`run_logged` runs many such items in a process pool or on a
Dask cluster and appends every finished run to a JSON-lines log at once, so that a crash or
Ctrl-C loses nothing and a second call resumes (:func:`read_run_log`).
"""

from __future__ import annotations

import json
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from rodocp.compare.controllers import CONTROLLERS, make_controller
from rodocp.compare.data import ensure_true_model
from rodocp.compare.settings import DATA_TRAJECTORIES
from rodocp.compare.world import DT, POINTS_PER_SEGMENT, world_key
from rodocp.control.scenario import Scenario
from rodocp.provenance import code_version
from rodocp.random_streams import OVERLAPPING
from rodocp.robot import Robot

__all__ = ["run_target", "failed_record", "run_key", "read_run_log", "run_logged", "run_layout",
           "RunLogWarning", "RunLogError"]


def run_target(data: str | Path, nominal: Robot, name: str, seed: int, steps: int,
               w: Scenario, trajectories: int = DATA_TRAJECTORIES, *,
               exact_sensor: bool = False, rrd: str | Path | None = None) -> dict:
    """One closed loop of controller ``name`` towards target ``seed`` of the world ``w``.

    Parameters
    ----------
    data
        Folder of the true robots' data and models (:mod:`rodocp.compare.data`).
    nominal
        The nominal robot: what the model-based controllers know.
    name
        A long name of :data:`rodocp.compare.controllers.CONTROLLERS`.
    seed
        The target's seed (the target is the true robot's static shape,
        :func:`rodocp.control.random_target`); it also seeds the run's sensor noise.
    steps
        Closed-loop steps of :data:`~rodocp.compare.world.DT`.
    w
        The world: the true robot and the sensor (:func:`rodocp.compare.world.world`).
    exact_sensor
        The controller measures exactly (its model still comes from the world's noisy data),
        which separates what the noise costs at run time.
    rrd
        Log the rollout to this Rerun file.

    Returns
    -------
    dict
        The run's record: its summary
        (:meth:`~rodocp.control.closed_loop.ClosedLoopResult.summary`), the RMS error per
        step in mm, the solve times, the diagnosis of a failed loop and ``error`` (None, or why
        the run stopped).
    """
    from rodocp.control import random_target, run_closed_loop
    from rodocp.control.diagnosis import diagnose
    from rodocp.rod.statics import StaticsError
    from rodocp.sim import Simulator

    t0 = time.perf_counter()
    plant = w.true_robot(nominal)
    # the commit of the code this process loaded (a spawned worker loads the source on disk
    # when it starts, which may be newer than its parent's)
    head = {"robot": nominal.name, "segments": nominal.num_segments, "controller": name,
            "seed": seed, "true_robot": w.seed, "world": world_key(w),
            "commit": code_version()}
    try:
        target = random_target(plant, seed, random_streams=w.random_streams)
    except StaticsError as exc:  # no target to run to: a failed run, with the reason
        return failed_record(head, t0, f"target: {exc}", f"no target: {exc}")
    # everything of one run is made afresh (the compiled code is cached): a run's figures do
    # not depend on which runs this process did before it
    stage = "model"
    try:
        spec = CONTROLLERS[name]
        model = (ensure_true_model(data, plant, w, trajectories, kind=spec.model,
                                   nominal=nominal) if spec.data_driven else None)
        stage = "controller"
        ctrl = make_controller(name, nominal, plant, target, model)
        stage = "closed loop"
        sensor = None if exact_sensor else w.sensor(POINTS_PER_SEGMENT, run=seed)
        res = run_closed_loop(plant, ctrl, target, steps, simulator=Simulator(plant, dt=DT),
                              sensor=sensor, rrd=rrd)
    except Exception as exc:  # noqa: BLE001  (one failing run is a record, not the end)
        reason = f"{stage}: {type(exc).__name__}: {exc}"
        return failed_record(head, t0, reason, reason)
    rms_mm = 1e3 * np.sqrt(res.mse)
    if hasattr(ctrl, "prediction_errors_mm"):  # the learned model's, along this closed loop
        head["closed_loop_prediction_rms_mm"] = ctrl.prediction_errors_mm()
    if hasattr(ctrl, "run_record"):  # what the controller itself reports (the plan's solve)
        head.update(ctrl.run_record())
    return {**head, "wall_seconds": round(time.perf_counter() - t0, 2), **res.summary(),
            "rms_mm": np.round(rms_mm, 4).tolist(),
            "solves_seconds": np.round(res.solves, 7).tolist(),  # 0.1 µs
            "sim_seconds": float(np.sum(res.sim_seconds)), "diagnosis": diagnose(ctrl, res)}


def failed_record(head: dict, t0: float, error: str, diagnosis: str) -> dict:
    """The record of a run that stopped before its closed loop could give a figure: every
    field of a finished run's record, the figures None, every counter None (nothing was
    counted), and why."""
    from rodocp.control.closed_loop import COUNTERS

    return {**head, "wall_seconds": round(time.perf_counter() - t0, 2), "error": error,
            "final_rms_mm": None, "settle_steps": None, "initial_mse": None,
            "final_mse": None, "failed_solves": None, "replans": None,
            "solve_ms_median": None, "solve_ms_p99": None, **dict.fromkeys(COUNTERS),
            "rms_mm": [], "solves_seconds": [], "diagnosis": diagnosis}


def run_layout(run: dict) -> str:
    """The random-stream layout a logged run or a results file was made with (none recorded:
    before issue #35, the overlapping one)."""
    return run.get("random_streams", OVERLAPPING)


def run_key(run: dict) -> tuple:
    """(robot, controller, seed) of a logged run; runs logged before records named their
    robot are ``tendon_<N>seg``'s."""
    return (run.get("robot") or f"tendon_{run['segments']}seg", run["controller"], run["seed"])


def read_run_log(path: str | Path, layout: str, key: Callable[[dict], tuple] = run_key
                 ) -> dict[tuple, dict]:
    """The runs in a JSON-lines log by ``key``; {} if there is none yet.

    Runs of another random-stream layout than ``layout`` are left out: their targets and noise
    differ, so they are run again. A line cut short by a crash or a full disk is skipped with
    a warning (its run is run again).
    """
    done = {}
    path = Path(path)
    if path.is_file():
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if not line.strip():
                continue
            try:
                r = json.loads(line)
            except json.JSONDecodeError:  # the last line of a killed process
                warnings.warn(f"{path}, line {number}: a record cut short (a crash or a full "
                              f"disk) is skipped; its run is run again", RunLogWarning,
                              stacklevel=2)
                continue
            if run_layout(r) == layout:
                done[key(r)] = r
    return done


class RunLogWarning(UserWarning):
    """A run log's line that could not be read."""


class RunLogError(OSError):
    """The run log could not be written (e.g. a full disk)."""


def _append_line(fh, text: str) -> None:
    """Append one record as a line, after ending a torn last line (a record cut short by a
    crash or a full disk), so that the new record is not glued to it and lost."""
    fh.seek(0, 2)
    if fh.tell():
        fh.seek(fh.tell() - 1)
        if fh.read(1) != b"\n":
            fh.write(b"\n")
    fh.write(text.encode() + b"\n")
    fh.flush()


def run_logged(run: Callable[[tuple], dict], items: list[tuple], log: str | Path,
               done: dict, *, workers: int, describe: Callable[[dict], str],
               provenance: dict, key: Callable[[dict], tuple] = run_key, every: int = 1,
               scheduler: str | None = None, remote: Callable | None = None) -> int:
    """Run ``run(item)`` for every item, appending each finished run to the JSON-lines ``log``.

    Parameters
    ----------
    run
        The worker function (importable: it goes to spawned processes by reference).
    items
        Its arguments, one tuple per run.
    log, done
        The log file (appended to at once: a crash loses nothing) and the runs done so far
        (updated by ``key``).
    workers
        Local processes (1: in this process); or the size of a ``"local"`` Dask cluster.
    describe
        One progress line about a finished run.
    provenance
        Added to every record that lacks it (e.g. the commit and the random-stream layout).
    every
        Print progress at most every ``every`` runs (and every 10 % when the output is not a
        terminal).
    scheduler
        A Dask scheduler address (``tcp://HOST:PORT``) or ``"local"``; default: a local pool.
    remote
        What a Dask worker calls instead of ``run`` (with the item); default ``run``.

    Returns
    -------
    int
        The runs this call finished.
    """
    if not items:
        return 0
    t0 = time.perf_counter()
    step = every if sys.stdout.isatty() else max(every, len(items) // 10)
    finished = 0
    with _results(run, items, workers, scheduler, remote) as results, \
            Path(log).open("a+b") as fh:
        for r in results:
            for field, value in provenance.items():
                r.setdefault(field, value)
            try:
                _append_line(fh, json.dumps(r))
            except OSError as exc:  # a full disk: what was written is kept, the rest resumes
                raise RunLogError(f"could not append to the run log {log} ({exc}); its "
                                  f"{len(done)} finished runs are kept: free space and "
                                  f"resume") from exc
            finished += 1
            done[key(r)] = r
            if finished % step == 0 or finished == len(items):
                print(f"{finished}/{len(items)} runs, {time.perf_counter() - t0:.0f} s; "
                      f"{describe(r)}", flush=True)
    return finished


class _results:
    """Context manager yielding the results of ``run`` over ``items`` as they finish."""

    def __init__(self, run, items, workers: int, scheduler: str | None, remote):
        self.run, self.items, self.workers, self.scheduler = run, items, workers, scheduler
        self.remote = remote or run
        self._close: list = []

    def __enter__(self) -> Iterator[dict]:
        if self.scheduler is None:
            if self.workers == 1:
                return (self.run(item) for item in self.items)
            import multiprocessing as mp

            pool = mp.get_context("spawn").Pool(self.workers)
            self._close.append(pool.terminate)
            return pool.imap_unordered(self.run, self.items)
        from dask.distributed import Client, LocalCluster, as_completed

        if self.scheduler == "local":
            cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                   processes=True, dashboard_address=None)
            self._close.append(cluster.close)
            client = Client(cluster)
        else:
            client = Client(self.scheduler)
        self._close.insert(0, client.close)
        futures = [client.submit(self.remote, item, pure=False) for item in self.items]
        return (f.result() for f in as_completed(futures))

    def __exit__(self, *exc) -> None:
        for close in self._close:
            close()
