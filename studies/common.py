"""Shared plumbing of the study scripts: the recorded command and the results files."""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable
from pathlib import Path

from rodocp.provenance import code_version, data_folders, portable
from rodocp.random_streams import DISJOINT, OVERLAPPING, check_layout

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


def run_layout(run: dict) -> str:
    """The random-stream layout a logged run or a results file was made with (none recorded:
    before issue #35, the overlapping one)."""
    return run.get("random_streams", OVERLAPPING)


def counter_totals(runs: list[dict]) -> dict:
    """The controllers' rescues summed over ``runs`` (every run, failed ones too):
    ``cut_short_solves``, ``model_resets``, ``model_stalls``
    (:data:`rodocp.control.closed_loop.COUNTERS`); None where a run did not record the
    counter (runs logged before every run recorded all three), never a silent 0; and the
    commits that made the runs."""
    from rodocp.control.closed_loop import COUNTERS

    totals = {}
    for name in COUNTERS:
        key = "cut_short_solves" if name == "cut_short" else name
        totals[key] = (int(sum(r[name] for r in runs)) if all(name in r for r in runs)
                       else None)
    totals["commits"] = sorted({r.get("commit", "before #35 (not recorded)") for r in runs})
    return totals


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


def read_run_log(path: Path) -> dict[tuple, dict]:
    """The runs in a study's JSON-lines log, by (segments, controller, seed); {} if none yet.
    Runs of another random-stream layout (:func:`random_streams`) are not this run's: their
    targets and noise differ, so they are left out (and run again)."""
    done = {}
    if path.is_file():
        layout = random_streams()
        for line in path.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                if run_layout(r) == layout:
                    done[r["segments"], r["controller"], r["seed"]] = r
    return done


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
    loses nothing; re-running resumes) and to ``done``; prints progress at most every
    ``every`` runs and every 10 % when the output is not a terminal."""
    import time

    if not items:
        return
    t0 = time.perf_counter()
    step = every if sys.stdout.isatty() else max(every, len(items) // 10)
    _RUN_TIME["workers"] = workers
    try:
        with _results(run, items, workers, scheduler) as results, log.open("a") as fh:
            provenance = {"commit": code_version(), "random_streams": random_streams()}
            for i, r in enumerate(results):
                r.update(provenance)
                fh.write(json.dumps(r) + "\n")
                fh.flush()
                _RUN_TIME["runs"] += 1
                done[r["segments"], r["controller"], r["seed"]] = r
                if (i + 1) % step == 0 or i + 1 == len(items):
                    print(f"{i + 1}/{len(items)} runs, {time.perf_counter() - t0:.0f} s; "
                          f"{describe(r)}", flush=True)
    finally:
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


class _results:
    """Context manager yielding the results of ``run`` over ``items`` as they finish."""

    def __init__(self, run, items, workers: int, scheduler: str | None):
        self.run, self.items, self.workers, self.scheduler = run, items, workers, scheduler
        self._close: list = []

    def __enter__(self):
        if self.scheduler is None:
            import multiprocessing as mp

            pool = mp.get_context("spawn").Pool(self.workers)
            self._close.append(pool.terminate)
            return pool.imap_unordered(self.run, self.items)
        import cloudpickle
        from dask.distributed import Client, LocalCluster, as_completed

        cloudpickle.register_pickle_by_value(sys.modules[__name__])
        if self.scheduler == "local":
            cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                   processes=True, dashboard_address=None)
            self._close.append(cluster.close)
            client = Client(cluster)
        else:
            client = Client(self.scheduler)
        self._close.insert(0, client.close)
        module, name = _study_function(self.run)
        folder = str(Path(__file__).parent.resolve())
        futures = [client.submit(call_study_function, module, name, folder, item, pure=False)
                   for item in self.items]
        return (f.result() for f in as_completed(futures))

    def __exit__(self, *exc) -> None:
        for close in self._close:
            close()
