"""Parallel, resumable collection of ramp-and-hold trajectories into a Zarr dataset.

Workers (a local process pool, or a Dask cluster) simulate whole trajectories; each compiles or
loads the robot's cached code once. The main process writes every finished trajectory into its
own chunks and marks it complete last, so an interruption never leaves a half-written
trajectory and ``resume=True`` continues where it stopped. Trajectory ``k`` of seed ``s`` is
the same whichever executor computes it (simulators are reset, Jacobians forgotten, between
trajectories).
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rodocp.compile import describe_build
from rodocp.control.scenario import NoisySensor
from rodocp.data import RampHoldSchedule
from rodocp.dataset import FORMAT_VERSION, DatasetError, open_store
from rodocp.progress import Progress, progress_bar
from rodocp.random_streams import DISJOINT, Stream, check_layout, generator
from rodocp.robot import Robot

__all__ = ["CollectionSettings", "CollectionSummary", "collect", "simulate_trajectory"]

FAILURE_POLICIES = ("skip", "retry")


@dataclass(frozen=True)
class CollectionSettings:
    """What to collect (stored with the dataset; a resumed run must use the same)."""

    trajectories: int = 480
    """Number of trajectories."""
    steps: int = 250
    """Steps per trajectory."""
    seed: int = 0
    """Seed of the ramp-and-hold targets."""
    dt: float = 0.01
    """Time step in s."""
    points_per_segment: int = 10
    """Backbone points recorded per segment."""
    u_max: float = 8.0
    """Targets are drawn U(0, u_max) N per tendon."""
    num_targets: int = 5
    """Ramp-and-hold targets per trajectory."""
    ramp_steps: int = 40
    """Steps per ramp."""
    hold_steps: int = 10
    """Steps per hold."""
    full_shape: bool = False
    """Also record the full-resolution backbone positions."""
    noise_mm: float = 0.0
    """σ of the sensor noise on the recorded points and segment base frames, mm
    (:class:`rodocp.control.scenario.NoisySensor`, seeded per trajectory); the tip, the
    tensions and the full shape stay exact."""
    random_streams: str = DISJOINT
    """The noise's random-stream layout (:mod:`rodocp.random_streams`; ``"overlapping"`` only
    reproduces data sets made before issue #35). The schedules are the same in both."""

    def __post_init__(self) -> None:
        for f in ("trajectories", "steps", "points_per_segment"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{f} must be an integer >= 1, got {v!r}")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be > 0 s, got {self.dt!r}")
        if not (np.isfinite(self.noise_mm) and self.noise_mm >= 0):
            raise ValueError(f"noise_mm must be a finite number >= 0, got {self.noise_mm!r}")
        check_layout(self.random_streams)

    def record(self) -> dict[str, Any]:
        """The settings as stored with a data set (``noise_mm`` and the noise's
        ``random_streams`` only when there is noise, so that noise-free data sets, which draw
        none, keep the record, and the resumability, they always had)."""
        out = asdict(self)
        if not out["noise_mm"]:
            del out["noise_mm"], out["random_streams"]
        return out

    def schedule(self, num_tendons: int, index: int) -> RampHoldSchedule:
        """The input schedule of trajectory ``index``."""
        return RampHoldSchedule(num_tendons, seed=self.seed, index=index, u_max=self.u_max,
                                num_targets=self.num_targets, ramp_steps=self.ramp_steps,
                                hold_steps=self.hold_steps)


@dataclass
class CollectionSummary:
    """What a collection run did."""

    path: Path
    completed: int
    """Trajectories completed by this run."""
    failed: int
    """Trajectories that failed in this run."""
    skipped: int
    """Trajectories already complete (resume) or failed before and skipped by policy."""
    total_complete: int
    """Complete trajectories in the store after the run."""
    seconds: float
    build: str = ""
    """How the robot's compiled code was obtained (:func:`rodocp.compile.describe_build`)."""


# -- worker side ------------------------------------------------------------------------------
_SIMULATORS: dict[tuple[str, float], Any] = {}


def _simulator(robot: Robot, dt: float):
    from rodocp.sim import Simulator

    key = (robot.spec_hash(), dt)
    if key not in _SIMULATORS:
        _SIMULATORS[key] = Simulator(robot, dt=dt)
    return _SIMULATORS[key]


