"""Shared plumbing of the study scripts: the recorded command and the results files."""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable
from pathlib import Path

from rodocp.compare import runs
from rodocp.compare.runs import run_layout  # noqa: F401  (the studies' and tests' import)
from rodocp.provenance import code_version, data_folders, portable
from rodocp.random_streams import DISJOINT, check_layout

RESULTS = Path(__file__).parent / "results"
RESULTS_BY_DYNAMICS = {"full": RESULTS, "paper": RESULTS / "paper_dynamics"}
"""Where each rod dynamics' results go: the same file names and schema in both."""


STREAMS_VARIABLE = "RODOCP_RANDOM_STREAMS"
"""Environment variable naming the random-stream layout of a study run (default
``"disjoint"``; ``"overlapping"`` only reproduces the results made before issue #35, as the
fixture tests do for the committed cells that record no layout)."""


def random_streams() -> str:
    """The random-stream layout of this study run (:data:`STREAMS_VARIABLE`)."""
    return check_layout(os.environ.get(STREAMS_VARIABLE, DISJOINT))


def command(argv: list[str] | None) -> str:
    """The command line that produced a result (recorded in its JSON)."""
    return " ".join([Path(sys.argv[0]).name] + (argv if argv is not None else sys.argv[1:]))


def add_provenance_options(parser, *, also_from: bool = False) -> None:
    """``--interrupted COMMAND`` (and optionally ``--also-from COMMAND``) for a resumable
    study: with --plot-only, record commands whose runs are in the log although they never
    wrote the summary themselves."""
    parser.add_argument("--interrupted", action="append", default=[], metavar="COMMAND",
                        help="with --plot-only: record a run that was stopped before it wrote "
                             "the summary (its finished runs are in the log)")
    if also_from:
        parser.add_argument("--also-from", action="append", default=[], metavar="COMMAND",
                            help="with --plot-only: record another command whose runs share "
                                 "the log (e.g. offset_free.py)")


#: wall time and number of the closed-loop runs this process did (``run_logged``), recorded
#: by ``write_results`` under ``run_times`` with the command that did them
_RUN_TIME = {"command": None, "seconds": 0.0, "runs": 0, "workers": 0}


def recorded_commands(previous: Path, argv: list[str] | None, args) -> list[str]:
    """The commands behind a resumable study's log: those its previous results JSON lists,
    this one (unless ``--plot-only``), and those named by the provenance options."""
    _RUN_TIME["command"] = command(argv)
    commands = json.loads(previous.read_text()).get("commands", []) if previous.is_file() else []
    if not args.plot_only and command(argv) not in commands:
        commands.append(command(argv))
    commands += [f"{c} (stopped early)" for c in args.interrupted
                 if f"{c} (stopped early)" not in commands]
    commands += [c for c in getattr(args, "also_from", []) if c not in commands]
    return commands


def write_results(folder: str | Path, name: str, results: dict,
                  plot: Callable[[dict, Path], None], indent: int | None = 1) -> Path:
    """Write ``<folder>/<name>.json`` and the figure ``<name>.png`` made from it."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = folder / f"{name}.json"
    results = dict(results, random_streams=random_streams(), written_by=code_version(),
                   run_times=_run_times(out))
    # no path of this machine: the data folder is DATA, the repository's files relative
    commands = results.get("commands") or [results.get("command") or command(None)]
    results = portable(results, data=data_folders(commands[-1]))
    out.write_text(json.dumps(results, indent=indent))
    plot(results, out.with_suffix(".png"))
    print(f"wrote {out} and {out.with_suffix('.png')}")
    return out


def _run_times(out: Path) -> list[dict]:
    """The ``run_times`` of ``out`` (a results JSON) with this process's runs added: one entry
    per command, its wall time, runs, workers and the machine's cores and load."""
    previous = json.loads(out.read_text()).get("run_times", []) if out.is_file() else []
    if not _RUN_TIME["runs"]:
        return previous
    entry = {"command": _RUN_TIME["command"] or command(None),
             "seconds": round(_RUN_TIME["seconds"], 1), "runs": _RUN_TIME["runs"],
             "workers": _RUN_TIME["workers"], "cores": os.cpu_count(),
             "load_average_1min": round(os.getloadavg()[0], 2)}
    _RUN_TIME.update(seconds=0.0, runs=0)  # recorded once
    return previous + [entry]


def study_key(run: dict) -> tuple:
    """(segments, controller, seed): a study's key of a logged run."""
    return run["segments"], run["controller"], run["seed"]


def read_run_log(path: Path) -> dict[tuple, dict]:
    """The runs in a study's JSON-lines log, by (segments, controller, seed); {} if none yet.
    Runs of another random-stream layout (:func:`random_streams`) are not this run's: their
    targets and noise differ, so they are left out (and run again)."""
    return runs.read_run_log(path, random_streams(), key=study_key)


