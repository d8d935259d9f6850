"""Shared plumbing of the study scripts: the recorded command and the results files."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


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


def recorded_commands(previous: Path, argv: list[str] | None, args) -> list[str]:
    """The commands behind a resumable study's log: those its previous results JSON lists,
    this one (unless ``--plot-only``), and those named by the provenance options."""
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
    out.write_text(json.dumps(results, indent=indent))
    plot(results, out.with_suffix(".png"))
    print(f"wrote {out} and {out.with_suffix('.png')}")
    return out


def read_run_log(path: Path) -> dict[tuple, dict]:
    """The runs in a study's JSON-lines log, by (segments, controller, seed); {} if none yet."""
    done = {}
    if path.is_file():
        for line in path.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                done[r["segments"], r["controller"], r["seed"]] = r
    return done


def study_parser(doc: str, data_help: str = "folder with datasets and models"):
    """Argument parser of a study with ``doc`` as its help: --data, --steps, --results."""
    import argparse

    parser = argparse.ArgumentParser(description=doc,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", default="data", help=data_help)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--results", default=str(RESULTS))
    return parser


def add_logged_options(parser, *, also_from: bool = False) -> None:
    """Options of a study that logs its runs: --workers, --plot-only and the provenance ones."""
    import os

    parser.add_argument("--workers", type=int, default=max(1, (os.cpu_count() or 1)))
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
               workers: int, describe: Callable[[dict], str], every: int = 1) -> None:
    """Run ``items`` in a spawn pool, appending every finished run to the JSON-lines ``log``
    at once (a crash loses nothing; re-running resumes) and to ``done``; prints progress."""
    import multiprocessing as mp
    import time

    if not items:
        return
    t0 = time.perf_counter()
    with mp.get_context("spawn").Pool(workers) as pool, log.open("a") as fh:
        for i, r in enumerate(pool.imap_unordered(run, items)):
            fh.write(json.dumps(r) + "\n")
            fh.flush()
            done[r["segments"], r["controller"], r["seed"]] = r
            if (i + 1) % every == 0 or i + 1 == len(items):
                print(f"{i + 1}/{len(items)} runs, {time.perf_counter() - t0:.0f} s; "
                      f"{describe(r)}", flush=True)