def simulate_trajectory(robot: Robot, settings: CollectionSettings,
                        index: int) -> dict[str, Any]:
    """Simulate trajectory ``index`` and return its recorded arrays (or ``{"error": msg}``)."""
    from rodocp.sim import SimulationError

    sim = _simulator(robot, settings.dt)
    schedule = settings.schedule(robot.num_tendons, index)
    S = settings.steps
    rec = _empty_record(robot, settings)
    sensor = NoisySensor(settings.points_per_segment, 1e-3 * settings.noise_mm,
                         generator(Stream.TRAINING_NOISE, settings.seed, index,
                                   layout=settings.random_streams))
    try:
        shape = sim.reset()
        _record(rec, 0, shape, sensor, 0)
        for k in range(S):
            shape = sim.step(schedule.tension(k))
            _record(rec, k + 1, shape, sensor, sim.last_stats.iterations)
    except SimulationError as err:
        return {"index": index, "error": str(err)}
    rec["targets"] = schedule.targets
    rec["index"] = index
    return rec


def _empty_record(robot: Robot, settings: CollectionSettings) -> dict[str, np.ndarray]:
    S1, n, m = settings.steps + 1, robot.num_segments, robot.num_tendons
    P = settings.points_per_segment * n
    rec = {
        "points": np.zeros((S1, P, 3)), "base_positions": np.zeros((S1, n, 3)),
        "base_rotations": np.zeros((S1, n, 3, 3)), "tip_position": np.zeros((S1, 3)),
        "tip_rotation": np.zeros((S1, 3, 3)), "tensions": np.zeros((S1, m)),
        "time": np.zeros(S1), "iterations": np.zeros(S1, dtype=np.int32),
    }
    if settings.full_shape:
        rec["positions"] = np.zeros((S1, robot.num_nodes, 3))
    return rec


def _record(rec, k, shape, sensor: NoisySensor, iterations) -> None:
    measured = sensor.measure(shape)
    rec["points"][k] = measured.points
    rec["base_positions"][k], rec["base_rotations"][k] = (measured.base_positions,
                                                          measured.base_rotations)
    rec["tip_position"][k] = shape.tip_position
    rec["tip_rotation"][k] = shape.tip_rotation
    rec["tensions"][k] = shape.tensions
    rec["time"][k] = shape.time
    rec["iterations"][k] = iterations
    if "positions" in rec:
        rec["positions"][k] = shape.positions


# -- main side --------------------------------------------------------------------------------
def _create_store(path: Path, robot: Robot, settings: CollectionSettings):
    from rodocp import __version__

    group = open_store(path, "w")
    template = _empty_record(robot, settings)
    template["targets"] = np.zeros((settings.num_targets, robot.num_tendons))
    N = settings.trajectories
    for name, arr in template.items():
        fill = np.nan if arr.dtype.kind == "f" else 0
        group.create_array(name, shape=(N, *arr.shape), chunks=(1, *arr.shape),
                           dtype=arr.dtype, fill_value=fill)
    group.create_array("status", shape=(N,), chunks=(1,), dtype="i1", fill_value=0)
    group.attrs.update({
        "format": "rodocp-trajectories", "format_version": FORMAT_VERSION,
        "robot": robot.describe(), "robot_hash": robot.spec_hash(),
        "settings": settings.record(), "rodocp_version": __version__, "failures": {},
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    })
    return group


def _open_for_resume(path: Path, robot: Robot, settings: CollectionSettings):
    group = open_store(path, "r+")
    attrs = dict(group.attrs)
    if attrs.get("format") != "rodocp-trajectories":
        raise DatasetError(f"{path} exists and is not a rodocp dataset; choose another --out")
    if attrs.get("robot_hash") != robot.spec_hash():
        raise DatasetError(f"cannot resume {path}: it was collected for robot "
                           f"{attrs['robot']['name']!r}, not {robot.name!r}")
    stored = attrs.get("settings", {})
    mine = settings.record()
    diff = [f"{k}: stored {stored.get(k)!r}, requested {mine[k]!r}"
            for k in mine if stored.get(k) != mine[k]]
    if diff:
        raise DatasetError(f"cannot resume {path} with different settings ({'; '.join(diff)})")
    return group


def _write(group, rec: dict[str, Any]) -> None:
    k = rec["index"]
    for name in group:
        if name != "status":
            group[name][k] = rec[name]
    group["status"][k] = 1  # last: a trajectory is either complete or absent


