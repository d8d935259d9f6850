"""What every benchmark writes besides printing: ``benchmarks/results/<name>.json``.

The file holds the command that produced it, the machine and its load, the raw figures, and
``rows`` (what, measured, target) from which ``tools/docs_tables.py`` builds the performance
table of the docs.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

from rodocp.provenance import code_version, portable

FOLDER = Path(__file__).resolve().parent / "results"


def row(what: str, measured: str, target: str | None = None) -> dict:
    """One line of the performance table."""
    return {"what": what, "measured": measured, "target": target or "—"}


def verdict(value: float, target: float) -> str:
    """``"met"`` or ``"MISSED"`` for a figure whose target is an upper bound."""
    return "met" if value <= target else "MISSED"


def write(name: str, rows: list[dict], figures: dict) -> Path:
    """Write ``benchmarks/results/<name>.json`` and say so."""
    FOLDER.mkdir(exist_ok=True)
    path = FOLDER / f"{name}.json"
    out = {"command": " ".join(["python", f"benchmarks/{Path(sys.argv[0]).name}",
                                *sys.argv[1:]]),
           "machine": f"{platform.machine()}, {os.cpu_count()} cores",
           "load_average_1min": round(os.getloadavg()[0], 2), "commit": code_version(),
           "date": time.strftime("%Y-%m-%d"), "rows": rows, "figures": figures}
    out = portable(out)  # no path of this machine (a --data folder is written DATA)
    path.write_text(json.dumps(out, indent=1))
    print(f"wrote {path}")
    return path


def measured_elsewhere(script: str, *args: str, checkout: str | None = None,
                       cache: str | None = None) -> dict:
    """Run ``script --measure ARGS`` in a fresh process and read the JSON of its last line:
    with ``checkout``'s rodocp first on the path (a source tree of an earlier commit, so that a
    speed-up is old against new code in one run) and/or the compile cache ``cache``."""
    env = dict(os.environ)
    if checkout:
        env["PYTHONPATH"] = os.path.abspath(checkout)
    if cache:
        env["RODOCP_CACHE"] = cache
    out = subprocess.run([sys.executable, script, "--measure", *map(str, args)], env=env,
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])
