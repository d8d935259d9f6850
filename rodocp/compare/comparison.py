"""Koopman MPC against nonlinear MPC on any robot, as on hardware: :func:`compare`.

The comparison collects each true robot's data (with the scenario's sensor noise), fits the
Koopman models, runs every controller to every seeded target, and writes into its output
folder:

* ``runs.jsonl``, the run log: every finished run at once (Ctrl-C or a crash loses nothing;
  ``resume=True`` continues it);
* ``results.json``: the command, the settings, the models' descriptions and fit reports, the
  table (:mod:`rodocp.compare.summary`), the failures and the git commit;
* ``report.md`` with ``error_over_time.png`` (:mod:`rodocp.compare.report`);
* ``rollouts/<controller>.rrd``: the first target's rollout of every controller.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from rodocp.compare.controllers import (
    CONTROLLERS,
    DEFAULT_CONTROLLERS,
    resolve_controllers,
    settings_record,
    short_name,
)
from rodocp.compare.data import (
    data_path,
    ensure_true_data,
    ensure_true_model,
    strain_model_record,
    true_model_file,
)
from rodocp.compare.runs import RunLogError, read_run_log, run_logged, run_target
from rodocp.compare.settings import DATA_TRAJECTORIES
from rodocp.compare.summary import summarize
from rodocp.compare.world import (
    DT,
    TRUE_ROBOTS,
    floor_rms_mm,
    has_true_robots,
    world,
    world_key,
)
from rodocp.provenance import code_version
from rodocp.random_streams import DISJOINT, check_layout
from rodocp.robot import Robot

__all__ = ["ComparisonSettings", "Comparison", "compare", "ComparisonError", "fixed_settings"]

LOG = "runs.jsonl"
SETTINGS = "settings.json"
RESULTS = "results.json"


class ComparisonError(ValueError):
    """A comparison that cannot start as asked (e.g. an output folder of other settings)."""


@dataclass(frozen=True)
class ComparisonSettings:
    """What a comparison runs.

    Parameters
    ----------
    scenario
        A named scenario (:data:`rodocp.control.scenario.SCENARIOS`).
    targets
        Seeded targets (seeds 0 … targets − 1), cycling through the true robots.
    steps
        Closed-loop steps of 10 ms per target.
    controllers
        Long or short names (:data:`rodocp.compare.controllers.ALIASES`).
    trajectories
        Ramp-and-hold trajectories collected from each true robot for its Koopman model.
    random_streams
        The random-stream layout (:mod:`rodocp.random_streams`).
    """

    scenario: str = "realistic"
    targets: int = 10
    steps: int = 200
    controllers: tuple[str, ...] = DEFAULT_CONTROLLERS
    trajectories: int = DATA_TRAJECTORIES
    random_streams: str = DISJOINT
    names: tuple[str, ...] = field(init=False)

    def __post_init__(self) -> None:
        from rodocp.control.scenario import SCENARIOS

        if self.scenario not in SCENARIOS:
            raise ComparisonError(f"unknown scenario {self.scenario!r}; allowed: "
                                  f"{', '.join(SCENARIOS)}")
        for key, low in (("targets", 1), ("steps", 1), ("trajectories", 4)):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ComparisonError(f"{key} must be an integer >= {low}, got {value!r}")
        check_layout(self.random_streams)
        try:
            names = resolve_controllers(list(self.controllers))
        except ValueError as err:
            raise ComparisonError(str(err)) from None
        object.__setattr__(self, "names", tuple(names))

    def record(self) -> dict:
        """JSON-able settings (the controllers by long name)."""
        out = asdict(self)
        out["controllers"] = list(out.pop("names"))
        return out


@dataclass
class Comparison:
    """The outcome of :func:`compare`: the results (as written to ``results.json``) and where
    the report is."""

    results: dict
    out: Path

    @property
    def failing(self) -> dict[str, str]:
        """Controllers that failed on every target, with the first target's diagnosis."""
        return self.results["failing_controllers"]

    @property
    def report(self) -> Path:
        return self.out / "report.md"


def _run_item(item: tuple) -> dict:
    """One closed loop of a comparison (worker process)."""
    data, robot, name, seed, steps, scenario, streams, trajectories, rrd = item
    w = world(scenario, seed, random_streams=streams)
    return run_target(data, robot, name, seed, steps, w, trajectories, rrd=rrd)


