"""Replace table cells of a committed study's results JSON by those of a fresh run.

A study's summary is rebuilt from its run log, which lives beside the data sets, outside the
repository. When only some (robot, controller) cells are re-run on another machine, their
fresh summary is written elsewhere (``--results FOLDER``) and merged here: the cells, their
model descriptions, the command and its run times are copied, everything else is kept, and
the figure is redrawn from the merged table.

Run:  python tools/merge_study_cells.py FRESH.json COMMITTED.json
      (COMMITTED's file name names the study whose figure is redrawn: shape_control.json,
      koopman_vs_nmpc.json)
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "studies"))


def merge(fresh_path: Path, committed_path: Path) -> list[tuple[str, str]]:
    """Merge ``fresh_path`` into ``committed_path``; returns the (robot, controller) cells."""
    fresh = json.loads(fresh_path.read_text())
    out = json.loads(committed_path.read_text())
    if fresh.get("dynamics") != out.get("dynamics"):
        raise ValueError(f"dynamics differ: {fresh.get('dynamics')} vs {out.get('dynamics')}")
    cells = []
    for robot, controllers in fresh["table"].items():
        for controller, cell in controllers.items():
            out["table"].setdefault(robot, {})[controller] = cell
            cells.append((robot, controller))
    if "models" in out:
        out["models"].update(fresh.get("models", {}))
    for c in fresh.get("commands", []):
        note = f"{c} (merged from its own run log by tools/merge_study_cells.py)"
        if note not in out["commands"]:
            out["commands"].append(note)
    out["run_times"] = out.get("run_times", []) + fresh.get("run_times", [])
    committed_path.write_text(json.dumps(out, indent=1))
    study = importlib.import_module(committed_path.stem)
    study.plot(out, committed_path.with_suffix(".png"))
    return cells


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("fresh", type=Path, help="the fresh run's results JSON")
    parser.add_argument("committed", type=Path, help="the committed results JSON to update")
    args = parser.parse_args()
    for robot, controller in merge(args.fresh, args.committed):
        print(f"merged {robot}: {controller}")
