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