def _describe(r: dict) -> str:
    head = f"{short_name(r['controller'])}, target {r['seed']}"
    if r["final_rms_mm"] is None:
        return f"{head}: stopped ({r['error'][:120]})"
    return (f"{head}: final RMS {r['final_rms_mm']:.2f} mm, solve median "
            f"{r['solve_ms_median']:.1f} ms" + (" (failed)" if r.get("diagnosis") else ""))


def _flat(record: dict, prefix: str = "") -> dict:
    """A nested settings record as ``{"a.b": value}``, so that a difference names its key."""
    out = {}
    for key, value in record.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def fixed_settings(robot: Robot, settings: ComparisonSettings) -> dict:
    """Every setting of a comparison that changes one of its numbers, flat: the robot and its
    hash, the scenario, steps, data and random-stream layout, and every controller's and
    model's settings (:func:`~rodocp.compare.controllers.settings_record`). The targets and
    the controllers only add runs: a resume may change them."""
    record = {"robot": robot.name, "robot_hash": robot.spec_hash(),
              **{k: v for k, v in settings.record().items()
                 if k in ("scenario", "steps", "trajectories", "random_streams")},
              "protocol": settings_record(settings.trajectories)}
    return json.loads(json.dumps(_flat(record)))  # tuples as lists, as read back


