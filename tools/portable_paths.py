"""Rewrite the committed results so that they hold no path of the machine that made them.

Run:  python tools/portable_paths.py [--check]

Every committed ``*.json`` and notebook (``git ls-files``) is read, and every absolute path in
its texts is made portable by :func:`rodocp.provenance.portable`: under the data folder of the
file's recorded commands (``--data X``) as ``DATA/…``, under the repository relative to it,
elsewhere as ``…/NAME``. Studies and benchmarks write portable paths themselves; this tool
rewrote the results written before they did. ``--check`` lists the files that would change
and exits 1 if any would.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from rodocp.provenance import ABSOLUTE_PATH, data_folders, portable

ROOT = Path(__file__).resolve().parents[1]


def committed_files() -> list[Path]:
    """The repository's committed JSON files and notebooks."""
    out = subprocess.run(["git", "ls-files", "*.json", "*.ipynb"], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.split()
    return [ROOT / f for f in out]


def committed_data_folders(paths: list[Path]) -> list[str]:
    """Every data folder that the committed files' recorded commands name (``--data X``)."""
    return sorted({folder for p in paths for folder in data_folders(p.read_text())})


def _portable_notebook(nb: dict, data: list[str]) -> dict:
    """A notebook's sources and text outputs made portable (never its images' base64)."""
    for cell in nb["cells"]:
        cell["source"] = portable(cell["source"], data)
        for out in cell.get("outputs", []):
            if "text" in out:
                out["text"] = portable(out["text"], data)
            if "text/plain" in out.get("data", {}):
                out["data"]["text/plain"] = portable(out["data"]["text/plain"], data)
    return nb


def rewritten(path: Path, data: list[str]) -> str | None:
    """The portable text of ``path`` (its paths under ``data`` written DATA/…), or None when
    it holds no absolute path."""
    text = path.read_text()
    if not ABSOLUTE_PATH.search(text):
        return None
    value = json.loads(text)
    second = text.splitlines()[1] if text.count("\n") else ""
    indent = (len(second) - len(second.lstrip())) or None  # the file's own layout
    if path.suffix == ".ipynb":
        return json.dumps(_portable_notebook(value, data), indent=indent,
                          ensure_ascii=False) + "\n"
    return json.dumps(portable(value, data), indent=indent) + ("\n" if text.endswith("\n")
                                                               else "")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true",
                        help="only list the files that hold absolute paths")
    args = parser.parse_args()
    changed = []
    files = committed_files()
    data = committed_data_folders(files)
    for path in files:
        new = rewritten(path, data)
        if new is not None and new != path.read_text():
            changed.append(path.relative_to(ROOT))
            if not args.check:
                path.write_text(new)
    verb = "would rewrite" if args.check else "rewrote"
    print(f"{verb} {len(changed)} files" + "".join(f"\n  {p}" for p in changed))
    sys.exit(1 if args.check and changed else 0)


if __name__ == "__main__":
    main()