def add_dynamics_options(parser) -> None:
    """``--dynamics full|paper`` (as in every ``rodocp`` command) and ``--results``, whose
    default is the dynamics' own folder (:data:`RESULTS_BY_DYNAMICS`)."""
    from rodocp.cli.common import add_dynamics_option

    add_dynamics_option(parser)
    parser.set_defaults(dynamics="full")
    parser.add_argument("--results", default=None,
                        help="output folder (default: studies/results for the full physics, "
                             "studies/results/paper_dynamics for the paper's dynamics)")


def results_folder(args) -> Path:
    """The folder a study writes its JSON and figures to."""
    return Path(args.results) if args.results else RESULTS_BY_DYNAMICS[args.dynamics]


def study_parser(doc: str, data_help: str = "folder with datasets and models"):
    """Argument parser of a study with ``doc`` as its help: --data, --steps, --dynamics,
    --results."""
    import argparse

    parser = argparse.ArgumentParser(description=doc,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", default="data", help=data_help)
    parser.add_argument("--steps", type=int, default=200)
    add_dynamics_options(parser)
    return parser


def study_robot(segments: int | str, dynamics: str):
    """A paper robot (``tendon_<N>seg``, or any model name) with the given rod dynamics."""
    import rodocp

    name = f"tendon_{segments}seg" if isinstance(segments, int) else segments
    return rodocp.load_robot(name, dynamics=dynamics)


def add_logged_options(parser, *, also_from: bool = False) -> None:
    """Options of a study that logs its runs: --workers, --plot-only and the provenance ones."""

    parser.add_argument("--workers", type=int, default=max(1, (os.cpu_count() or 1)))
    parser.add_argument("--scheduler",
                        help="run the closed loops on a Dask cluster: a scheduler address "
                             "(tcp://HOST:PORT) or 'local' (a local cluster of --workers "
                             "processes); default: a local process pool")
    parser.add_argument("--plot-only", action="store_true", help="rebuild JSON/figure from log")
    add_provenance_options(parser, also_from=also_from)


def rollout_parser(doc: str):
    """Argument parser of the closed-loop studies: --data, --steps, --rrd-dir, --results."""
    parser = study_parser(doc)
    parser.add_argument("--rrd-dir", help="where the .rrd rollouts go (default <data>/rrd)")
    return parser


def rrd_folder(args) -> Path:
    """The folder for a study's .rrd files (outside git: several MB each)."""
    return Path(args.rrd_dir) if args.rrd_dir else Path(args.data) / "rrd"


def run_logged(run: Callable[[tuple], dict], items: list[tuple], log: Path, done: dict,
               workers: int, describe: Callable[[dict], str], every: int = 1,
               scheduler: str | None = None) -> None:
    """Run ``items`` in a spawn pool (or on a Dask cluster: ``scheduler`` = an address or
    ``"local"``), appending every finished run to the JSON-lines ``log`` at once (a crash
    loses nothing; re-running resumes) and to ``done``
    (:func:`rodocp.compare.runs.run_logged`); the wall time and runs count in the results'
    ``run_times``."""
    import functools
    import time

    if not items:
        return
    t0 = time.perf_counter()
    _RUN_TIME["workers"] = workers
    remote = None
    if scheduler is not None:  # Dask workers lack this folder on their import path
        import cloudpickle

        cloudpickle.register_pickle_by_value(sys.modules[__name__])
        module, name = _study_function(run)
        remote = functools.partial(call_study_function, module, name,
                                   str(Path(__file__).parent.resolve()))
    before = len(done)
    try:
        runs.run_logged(
            run, items, log, done, workers=workers,
            describe=describe, every=every, scheduler=scheduler, remote=remote, key=study_key,
            provenance={"commit": code_version(), "random_streams": random_streams()})
    finally:  # runs finished before an interrupt count too
        _RUN_TIME["runs"] += len(done) - before
        _RUN_TIME["seconds"] += time.perf_counter() - t0


def _study_function(run: Callable) -> tuple[str, str]:
    """(module, name) of a study's worker function, importable from this folder."""
    module = run.__module__
    if module == "__main__":
        module = Path(sys.modules["__main__"].__file__).stem
    return module, run.__name__


def call_study_function(module: str, name: str, folder: str, item: tuple) -> dict:
    """Run ``module.name(item)`` in a Dask worker, which does not have this folder on its
    import path (this module travels to it by value)."""
    import importlib

    if folder not in sys.path:
        sys.path.insert(0, folder)
    return getattr(importlib.import_module(module), name)(item)


def tuning_results(dynamics: str) -> Path:
    """The mpc_tuning results of one rod dynamics (the "tuned R" controllers read them)."""
    return RESULTS_BY_DYNAMICS[dynamics] / "mpc_tuning.json"