def _check_out(out: Path, robot: Robot, settings: ComparisonSettings, resume: bool,
               restart_on_change: bool, owner: str) -> None:
    """A new output folder gets the settings; a resumed one must hold the same, each differing
    setting named (or, with ``restart_on_change``, a run log that ``owner`` wrote is
    cleared; another's never is)."""
    fixed = fixed_settings(robot, settings)
    path = out / SETTINGS
    if (out / LOG).is_file() and not resume:
        raise ComparisonError(f"{out} holds a comparison's run log: continue it with --resume, "
                              f"or choose another --out")
    if resume and (out / LOG).is_file() and not path.is_file():
        raise ComparisonError(f"--resume: {out} holds a run log without its {SETTINGS}; "
                              f"choose another --out")
    if resume and path.is_file():
        before = json.loads(path.read_text())
        written_by = before.pop("written_by", "compare")
        keys = sorted(set(before) | set(fixed))
        changed = {k: (before.get(k), fixed.get(k)) for k in keys
                   if before.get(k) != fixed.get(k)}
        what = "; ".join(f"{k}: {a!r} before, {b!r} now" for k, (a, b) in changed.items())
        if changed and restart_on_change and written_by == owner:
            print(f"{out} was run with other settings ({what}): starting its runs afresh "
                  f"(the collected data are kept)", flush=True)
            (out / LOG).unlink(missing_ok=True)
        elif changed:
            raise ComparisonError(f"--resume: {out} was run by 'rodocp {written_by}' with other "
                                  f"settings ({what}); choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({**fixed, "written_by": owner}, indent=1))


def compare(robot: Robot, out: str | Path, settings: ComparisonSettings | None = None, *,
            workers: int = 1, scheduler: str | None = None, resume: bool = False,
            restart_on_change: bool = False, command: str | None = None,
            progress=False, owner: str = "compare") -> Comparison:
    """Compare controllers on ``robot`` in a scenario, as on hardware, and write the report.

    Parameters
    ----------
    robot
        The nominal robot: what the model-based controllers know. Its true robots are drawn
        from it by the scenario (:meth:`rodocp.control.scenario.Scenario.true_robot`).
    out
        Output folder: run log, data, models, results, report and rollouts.
    settings
        What to run (default :class:`ComparisonSettings`).
    workers, scheduler
        Local processes, or a Dask scheduler address (``"local"``: a local cluster of
        ``workers`` processes), for the data collection and the closed loops.
    resume
        Continue the run log of an earlier, interrupted call with the same settings.
    restart_on_change
        With ``resume``: clear a run log made with other settings instead of refusing it, if
        ``owner`` wrote it (a log of another command is never deleted).
    command
        The command line, recorded in the results.
    progress
        Progress bars of the data collection.
    owner
        The command that runs the comparison (``"compare"``, ``"demo"``), recorded with its
        settings.

    Returns
    -------
    Comparison
        The results and the output folder. A KeyboardInterrupt propagates after the log has
        kept every finished run.

    Raises
    ------
    ComparisonError
        For an output folder of another comparison, or invalid settings.
    """
    from rodocp.compare.report import write_report

    settings = settings or ComparisonSettings()
    commit = code_version()  # the code that runs: read before anything else
    t0 = time.perf_counter()
    out = Path(out)
    _check_out(out, robot, settings, resume, restart_on_change, owner)
    data = out / "data"
    worlds = list({w.seed: w for w in (world(settings.scenario, k,
                                             random_streams=settings.random_streams)
                                       for k in range(min(TRUE_ROBOTS, settings.targets)))
                   }.values())  # one world of the nominal robot where it has no true robots
    plants = [w.true_robot(robot) for w in worlds]
    log = out / LOG
    done = read_run_log(log, settings.random_streams)
    rollouts = out / "rollouts"
    rollouts.mkdir(exist_ok=True)
    items = [(str(data), robot, name, seed, settings.steps, settings.scenario,
              settings.random_streams, settings.trajectories,
              str(rollouts / f"{_file_name(name)}.rrd") if seed == 0 else None)
             for seed in range(settings.targets) for name in settings.names
             if (robot.name, name, seed) not in done]
    # the model-based controllers compile while the data are collected (the compile cache's
    # lock makes the runs wait for that code instead of compiling it again)
    preparing = _prepare_in_background(robot, {item[2] for item in items}, scheduler)
    try:
        fits = {}
        kinds = sorted({CONTROLLERS[n].model for n in settings.names
                        if CONTROLLERS[n].data_driven})
        for w, plant in zip(worlds, plants, strict=True) if kinds else ():
            label = (f"true robot {w.seed} ({plant.name})" if has_true_robots(w)
                     else f"the nominal robot ({plant.name})")
            for kind in kinds:
                name = label if kind == "koopman" else f"{label}, {kind} model"
                try:  # a failed collection or fit is the failure of its controllers' runs
                    ensure_true_data(data, plant, w, settings.trajectories, workers=workers,
                                     scheduler=scheduler, progress=progress)
                    model = ensure_true_model(data, plant, w, settings.trajectories,
                                              report=True, kind=kind, nominal=robot)
                    fits[name] = (_fit_report(model, data, plant, w, settings.trajectories)
                                  if kind == "koopman" else
                                  {"world": world_key(w), "description": "calibrated robot "
                                   f"{model.name} ({model.spec_hash()[:12]})"}
                                  if kind == "calibrated" else
                                  {"world": world_key(w), **strain_model_record(model)})
                except Exception as exc:  # noqa: BLE001  (its runs say why, and the rest run)
                    fits[name] = {"world": world_key(w),
                                  "error": f"{type(exc).__name__}: {exc}"}
                    print(f"{name}: its {kind} model could not be made ({exc}); its "
                          f"controllers' runs fail", flush=True)
        timings = {"data_and_models": round(time.perf_counter() - t0, 1)}
        if items:
            print(f"{len(items)} closed loops of {settings.steps} steps to go "
                  f"({len(done)} in the log; data and models took "
                  f"{timings['data_and_models']:.0f} s)", flush=True)
        provenance = {"commit": commit, "random_streams": settings.random_streams}
        t_runs = time.perf_counter()
        run_logged(_run_item, items, log, done, workers=workers, describe=_describe,
                   provenance=provenance, scheduler=scheduler)
        timings["closed_loops"] = round(time.perf_counter() - t_runs, 1)
    except KeyboardInterrupt:
        print(f"interrupted: {len(done)} finished runs are kept in {log}; continue with "
              f"--resume", flush=True)
        raise
    except RunLogError as exc:
        raise ComparisonError(f"{exc} with --resume") from None
    finally:
        if preparing is not None:
            preparing.terminate()  # done by now, unless the runs stopped early
            preparing.join()
    runs = [r for r in done.values() if r["controller"] in settings.names
            and r["seed"] < settings.targets]
    modes = _modes(robot, settings.steps * DT)
    noise = worlds[0].noise_mm
    table = summarize(runs, noise).get(robot.name, {})
    failures = _failures(table, settings.names)
    results = {
        "command": command, "robot": robot.name, "robot_hash": robot.spec_hash(),
        "dynamics": robot.dynamics, "settings": settings.record(),
        "scenario": dict(worlds[0].describe(), seed=None,
                         true_robot_seeds=[w.seed for w in worlds]),
        "true_robots": {f"true robot {w.seed}": {"name": p.name, "hash": p.spec_hash()}
                        for w, p in zip(worlds, plants, strict=True)},
        "floor_rms_mm": floor_rms_mm(noise), "protocol": settings_record(settings.trajectories),
        "models": fits, "modes": modes, "table": table,
        "failures": failures,
        "failing_controllers": {n: f["diagnoses"][0] for n, f in failures.items()
                                if f["failed"] == f["runs"] > 0},
        "rollouts": {short_name(n): f"rollouts/{_file_name(n)}.rrd" for n in settings.names
                     if (rollouts / f"{_file_name(n)}.rrd").is_file()},
        "commit": commit, "commits": sorted({r.get("commit", "?") for r in runs}),
        "wall_seconds": round(time.perf_counter() - t0, 1), "timings_s": timings,
    }
    (out / RESULTS).write_text(json.dumps(results, indent=1))
    write_report(results, runs, out)
    return Comparison(results, out)


def _prepare(robot: Robot, names: list[str]) -> None:
    """Build (and so compile) the controllers ``names`` (a process of its own); a failure is
    left to the runs, which report it. Ctrl-C is its parent's to handle: the parent ends this
    process, which says nothing."""
    import signal

    from rodocp.compare.controllers import make_controller

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        for name in names:
            make_controller(name, robot, robot, None)
    except (Exception, KeyboardInterrupt):  # noqa: BLE001  (the run that builds it again says why)
        return


def _prepare_in_background(robot: Robot, names: set[str], scheduler: str | None):
    """A process compiling the model-based controllers, when the runs are local and some
    controller needs it (None otherwise)."""
    from rodocp.compare.controllers import OPEN_LOOP, ORACLE

    heavy = sorted(n for n in names
                   if not CONTROLLERS[n].data_driven and n not in (OPEN_LOOP, ORACLE))
    if not heavy or scheduler not in (None, "local"):
        return None
    import multiprocessing as mp

    process = mp.get_context("spawn").Process(target=_prepare, args=(robot, heavy),
                                              daemon=True)
    process.start()
    return process


def _file_name(name: str) -> str:
    """A controller's rollout file name (its short name, file-safe)."""
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in short_name(name))