def _record_failure(group, index: int, message: str) -> None:
    failures = dict(group.attrs.get("failures", {}))
    failures[str(index)] = message
    group.attrs["failures"] = failures
    group["status"][index] = -1


class _LocalPool:
    """Process-pool executor (spawned workers, each caching its simulator)."""

    def __init__(self, workers: int):
        self.workers = workers

    def run(self, robot, settings, indices) -> Iterator[dict[str, Any]]:
        if self.workers == 1:
            for i in indices:
                yield simulate_trajectory(robot, settings, i)
            return
        ctx = multiprocessing.get_context("spawn")
        # workers import rodocp, which limits BLAS to one thread (see rodocp/__init__.py)
        with cf.ProcessPoolExecutor(self.workers, mp_context=ctx) as pool:
            futures = [pool.submit(simulate_trajectory, robot, settings, i) for i in indices]
            try:
                for fut in cf.as_completed(futures):
                    yield fut.result()
            finally:
                for fut in futures:
                    fut.cancel()


class _DaskPool:
    """Dask distributed executor: an existing scheduler, or a local cluster started here."""

    def __init__(self, scheduler: str, workers: int):
        self.scheduler, self.workers = scheduler, workers

    def run(self, robot, settings, indices) -> Iterator[dict[str, Any]]:
        try:
            from dask.distributed import Client, LocalCluster, as_completed
        except ImportError:
            raise DatasetError("a Dask scheduler needs dask.distributed: "
                               "pip install 'dask[distributed]'") from None
        cluster = None
        if self.scheduler == "local":
            cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                   processes=True, dashboard_address=None)
            client = Client(cluster)
        else:
            client = Client(self.scheduler, timeout=30)
        try:
            futures = client.map(simulate_trajectory, [robot] * len(indices),
                                 [settings] * len(indices), list(indices), pure=False)
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


def collect(robot: Robot, out: str | Path, settings: CollectionSettings, *,
            workers: int = 1, scheduler: str | None = None, resume: bool = False,
            on_failure: str = "skip", progress: Progress = True) -> CollectionSummary:
    """Collect ramp-and-hold trajectories of ``robot`` into the Zarr store ``out``.

    Parameters
    ----------
    robot
        The robot to simulate.
    out
        Path of the ``.zarr`` store (created, or continued with ``resume``).
    settings
        What to collect.
    workers
        Local worker processes (1: in this process).
    scheduler
        Dask scheduler address (``tcp://host:8786``), or ``"local"`` for a local Dask cluster
        of ``workers`` processes. Overrides the process pool.
    resume
        Continue an existing store (same robot and settings), skipping complete trajectories.
    on_failure
        ``"skip"``: a trajectory whose simulation failed stays failed on resume;
        ``"retry"``: failed trajectories are simulated again.
    progress
        Progress report (see :func:`rodocp.progress.progress_bar`): a bar on a terminal,
        a line per 10 % into a file, ``"bar"`` to force the bar.
    """
    if on_failure not in FAILURE_POLICIES:
        raise ValueError(f"on_failure must be one of {FAILURE_POLICIES}, got {on_failure!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    path = Path(out)
    if path.exists() and not resume:
        raise DatasetError(f"{path} already exists; pass --resume to continue it or choose "
                           "another output")
    t0 = time.perf_counter()
    group = (_open_for_resume(path, robot, settings) if resume and path.exists()
             else _create_store(path, robot, settings))
    status = np.asarray(group["status"][:])
    todo_mask = status == 0 if on_failure == "skip" else status != 1
    todo = [int(i) for i in np.flatnonzero(todo_mask)]
    skipped = int(status.size - len(todo))
    build = ""
    if todo:
        # compile (or load) the robot's code once here: workers then load it from the
        # cache instead of each generating and compiling the same C code at once
        build = describe_build(_simulator(robot, settings.dt).compile_info)
    pool = _DaskPool(scheduler, workers) if scheduler else _LocalPool(workers)
    done = failed = 0
    bar = progress_bar(total=len(todo), desc=f"collect {robot.name}", unit="traj",
                       progress=progress)
    try:
        for rec in pool.run(robot, settings, todo):
            if "error" in rec:
                _record_failure(group, rec["index"], rec["error"])
                failed += 1
            else:
                _write(group, rec)
                done += 1
            bar.update(1)
    finally:
        bar.close()
    total = int(np.sum(np.asarray(group["status"][:]) == 1))
    return CollectionSummary(path, done, failed, skipped, total, time.perf_counter() - t0,
                             build)