def _modes(robot: Robot, window_s: float) -> dict:
    """The nominal robot's first natural modes at the straight shape (the NMPC's 5-node model,
    :func:`rodocp.modes.natural_modes`) against the window; an error is recorded, not
    raised."""
    from rodocp.modes import natural_modes

    try:
        m = natural_modes(robot, nodes_per_segment=5)
    except Exception as exc:  # noqa: BLE001  (a fact of the report, not a reason to stop)
        return {"error": f"{type(exc).__name__}: {exc}"}
    return {"description": m.describe(), "first_period_s": m.first_period_s,
            "periods_s": [x.period_s for x in m.modes],
            "damping_ratios": [x.damping_ratio for x in m.modes],
            "nodes_per_segment": m.nodes_per_segment, "window_s": window_s,
            "window_shorter_than_first_period": bool(m.first_period_s
                                                     and window_s < m.first_period_s)}


def _failures(table: dict, names) -> dict:
    """Per controller: runs, failed runs (:func:`rodocp.compare.summary.failure_reason`) and
    their reasons, by target seed, from the table's rows."""
    out = {}
    for name in names:
        row = table.get(name, {"runs": 0, "failures": []})
        out[name] = {"runs": row["runs"], "failed": len(row["failures"]),
                     "failed_seeds": [f["seed"] for f in row["failures"]],
                     "diagnoses": [f["reason"] for f in row["failures"]]}
    return out


def _fit_report(model, data: Path, plant: Robot, w, trajectories: int) -> dict:
    """A true robot's model: its description, spectral radius, data, the open-loop error
    60 steps ahead on the last tenth of its trajectories (in sample: the model is fitted on
    all), against holding the last shape, and the fit's warnings."""
    from rodocp.dataset import TrajectoryDataset
    from rodocp.koopman.quality import fit_warnings, multistep_validation

    ds = TrajectoryDataset(data_path(data, plant, w, trajectories), plant)
    last = ds.complete[-max(1, ds.complete.size // 10):]
    check = multistep_validation(model, ds, last)
    p = model.provenance
    return {"world": world_key(w), "file": str(true_model_file(data, plant, w, trajectories)
                                                .relative_to(data.parent)),
            "description": model.describe(), "spectral_radius": model.spectral_radius(),
            "snapshots": p.get("snapshots"), "regressors": p.get("regressors"),
            "failed_trajectories": len(ds.failures),
            "in_sample_open_loop": check, "warnings": fit_warnings(model)}
